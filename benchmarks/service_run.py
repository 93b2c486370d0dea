"""All service benchmarks in one run, printed as the markdown table of benchmarks/README.md.

    .venv/bin/python benchmarks/service_run.py [--json out/service_bench.json] [--spin-us 0] [--realtime]

Targets (issue 5): an activation is used within 2 ticks at 1 kHz; p99 period error <= 200 us
with 4 contexts at 1 kHz. The machine's floor (bare loops on the same schedule) is printed next
to the service's jitter: see service_jitter.py.
"""

from __future__ import annotations

import argparse

import service_activation
import service_jitter
import service_throughput
from service_common import dump, machine


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write every number here")
    parser.add_argument("--spin-us", type=float, default=0.0)
    parser.add_argument("--seconds", type=float, default=6.0)
    parser.add_argument("--realtime", action="store_true", help="context loops (and the bare loops) with SCHED_FIFO")
    args = parser.parse_args()
    activation = service_activation.measure(300, 1000.0, spin_us=args.spin_us, realtime=args.realtime)
    print(f"activation: {activation['latency_ms']}, {activation['within_2_ticks']:.3f} within 2 ticks", flush=True)
    jitter, floors = [], []
    for n in (1, 4, 16):
        floors.append(service_jitter.baseline(n, 4.0, args.spin_us, args.realtime))
        jitter.append(service_jitter.measure(n, args.seconds, spin_us=args.spin_us, realtime=args.realtime))
        print(service_jitter.bare_line(floors[-1]), flush=True)
        print(service_jitter.line(jitter[-1]), flush=True)
    throughput = [service_throughput.measure(n) for n in (1, 4)]
    a = activation["latency_ms"]
    sched = "SCHED_FIFO" if args.realtime else "normal scheduling"
    print(f"\n{sched}, spin {args.spin_us:g} us\n\n| measurement | result | target |\n|---|---|---|")
    print(f"| activation put -> first tick using it, 1 kHz, {activation['trials']} trials | p50 {a['p50']:.2f} ms, "
          f"p99 {a['p99']:.2f} ms, max {a['max']:.1f} ms; {100 * activation['within_2_ticks']:.1f} % within 2 ticks "
          f"| within 2 ticks |")
    for r, f in zip(jitter, floors):
        e, b = r["period_error_us"], f["period_error_us"]
        target = "p99 <= 200 us" if r["contexts"] == 4 else ""
        print(f"| period error, {r['contexts']} context(s) at 1 kHz | p50 {e['p50']:.0f} us, p99 {e['p99_median']:.0f} us "
              f"(worst context {e['p99_worst']:.0f}); missed {r['missed']} of {r['ticks']}; bare loops: p50 "
              f"{b['p50']:.0f} us, p99 {b['p99_median']:.0f} us | {target} |")
    for r in throughput:
        print(f"| state stream, {r['contexts']} context(s) at 1 kHz, a sample per tick | {r['received_per_s']:.0f} "
              f"samples/s received ({r['bytes_per_sample']:.0f} B each, {r['megabytes_per_s']:.2f} MB/s) | |")
    dump(args.json, {"activation": activation, "jitter": jitter, "bare": floors, "throughput": throughput,
                     "machine": machine()})


if __name__ == "__main__":
    main()
