"""The README's Python example runs as printed and does what its comments say."""

import re
from pathlib import Path

README = Path(__file__).parents[1] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_readme_task_runs_and_finishes_on_its_exit_monitor(capsys):
    namespace: dict = {}
    exec(compile(python_blocks()[0], "README.md", "exec"), namespace)  # noqa: S102 - our own README
    trace = namespace["trace"]
    assert trace.error is None
    assert abs(trace.column("time")[-1] - 2.0) < 0.02  # the exit monitor fired after 2 s
    assert [e for e in trace.events if e] == ["e_finished"]
    q2 = trace.column("q2")
    assert q2.min() >= 0.05 - 1e-9  # the hard inequality held
