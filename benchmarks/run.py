"""Runs every benchmark in one process, prints the markdown tables and writes benchmarks/results.json.

    .venv/bin/python benchmarks/run.py [--ticks 10000] [--rounds 3] [--runs 7] [--no-chains]
"""

from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path

import demonstrator_tick
import peers
import startup
from benchstats import load_average, machine

RESULTS = Path(__file__).resolve().parent / "results.json"
TARGETS = {"median_tick_us": 15.0, "p99_tick_us": 60.0, "ratio_to_pink": 0.15, "ratio_to_mink": 1.0,
           "spec_to_first_tick_s": 0.1, "switch_cost_ticks": 1.0}


def run(ticks: int, rounds: int, runs: int, chains: bool) -> dict:
    before = load_average()
    started = datetime.datetime.now().astimezone()
    results = {
        "date": started.isoformat(timespec="seconds"),
        "command": ".venv/bin/python benchmarks/run.py" + _non_default_options(ticks, rounds, runs, chains),
        "machine": machine(),
        "load_average_before": before,
        "targets": TARGETS,
        "demonstrator": demonstrator_tick.measure_all(ticks),
        "breakdown": [demonstrator_tick.breakdown(True, ticks), demonstrator_tick.breakdown(False, ticks)],
        "agreement": demonstrator_tick.agreement(),
    }
    results["load_average_middle"] = load_average()
    results["peers"] = {"robots": [peers.measure(peers.ROBOTS[name](), rounds) for name in peers.ROBOTS]}
    if chains:
        for key, sweep, size in (("chain_rows", peers.ROW_SWEEP, "task_rows"), ("chain_joints", peers.JOINT_SWEEP, "joints")):
            runs_ = [peers.measure(peers.chain(n, k), rounds) for n, k in sweep]
            results["peers"][key] = {"runs": runs_, "exponent": peers.growth(runs_, size)}
    results["startup"] = startup.measure(runs)
    results["load_average_after"] = load_average()
    results["duration_s"] = round((datetime.datetime.now().astimezone() - started).total_seconds(), 1)
    return results


def _non_default_options(ticks: int, rounds: int, runs: int, chains: bool) -> str:
    options = [(f"--ticks {ticks}", ticks != demonstrator_tick.TICKS), (f"--rounds {rounds}", rounds != peers.ROUNDS),
               (f"--runs {runs}", runs != startup.RUNS), ("--no-chains", not chains)]
    return "".join(f" {text}" for text, changed in options if changed)


def targets_table(results: dict) -> str:
    native = next(r for r in results["demonstrator"] if r["backend"] == "daqp" and r["native"])
    robots = results["peers"]["robots"]
    pink = max(r["controllers"]["etasl native"]["ratio_to_pink"] for r in robots)
    mink = max(r["controllers"]["etasl native"]["ratio_to_mink"] for r in robots)
    first = results["startup"]["first_tick"]
    slowest = max(first, key=lambda name: first[name]["total"])
    switch = max(results["startup"]["switches"], key=lambda r: r["switch_cost_in_ticks"])
    rows = [
        ("median tick, demonstrator", f"<= {TARGETS['median_tick_us']:.0f} µs", f"{native['tick']['median_us']:.1f} µs (daqp, native)"),
        ("p99 tick, demonstrator", f"<= {TARGETS['p99_tick_us']:.0f} µs", f"{native['tick']['p99_us']:.1f} µs (daqp, native)"),
        ("etasl step / Pink step, every robot", f"<= {TARGETS['ratio_to_pink']}", f"{pink:.3f} at most (etasl native)"),
        ("etasl step / mink step, every robot", "< 1", f"{mink:.3f} at most (etasl native)"),
        ("spec to first tick, demonstrator, Lua and Python", f"<= {TARGETS['spec_to_first_tick_s']} s",
         f"{first[slowest]['total']:.3f} s at most ({slowest})"),
        ("switch to a group set seen before", "<= 1 tick",
         f"{switch['switch_cost_in_ticks']:.2f} ticks at most ({'native' if switch['native'] else 'VM'})"),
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
              f"before {results['load_average_before']}, after the demonstrator {results['load_average_middle']}, "
              f"at the end {results['load_average_after']}; {results['duration_s']:.0f} s")
    agreement = results["agreement"]
    parts = [header, steadiness(results), targets_table(results), demonstrator_tick.tick_table(results["demonstrator"]),
             *(demonstrator_tick.breakdown_table(b) for b in results["breakdown"]),
             f"Native against VM, {agreement['ticks']} ticks from the same states: the joint velocities differ by at "
             f"most {agreement['max_joint_velocity_difference']:.1e} rad/s.",
             peers.report(results["peers"]), startup.first_tick_table(results["startup"]["first_tick"]),
             startup.switch_table(results["startup"]["switches"])]
    return "\n\n".join(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=demonstrator_tick.TICKS)
    parser.add_argument("--rounds", type=int, default=peers.ROUNDS)
    parser.add_argument("--runs", type=int, default=startup.RUNS)
    parser.add_argument("--no-chains", action="store_true", help="leave out the synthetic chain's sweeps")
    parser.add_argument("--json", type=Path, default=RESULTS)
    args = parser.parse_args()
    results = run(args.ticks, args.rounds, args.runs, not args.no_chains)
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    print(report(results))


if __name__ == "__main__":
    main()
