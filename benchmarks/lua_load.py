"""Time to load and compile the demonstrator written in Lua, against the same spec written in Python.

Each measurement runs in a fresh process (so no cache of an earlier run helps): the process imports
etasl, then times loading the spec file into a Context and compiling its QP problem (the first
``TaskController.problem()``). The report gives the median of several runs of each and their ratio;
the target is a ratio of at most 1.5.

    .venv/bin/python benchmarks/lua_load.py [--runs 7]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPECS = {"python": ROOT / "examples" / "bimanual" / "bimanual.py", "lua": ROOT / "examples" / "lua" / "bimanual.lua"}

_MEASURE = """
import json, sys, time
import etasl.lua, etasl.robot_definitions, etasl.document
from etasl.controller import TaskController
from etasl.specfile import load_spec_files
start = time.perf_counter()
ctx = load_spec_files([sys.argv[1]])
loaded = time.perf_counter()
TaskController(ctx).problem()
done = time.perf_counter()
print(json.dumps({"load": loaded - start, "total": done - start, "rows": len(ctx.rows)}))
"""


def measure(spec: Path) -> dict[str, float]:
    result = subprocess.run([sys.executable, "-c", _MEASURE, str(spec)], capture_output=True, text=True,
                            check=True, cwd=ROOT)
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    args = parser.parse_args()
    runs = {name: [] for name in SPECS}
    for _ in range(args.runs):  # interleaved, so a slow moment of the machine hits both
        for name, spec in SPECS.items():
            runs[name].append(measure(spec))
    medians = {name: {key: statistics.median(r[key] for r in results) for key in ("load", "total")}
               for name, results in runs.items()}
    for name, m in medians.items():
        print(f"{name:>6}: load {m['load'] * 1e3:7.1f} ms, load + compile {m['total'] * 1e3:7.1f} ms "
              f"(median of {args.runs}, {runs[name][0]['rows']} rows)")
    ratio = medians["lua"]["total"] / medians["python"]["total"]
    print(f"ratio Lua / Python (load + compile): {ratio:.2f} (target <= 1.5)")
    print(f"ratio Lua / Python (load only):      {medians['lua']['load'] / medians['python']['load']:.2f}")
    return 0 if ratio <= 1.5 else 1


if __name__ == "__main__":
    sys.exit(main())
