"""Import and load time of the two schema libraries the project could validate its JSON files with.

Each import is timed in a fresh process (``import msgspec`` or ``import pydantic`` plus the schema of a
model file, ``*.pbd.json``, declared in it), the median of several runs. The load time is the
median time to decode and validate one model file's text against that schema (the obstacle
example's model, about 30 kB), in one process after a warm-up. Both schemas say the same: the
fields of a model file, their types, no unknown fields.

    .venv/bin/python benchmarks/schema_load.py [--runs 15]

Both libraries must be installed to run it (``pip install msgspec pydantic``); the project keeps the
one that won (pyproject.toml).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCHEMAS = {
    "msgspec": """
import msgspec
from typing import Literal, Optional, Union
class Ppca(msgspec.Struct, forbid_unknown_fields=True):
    mean: list[float]; modes: list[list[float]]; eigenvalues: list[float]; n_samples: int
class Noise(msgspec.Struct, forbid_unknown_fields=True):
    variance: list[float]; length: float; white: float
class Fit(msgspec.Struct, forbid_unknown_fields=True):
    kind: str; n_modes: Union[int, str, None]; explained: float; path_length: bool
    demonstrations: list[list[float]]
class Model(msgspec.Struct, forbid_unknown_fields=True):
    format: str; version: int; dof: int; method: str; knots: list[float]; durations: Optional[list[float]]
    ppca: Ppca; noise: Noise; fit: Optional[Fit]
decoder = msgspec.json.Decoder(Model)
load = decoder.decode
""",
    "pydantic": """
import pydantic
from typing import Optional, Union
class Strict(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", strict=True)
class Ppca(Strict):
    mean: list[float]; modes: list[list[float]]; eigenvalues: list[float]; n_samples: int
class Noise(Strict):
    variance: list[float]; length: float; white: float
class Fit(Strict):
    kind: str; n_modes: Union[int, str, None]; explained: float; path_length: bool
    demonstrations: list[list[float]]
class Model(Strict):
    format: str; version: int; dof: int; method: str; knots: list[float]; durations: Optional[list[float]]
    ppca: Ppca; noise: Noise; fit: Optional[Fit]
load = Model.model_validate_json
""",
}

_IMPORT = """
import time
start = time.perf_counter()
exec(compile(SCHEMA, "schema", "exec"))
print(time.perf_counter() - start)
"""

_LOAD = """
import sys, time, statistics
exec(compile(SCHEMA, "schema", "exec"))
text = open(sys.argv[1], encoding="utf-8").read()
load(text)
times = []
for _ in range(200):
    start = time.perf_counter(); load(text); times.append(time.perf_counter() - start)
print(statistics.median(times))
"""


def model_text(folder: Path) -> Path:
    sys.path.insert(0, str(ROOT / "examples" / "pbd"))
    import obstacle  # noqa: E402  (the example fits its model from its own demonstrations)

    from etasl.pbd.model_file import save_model
    return save_model(obstacle.model(), folder / "obstacle.pbd.json")


def run(code: str, schema: str, *args: str) -> float:
    program = f"SCHEMA = {schema!r}\n{code}"
    result = subprocess.run([sys.executable, "-c", program, *args], capture_output=True, text=True, check=True)
    return float(result.stdout.strip())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=15)
    args = parser.parse_args()
    import tempfile
    with tempfile.TemporaryDirectory() as folder:
        path = model_text(Path(folder))
        size = path.stat().st_size
        print(f"model file: {size / 1000:.1f} kB; import: median of {args.runs} fresh processes")
        print("| library | version | import + schema (ms) | decode + validate a model file (µs) |")
        print("|---|---|---|---|")
        results = {}
        for name, schema in SCHEMAS.items():
            version = subprocess.run([sys.executable, "-c", f"import {name}; print({name}.__version__"
                                      f" if hasattr({name}, '__version__') else {name}.VERSION)"],
                                     capture_output=True, text=True, check=True).stdout.strip()
            imports = statistics.median(run(_IMPORT, schema) for _ in range(args.runs))
            load = run(_LOAD, schema, str(path))
            results[name] = {"import_s": imports, "load_s": load}
            print(f"| {name} | {version} | {1e3 * imports:.1f} | {1e6 * load:.0f} |")
        print(json.dumps(results))


if __name__ == "__main__":
    main()
