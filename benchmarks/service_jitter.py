"""Tick jitter of the service: 1, 4 and 16 contexts at 1 kHz on this machine.

Each context runs the planar-arm positioning task (one group active, moving) in its own worker
process. After a warm-up, every context's deadline statistics cover its last 4096 ticks: the
period error |interval between tick starts - 1 ms|. Reported: p50 (median over the contexts of
their p50), p99 (the median context's; and the worst context's), missed deadlines, tick time.

The machine's own floor is measured next to it: N bare processes with the same schedule (the
service's ``wait_until``, phases spread over the period as the service spreads its contexts') and
60 us of busy work a period, no etasl, no Zenoh. Where the bare loop
misses its deadlines, no loop on this machine can keep them.

    .venv/bin/python benchmarks/service_jitter.py [--contexts 1 4 16] [--seconds 6] [--rate 1000] [--spin-us 0] [--realtime]
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import time

import numpy as np

from service_common import dump, machine, positioning_context, running_service, store, wait

from etasl.clients.client import EtaslClient
from etasl.service.context_runner import wait_until


def measure(contexts: int, seconds: float = 6.0, rate: float = 1000.0, spin_us: float = 0.0,
            realtime: bool = False) -> dict:
    ctx = positioning_context()
    ctx.activate_cmd("+going_to_pos1")
    with running_service(store(), spin_us=spin_us, realtime=realtime, spare_workers=2) as svc, \
            EtaslClient(svc.network) as client:
        names = [f"c{i:02d}" for i in range(contexts)]
        for name in names:  # built first, started together: a build does not compete with running loops
            client.upload_document(name, ctx, settings={"rate": rate, "decimation": 100, "autostart": False})
        for name in names:
            client.control(name, "start")
        wait(lambda: all(s["tick"] > 500 for s in client.statuses().values()))
        time.sleep(seconds)
        statuses = client.statuses()
    d = [statuses[n]["deadlines"] for n in names]
    p50 = [x["period_error_us"]["p50"] for x in d]
    p99 = [x["period_error_us"]["p99"] for x in d]
    return {"contexts": contexts, "rate": rate, "spin_us": spin_us, "realtime": realtime,
            "scheduling": statuses[names[0]].get("scheduling"),
            "period_error_us": {"p50": statistics.median(p50), "p99_worst": max(p99), "p99_median": statistics.median(p99),
                                "max": max(x["period_error_us"]["max"] for x in d)},
            "missed": sum(x["missed"] for x in d), "ticks": sum(x["ticks"] for x in d),
            "compute_us_mean": statistics.mean(x["compute_us"]["mean"] for x in d), "window": d[0]["window"],
            "machine": machine()}


def _bare_loop(seconds: float, spin: float, realtime: bool, phase: float, period: float, out) -> None:
    import ctypes
    import os

    ctypes.CDLL(None).prctl(29, 1, 0, 0, 0)
    if realtime:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        except OSError:
            pass
    errors = []
    deadline = (int(time.monotonic() / period) + 1) * period + phase * period
    last, end = None, deadline + seconds
    while deadline < end:
        start = time.monotonic()
        if last is not None:
            errors.append(abs(start - last - period))
        last = start
        busy = time.perf_counter() + 60e-6
        while time.perf_counter() < busy:
            pass
        deadline += period
        if time.monotonic() > deadline + period:
            deadline, last = time.monotonic(), None
        wait_until(deadline, spin)
    out.put(np.array(errors))


def baseline(contexts: int, seconds: float = 4.0, spin_us: float = 0.0, realtime: bool = False,
             rate: float = 1000.0) -> dict:
    """The floor of this machine: bare processes on the same schedule."""
    queue = multiprocessing.Queue()
    processes = [multiprocessing.Process(target=_bare_loop,
                                         args=(seconds, spin_us * 1e-6, realtime, k / contexts, 1.0 / rate, queue))
                 for k in range(contexts)]
    for p in processes:
        p.start()
    errors = [queue.get() * 1e6 for _ in processes]
    for p in processes:
        p.join()
    p99 = [float(np.percentile(e, 99)) for e in errors]
    return {"contexts": contexts, "bare": True, "spin_us": spin_us, "realtime": realtime, "rate": rate,
            "period_error_us": {"p50": statistics.median(float(np.percentile(e, 50)) for e in errors),
                                "p99_median": statistics.median(p99), "p99_worst": max(p99),
                                "max": max(float(e.max()) for e in errors)}}


def bare_line(r: dict) -> str:
    e = r["period_error_us"]
    sched = "SCHED_FIFO" if r["realtime"] else "normal"
    return (f"{r['contexts']:>2} bare loop(s) at {r['rate']:g} Hz (spin {r['spin_us']:g} us, {sched}): period error p50 {e['p50']:.1f} us, "
            f"p99 {e['p99_median']:.1f} us (worst {e['p99_worst']:.1f}), max {e['max']:.0f} us")


def line(r: dict) -> str:
    e = r["period_error_us"]
    return (f"{r['contexts']:>2} context(s) at {r['rate']:g} Hz (spin {r['spin_us']:g} us, {r['scheduling']}): "
            f"period error p50 {e['p50']:.1f} us, p99 {e['p99_median']:.1f} us (worst context {e['p99_worst']:.1f}), "
            f"max {e['max']:.0f} us; missed {r['missed']} of {r['ticks']}; tick {r['compute_us_mean']:.0f} us")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--contexts", type=int, nargs="+", default=[1, 4, 16])
    parser.add_argument("--seconds", type=float, default=6.0)
    parser.add_argument("--rate", type=float, default=1000.0, help="ticks per second (default 1000)")
    parser.add_argument("--spin-us", type=float, default=0.0)
    parser.add_argument("--realtime", action="store_true")
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    results, floors = [], []
    for n in args.contexts:
        floors.append(baseline(n, args.seconds, args.spin_us, args.realtime, args.rate))
        print(bare_line(floors[-1]), flush=True)
        results.append(measure(n, args.seconds, args.rate, spin_us=args.spin_us, realtime=args.realtime))
        print(line(results[-1]), flush=True)
    dump(args.json, {"runs": results, "bare": floors})


if __name__ == "__main__":
    main()
