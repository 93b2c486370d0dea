"""Runs every benchmark in one process, prints the markdown tables and writes benchmarks/results.json.

    .venv/bin/python benchmarks/run.py [--ticks 10000] [--steps 2000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path

import demonstrator_tick
import pink_reach
from benchstats import load_average, machine

RESULTS = Path(__file__).resolve().parent / "results.json"
TARGETS = {"median_tick_us": 50.0, "p99_tick_us": 200.0, "ratio_to_pink": 0.5, "build_and_compile_s": 1.0}


def run(ticks: int, steps: int, rounds: int) -> dict:
    before = load_average()
    started = datetime.datetime.now().astimezone()
    results = {
        "date": started.isoformat(timespec="seconds"),
        "command": ".venv/bin/python benchmarks/run.py" + _non_default_options(ticks, steps, rounds),
        "machine": machine(),
        "load_average_before": before,
        "targets": TARGETS,
        "demonstrator": demonstrator_tick.measure_all(ticks),
        "breakdown": demonstrator_tick.breakdown(ticks),
        "pink_reach": pink_reach.measure(steps, rounds),
    }
    results["load_average_after"] = load_average()
    results["duration_s"] = round((datetime.datetime.now().astimezone() - started).total_seconds(), 1)
    return results


def _non_default_options(ticks: int, steps: int, rounds: int) -> str:
    options = [(f"--ticks {ticks}", ticks != demonstrator_tick.TICKS), (f"--steps {steps}", steps != pink_reach.STEPS),
               (f"--rounds {rounds}", rounds != pink_reach.ROUNDS)]
    return "".join(f" {text}" for text, changed in options if changed)


def targets_table(results: dict) -> str:
    best = min(results["demonstrator"], key=lambda r: r["tick"]["median_us"])
    first = results["demonstrator"][0]
    ratio = results["pink_reach"]["controllers"]["etasl native"]["ratio_to_pink"]
    rows = [
        ("median tick, demonstrator", f"<= {TARGETS['median_tick_us']:.0f} µs",
         f"{best['tick']['median_us']:.1f} µs ({demonstrator_tick.configuration_name(best)})"),
        ("p99 tick, demonstrator", f"<= {TARGETS['p99_tick_us']:.0f} µs",
         f"{best['tick']['p99_us']:.1f} µs ({demonstrator_tick.configuration_name(best)})"),
        ("etasl step / Pink step, Panda", f"<= {TARGETS['ratio_to_pink']}", f"{ratio:.2f} (etasl native)"),
        ("build + compile, demonstrator", f"<= {TARGETS['build_and_compile_s']:.0f} s",
         f"{first['build_s'] + first['compile_s']:.3f} s (first configuration)"),
    ]
    lines = ["| target | wanted | reached |", "|---|---|---|"]
    lines += [f"| {name} | {wanted} | {reached} |" for name, wanted, reached in rows]
    return "\n".join(lines)


def steadiness(results: dict) -> str:
    """The spread of the per-block medians of each configuration: a quiet machine keeps it within a few %."""
    spreads = []
    for r in results["demonstrator"]:
        blocks = r["block_medians_us"]
        spreads.append(f"{demonstrator_tick.configuration_name(r)} {min(blocks):.1f}–{max(blocks):.1f}")
    return (f"Medians of the {demonstrator_tick.BLOCK}-tick blocks (µs): " + "; ".join(spreads)
            + ". A spread of more than ~10 % means other load slowed the machine down in phases.")


def report(results: dict) -> str:
    m = results["machine"]
    header = (f"{results['date']}, {m['nproc']} cores, {m['cpu']}, Python {m['python']}; load average "
              f"before {results['load_average_before']}, after {results['load_average_after']}")
    parts = [header, steadiness(results), targets_table(results), demonstrator_tick.tick_table(results["demonstrator"]),
             demonstrator_tick.breakdown_table(results["breakdown"]), pink_reach.table(results["pink_reach"])]
    return "\n\n".join(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=demonstrator_tick.TICKS)
    parser.add_argument("--steps", type=int, default=pink_reach.STEPS)
    parser.add_argument("--rounds", type=int, default=pink_reach.ROUNDS)
    parser.add_argument("--json", type=Path, default=RESULTS)
    args = parser.parse_args()
    results = run(args.ticks, args.steps, args.rounds)
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    print(report(results))


if __name__ == "__main__":
    main()
