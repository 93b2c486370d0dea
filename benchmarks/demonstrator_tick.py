"""Per-tick time of the demonstrator (examples/bimanual, PR2) for each QP backend, VM and native code.

For each configuration, in one process:

* build: ``load_spec_files([bimanual.py])`` (the etasl modules the spec uses are imported before);
* compile: ``TaskController(ctx, settings)`` plus the first ``problem()``;
* initialize: ``controller.initialize()``, as ``etasl simulate`` does;
* native ready: with ``native=True``, the time from the controller's creation until the background build
  of the generated C code has finished (the controller runs on the SX virtual machine until then);
* ticks: WARMUP ticks untimed, then each of TICKS ticks timed on its own with ``time.perf_counter_ns``:
  ``controller.tick(dt)`` plus the simulated robot's integration (``set_joint_positions``).
  The demonstrator keeps circling, so 10,000 ticks of 0.01 s are 100 s of simulated motion.
  All configurations are prepared first, then ticked in interleaved blocks of BLOCK ticks, so that
  phases in which the machine is slower (other load) affect them alike. Each block starts with one
  untimed tick: the first tick after a switch runs 2-4x slower on caches the others have cooled.

Where a tick goes, for daqp with native code and for daqp on the SX virtual machine: an instrumented
controller runs in interleaved blocks with an uninstrumented one, whose median shows what the timers
themselves cost. Native: the one C call of a tick (``etasl_step``: the generated QP-data function,
the checks, DAQP's update with its hot start and DAQP's solve, timed inside the call with
``clock_gettime``) and the Python around it. VM: the compiled function's call (it gives H and g too),
the DAQP binding's update and solve, the backend's glue and the rest of the tick.

Agreement: a native and a VM controller tick from the same state for AGREEMENT ticks (the VM one
is given the native one's state after each tick); the largest difference of their joint velocities.

Run alone:  .venv/bin/python benchmarks/demonstrator_tick.py [--ticks 10000]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Callable

import numpy as np

# Imported before any timing: the build time excludes Python import time.
import etasl.geometric  # noqa: F401  (used by the demonstrator)
import etasl.robot_definitions  # noqa: F401
import etasl.tasklib  # noqa: F401
from etasl.controller import ControllerSettings, TaskController
from etasl.specfile import load_spec_files
from benchstats import elapsed_s, stats_us

DEMONSTRATOR = Path(__file__).resolve().parents[1] / "examples" / "bimanual" / "bimanual.py"
DT = 0.01
TICKS = 10_000
WARMUP = 100
AGREEMENT = 3000
BLOCK = 250  # ticks of one configuration before the next one runs
CONFIGURATIONS = (("daqp", False), ("daqp", True), ("piqp", False), ("piqp", True))


# --- preparing a controller ---------------------------------------------------------------------
def build_context():
    start = time.perf_counter_ns()
    ctx = load_spec_files([DEMONSTRATOR])
    return ctx, elapsed_s(start)


def qp_size(controller: TaskController) -> dict[str, int]:
    p = controller.problem()
    return {"columns": len(p.columns), "variables": p.n_variables, "hard_rows": p.hard.size,
            "folded_rows": p.folded.size, "slacked_rows": p.slacked.size}


def prepared_controller(backend: str, native: bool) -> tuple[TaskController, dict]:
    """A compiled, initialized controller (native code ready when asked for) and its set-up times."""
    ctx, build_s = build_context()
    start = time.perf_counter_ns()
    controller = TaskController(ctx, ControllerSettings(backend=backend, native=native))
    controller.problem()
    compile_s = elapsed_s(start)
    initialize_start = time.perf_counter_ns()
    controller.initialize()
    initialize_s = elapsed_s(initialize_start)
    for thread in controller.native_threads:
        thread.join()
    if controller.native_errors:
        raise RuntimeError(f"native build failed: {controller.native_errors}")
    times = {"build_s": build_s, "compile_s": compile_s, "initialize_s": initialize_s,
             "native_ready_s": elapsed_s(start) if native else None}
    return controller, times


# --- ticking --------------------------------------------------------------------------------------
def timed_ticks(controller: TaskController, ticks: int, dt: float = DT) -> np.ndarray:
    """The time of each tick (ns): the controller's tick plus the simulated robot's integration."""
    clock = time.perf_counter_ns
    times = np.empty(ticks, dtype=np.int64)
    q = controller.joint_positions
    for k in range(ticks):
        start = clock()
        result = controller.tick(dt)
        q = q + result.joint_velocities * dt
        controller.set_joint_positions(q)
        times[k] = clock() - start
        if not result.ok:
            raise RuntimeError(f"tick {k} failed: {result.message}")
    return times


def interleaved(controllers: list[TaskController], ticks: int, block: int) -> list[np.ndarray]:
    """Ticks each controller ``ticks`` times in blocks of ``block``, taking turns (the order rotating);
    returns each controller's blocks of tick times. One more, untimed tick starts each block."""
    samples: list[list[np.ndarray]] = [[] for _ in controllers]
    for b in range(-(-ticks // block)):
        size = min(block, ticks - b * block)
        for i in np.roll(np.arange(len(controllers)), -b):
            timed_ticks(controllers[i], 1)  # not counted: the other controllers have cooled the caches
            samples[i].append(timed_ticks(controllers[i], size))
    return samples


def measure_all(ticks: int = TICKS, block: int = BLOCK) -> list[dict]:
    """Every configuration, prepared one after the other, then ticked in interleaved blocks, so that
    slow phases of the machine spread over all of them alike."""
    prepared = [(backend, native, *prepared_controller(backend, native)) for backend, native in CONFIGURATIONS]
    for backend, native, controller, _ in prepared:
        timed_ticks(controller, WARMUP)
        if native and not controller.problem().native:
            raise RuntimeError(f"{backend}: the native function is not in use after the warm-up")
    samples = interleaved([c for _, _, c, _ in prepared], ticks, block)
    return [{"backend": backend, "native": native, **times, "qp": qp_size(controller),
             "simulated_s": round(controller.time, 6), "tick": stats_us(np.concatenate(blocks)),
             "block_medians_us": [round(float(np.median(b)) * 1e-3, 1) for b in blocks]}
            for (backend, native, controller, times), blocks in zip(prepared, samples)]


# --- breakdown ----------------------------------------------------------------------------------
class Stopwatch:
    """Adds up the time of wrapped calls per name during one tick; ``take`` returns and clears them."""

    def __init__(self) -> None:
        self.current: dict[str, int] = {}

    def wrap(self, name: str, function: Callable) -> Callable:
        current, clock = self.current, time.perf_counter_ns
        current[name] = 0

        def timed(*args, **kwargs):
            start = clock()
            try:
                return function(*args, **kwargs)
            finally:
                current[name] += clock() - start

        return timed

    def take(self) -> dict[str, int]:
        values = dict(self.current)
        for name in self.current:
            self.current[name] = 0
        return values


class TimedModel:
    """Stands in for the backend's daqp.Model, timing its update and solve (all the fast path calls)."""

    def __init__(self, model, stopwatch: Stopwatch):
        self.model = model
        self.update = stopwatch.wrap("daqp_update", model.update)
        self.solve = stopwatch.wrap("daqp_solve", model.solve)


def instrument_vm(controller: TaskController, stopwatch: Stopwatch) -> None:
    """Times the problem's evaluate (and the compiled function call in it), the backend's solve and the
    DAQP model's update and solve. Call it after a tick: the model exists then."""
    problem = controller.problem()
    problem.evaluate = stopwatch.wrap("evaluate", problem.evaluate)
    problem._call = stopwatch.wrap("function_call", problem._call)
    backend = controller.backend
    backend.solve_stacked = stopwatch.wrap("qp_solve", backend.solve_stacked)
    backend._model = TimedModel(backend._model, stopwatch)


class NativeTimer:
    """Reads the native step's own timers (evaluation, DAQP update, DAQP solve) after each call."""

    def __init__(self, step, stopwatch: Stopwatch):
        self.info = step.info
        step.timing(True)
        call = stopwatch.wrap("step", step.step)
        current = stopwatch.current
        for name in ("c_evaluation", "c_update", "c_solve"):
            current[name] = 0

        def timed() -> int:
            code = call()
            current["c_evaluation"] += int(self.info[2])
            current["c_update"] += int(self.info[3])
            current["c_solve"] += int(self.info[4])
            return code

        step.step = timed


def instrument_native(controller: TaskController, stopwatch: Stopwatch) -> None:
    step = controller.problem().step
    if step is None:
        raise RuntimeError("the native step is not in use")
    NativeTimer(step, stopwatch)


def instrumented_ticks(controller: TaskController, stopwatch: Stopwatch, ticks: int, dt: float = DT) -> dict:
    clock = time.perf_counter_ns
    rows: dict[str, list[int]] = {"tick": [], "integration": []}
    q = controller.joint_positions
    for _ in range(ticks):
        start = clock()
        result = controller.tick(dt)
        middle = clock()
        q = q + result.joint_velocities * dt
        controller.set_joint_positions(q)
        end = clock()
        if not result.ok:
            raise RuntimeError(f"instrumented tick failed: {result.message}")
        rows["tick"].append(middle - start)
        rows["integration"].append(end - middle)
        for name, value in stopwatch.take().items():
            rows.setdefault(name, []).append(value)
    return {name: np.array(values, dtype=np.int64) for name, values in rows.items()}


def vm_components(rows: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Disjoint parts of one tick (ns), in the order of a tick."""
    return {
        "evaluate: compiled function call (SX virtual machine)": rows["function_call"],
        "evaluate: call glue": rows["evaluate"] - rows["function_call"],
        "QP: daqp Model.update (new H and f; A and bounds read in place)": rows["daqp_update"],
        "QP: daqp Model.solve": rows["daqp_solve"],
        "QP: backend glue (checks, conversions)": rows["qp_solve"] - rows["daqp_update"] - rows["daqp_solve"],
        "rest of tick (groups, monitors, routing, result)": rows["tick"] - rows["evaluate"] - rows["qp_solve"],
        "robot integration (q + q̇ dt, set_joint_positions)": rows["integration"],
    }


def native_components(rows: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    inside = rows["c_evaluation"] + rows["c_update"] + rows["c_solve"]
    return {
        "native step: generated QP-data function": rows["c_evaluation"],
        "native step: checks, DAQP update (new H, A) and hot start": rows["c_update"],
        "native step: DAQP solve": rows["c_solve"],
        "native step: call (ctypes), q̇ and feature integration": rows["step"] - inside,
        "rest of tick (Python: groups, result)": rows["tick"] - rows["step"],
        "robot integration (q + q̇ dt, set_joint_positions)": rows["integration"],
    }


def alternating(reference: TaskController, controller: TaskController, stopwatch: Stopwatch, ticks: int,
                block: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Blocks of plain ticks of the reference and instrumented ticks of the controller, taking turns;
    one untimed tick starts each block (the caches are cold after the other controller)."""
    blocks: list[dict[str, np.ndarray]] = []
    plain: list[np.ndarray] = []
    for b in range(-(-ticks // block)):
        size = min(block, ticks - b * block)
        timed_ticks(reference, 1)
        plain.append(timed_ticks(reference, size))
        instrumented_ticks(controller, stopwatch, 1)
        blocks.append(instrumented_ticks(controller, stopwatch, size))
    return np.concatenate(plain), {name: np.concatenate([r[name] for r in blocks]) for name in blocks[0]}


def breakdown(native: bool, ticks: int = TICKS, block: int = BLOCK) -> dict:
    """Where a tick of daqp goes (native code or the VM). The instrumented controller runs in
    interleaved blocks with an uninstrumented one (the reference), so the instrumentation's own cost
    can be read off."""
    stopwatch = Stopwatch()
    reference, _ = prepared_controller("daqp", native)
    controller, _ = prepared_controller("daqp", native)
    for c in (reference, controller):
        timed_ticks(c, WARMUP)
    (instrument_native if native else instrument_vm)(controller, stopwatch)
    stopwatch.take()
    plain, rows = alternating(reference, controller, stopwatch, ticks, block)
    if not native and (rows["daqp_solve"] == 0).any():
        raise RuntimeError("the backend set DAQP up afresh during the breakdown: some ticks are not split")
    total = rows["tick"] + rows["integration"]
    parts = {name: stats_us(values) for name, values in (native_components if native else vm_components)(rows).items()}
    median_sum = sum(part["median_us"] for part in parts.values())
    for part in parts.values():
        part["share"] = part["median_us"] / median_sum  # medians: a few preempted ticks do not skew it
    return {"backend": "daqp", "native": native, "total": stats_us(total), "reference": stats_us(plain),
            "parts": parts}


def agreement(ticks: int = AGREEMENT, dt: float = DT) -> dict:
    """The largest difference of the joint velocities of a native and a VM controller ticking from the
    same states (the VM one gets the native one's state after each tick)."""
    native, _ = prepared_controller("daqp", True)
    vm, _ = prepared_controller("daqp", False)
    vm.z[:] = native.z
    worst, q = 0.0, native.joint_positions
    for _ in range(ticks):
        a, b = native.tick(dt), vm.tick(dt)
        if not (a.ok and b.ok):
            raise RuntimeError(f"agreement: a tick failed: {a.message or b.message}")
        worst = max(worst, float(np.abs(a.joint_velocities - b.joint_velocities).max()))
        q = q + a.joint_velocities * dt
        native.set_joint_positions(q)
        vm.z[:] = native.z
    return {"ticks": ticks, "max_joint_velocity_difference": worst}


# --- reporting ----------------------------------------------------------------------------------
def configuration_name(result: dict) -> str:
    return f"{result['backend']}, {'native' if result['native'] else 'VM'}"


def tick_table(results: list[dict]) -> str:
    lines = ["| configuration | median tick µs | p99 µs | max µs | build s | compile s | native ready s |",
             "|---|---|---|---|---|---|---|"]
    for r in results:
        native = f"{r['native_ready_s']:.2f}" if r["native_ready_s"] is not None else "–"
        t = r["tick"]
        lines.append(f"| {configuration_name(r)} | {t['median_us']:.1f} | {t['p99_us']:.1f} | {t['max_us']:.0f} "
                     f"| {r['build_s']:.3f} | {r['compile_s']:.3f} | {native} |")
    return "\n".join(lines)


def breakdown_table(result: dict) -> str:
    lines = [f"| part of a tick ({configuration_name(result)}) | median µs | mean µs | share of the medians' sum |",
             "|---|---|---|---|"]
    for name, s in result["parts"].items():
        lines.append(f"| {name} | {s['median_us']:.1f} | {s['mean_us']:.1f} | {100 * s['share']:.0f} % |")
    t, r = result["total"], result["reference"]
    lines.append(f"| total (instrumented) | {t['median_us']:.1f} | {t['mean_us']:.1f} | |")
    lines.append(f"| uninstrumented reference, same blocks | {r['median_us']:.1f} | {r['mean_us']:.1f} | |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=TICKS)
    parser.add_argument("--json", type=Path, help="write the results to this file")
    args = parser.parse_args()
    results = {"ticks": measure_all(args.ticks), "breakdown": [breakdown(True, args.ticks), breakdown(False, args.ticks)],
               "agreement": agreement()}
    print(tick_table(results["ticks"]))
    for part in results["breakdown"]:
        print()
        print(breakdown_table(part))
    print(f"\nnative against VM, {results['agreement']['ticks']} ticks from the same states: joint velocities differ by "
          f"at most {results['agreement']['max_joint_velocity_difference']:.1e} rad/s")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
