"""From a spec to its first tick, in Lua and in Python, and what a switch to a group set seen before costs.

Spec to first tick: each measurement runs in a fresh process (no cache of an earlier run helps),
which imports etasl first and then times loading the demonstrator (``examples/bimanual/bimanual.py``
or ``examples/lua/bimanual.lua``) into a Context, compiling it (``TaskController`` and the first
``problem()``) and its first ``tick``: with the default settings (the SX virtual machine) and with
``native=True`` (the service's default: the first ticks run on the VM while the C code builds in the
background). RUNS runs of each, interleaved; the report gives the medians.

Group switches: the positioning example (``examples/fsm/positioning.py``: three groups, one active at
a time) cycles through its three sets; after each set was active once (compiled, its background
builds done), each switch is timed: ``activate_cmd`` and the tick after it, against the ordinary
ticks before it (SWITCH_TICKS ticks between switches, CYCLES cycles).

    .venv/bin/python benchmarks/startup.py [--runs 7] [--cycles 50]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchstats import stats_us

ROOT = Path(__file__).resolve().parents[1]
SPECS = {"python": ROOT / "examples" / "bimanual" / "bimanual.py", "lua": ROOT / "examples" / "lua" / "bimanual.lua"}
POSITIONING = ROOT / "examples" / "fsm" / "positioning.py"
RUNS = 7
CYCLES = 50
SWITCH_TICKS = 40
SWITCHES = ("-going_to_* +going_to_pos1", "-going_to_* +going_to_pos2", "-going_to_* +going_to_neutral")
DT = 0.01

_FIRST_TICK = """
import json, sys, time
import etasl.lua, etasl.robot_definitions, etasl.geometric, etasl.tasklib, etasl.document
from etasl.controller import ControllerSettings, TaskController
from etasl.specfile import load_spec_files
start = time.perf_counter()
ctx = load_spec_files([sys.argv[1]])
loaded = time.perf_counter()
controller = TaskController(ctx, ControllerSettings(native=sys.argv[2] == "native"))
controller.problem()
compiled = time.perf_counter()
result = controller.tick(0.01)
ticked = time.perf_counter()
print(json.dumps({"load": loaded - start, "compile": compiled - loaded, "first_tick": ticked - compiled,
                  "total": ticked - start, "ok": result.ok, "rows": len(ctx.rows)}))
"""


def first_tick(spec: Path, native: bool) -> dict[str, float]:
    done = subprocess.run([sys.executable, "-c", _FIRST_TICK, str(spec), "native" if native else "vm"],
                          capture_output=True, text=True, check=True, cwd=ROOT)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if not result["ok"]:
        raise RuntimeError(f"{spec.name}: the first tick failed")
    return result


def measure_first_ticks(runs: int = RUNS) -> dict:
    configurations = [(language, native) for language in SPECS for native in (False, True)]
    samples: dict[str, list[dict]] = {f"{lang}, {'native' if nat else 'VM'}": [] for lang, nat in configurations}
    for _ in range(runs):  # interleaved, so a slow moment of the machine hits all of them
        for language, native in configurations:
            samples[f"{language}, {'native' if native else 'VM'}"].append(first_tick(SPECS[language], native))
    result = {}
    for name, runs_ in samples.items():
        result[name] = {key: statistics.median(r[key] for r in runs_) for key in ("load", "compile", "first_tick", "total")}
        result[name]["runs"] = len(runs_)
        result[name]["rows"] = runs_[0]["rows"]
    return result


def measure_switches(native: bool, cycles: int = CYCLES) -> dict:
    import etasl.robot_definitions  # noqa: F401  (used by the example)
    from etasl.controller import ControllerSettings, TaskController
    from etasl.specfile import load_spec_files

    controller = TaskController(load_spec_files([POSITIONING]), ControllerSettings(native=native))
    controller.activate_cmd("+going_to_neutral")

    def ticks(count: int) -> np.ndarray:
        times = np.empty(count, dtype=np.int64)
        for k in range(count):
            start = time.perf_counter_ns()
            result = controller.tick(DT)
            controller.set_joint_positions(controller.joint_positions + result.joint_velocities * DT)
            times[k] = time.perf_counter_ns() - start
            if not result.ok:
                raise RuntimeError(f"positioning: {result.message}")
        return times

    for command in SWITCHES:  # every set once: compiled, built in the background
        controller.activate_cmd(command)
        ticks(5)
        for thread in controller.native_threads:
            thread.join()
        ticks(20)
    ordinary, activations, switch_ticks = [], [], []
    clock = time.perf_counter_ns
    for _ in range(cycles):
        for command in SWITCHES:
            ordinary.append(ticks(SWITCH_TICKS)[SWITCH_TICKS // 2:])  # the later half: settled caches
            start = clock()
            controller.activate_cmd(command)
            activated = clock()
            result = controller.tick(DT)
            switch_ticks.append(clock() - activated)
            activations.append(activated - start)
            controller.set_joint_positions(controller.joint_positions + result.joint_velocities * DT)
    if controller.compilations != len(SWITCHES):
        raise RuntimeError(f"positioning: {controller.compilations} compilations for {len(SWITCHES)} sets")
    ordinary_us = stats_us(np.concatenate(ordinary))
    activate_us, switch_us = stats_us(np.array(activations)), stats_us(np.array(switch_ticks))
    return {"native": native, "switches": len(switch_ticks), "ordinary_tick": ordinary_us, "activate_cmd": activate_us,
            "switch_tick": switch_us,
            "switch_cost_in_ticks": (activate_us["median_us"] + switch_us["median_us"] - ordinary_us["median_us"])
            / ordinary_us["median_us"]}


def measure(runs: int = RUNS, cycles: int = CYCLES) -> dict:
    return {"first_tick": measure_first_ticks(runs), "switches": [measure_switches(False, cycles),
                                                                  measure_switches(True, cycles)]}


def first_tick_table(result: dict) -> str:
    lines = ["| demonstrator | load ms | compile ms | first tick ms | spec to first tick ms |", "|---|---|---|---|---|"]
    for name, m in result.items():
        lines.append(f"| {name} | {m['load'] * 1e3:.1f} | {m['compile'] * 1e3:.1f} | {m['first_tick'] * 1e3:.2f} "
                     f"| {m['total'] * 1e3:.1f} |")
    ratio = result["lua, VM"]["total"] / result["python, VM"]["total"]
    lines.append(f"\nLua / Python, spec to first tick: {ratio:.2f}")
    return "\n".join(lines)


def switch_table(results: list[dict]) -> str:
    lines = ["| positioning, switch to a set seen before | ordinary tick µs | activate_cmd µs | tick after it µs "
             "| switch cost, in ordinary ticks |", "|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {'native' if r['native'] else 'VM'} ({r['switches']} switches) | "
                     f"{r['ordinary_tick']['median_us']:.1f} | {r['activate_cmd']['median_us']:.1f} "
                     f"| {r['switch_tick']['median_us']:.1f} | {r['switch_cost_in_ticks']:.2f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=RUNS)
    parser.add_argument("--cycles", type=int, default=CYCLES)
    parser.add_argument("--json", type=Path, help="write the results to this file")
    args = parser.parse_args()
    result = measure(args.runs, args.cycles)
    print(first_tick_table(result["first_tick"]))
    print()
    print(switch_table(result["switches"]))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
