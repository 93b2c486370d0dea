"""Latency from an activation put to the first tick that uses it, at 1 kHz.

A client puts ``+global.probe`` on ``etasl/probe/activate`` (``session.put``, as the ``zenoh``
command does) and takes the time just before; the group's monitor fires in the first tick that
solves the new active set, and the event carries that tick's start on the monotonic clock (the
same clock in both processes). latency = tick start - put; in ticks = latency / period. Between
trials the group is deactivated again; the first trials (which compile the two active sets) are
not counted.

    .venv/bin/python benchmarks/service_activation.py [--trials 300] [--rate 1000] [--realtime]
"""

from __future__ import annotations

import argparse
import queue
import time

from service_common import dump, machine, percentiles, probe_context, running_service, store

from etasl.clients.client import EtaslClient


def measure(trials: int = 300, rate: float = 1000.0, warmup: int = 5, spin_us: float = 0.0,
            realtime: bool = False) -> dict:
    period = 1.0 / rate
    with running_service(store(), spin_us=spin_us, realtime=realtime) as svc, EtaslClient(svc.network) as client:
        client.upload_document("probe", probe_context(), settings={"rate": rate, "decimation": 1000})
        probes: queue.Queue = queue.Queue()
        client.subscribe_events("probe", lambda e: probes.put(e) if e.name == "probe.e_probe" else None)
        latencies = []
        for k in range(warmup + trials):
            sent = time.monotonic()
            client.session.put(client.keys.activate("probe"), b"+global.probe")
            event = probes.get(timeout=10)
            if k >= warmup:
                latencies.append(event.monotonic - sent)
            client.activate("probe", "-global.probe")  # waits until applied
            time.sleep(period * 3.3)  # land at varying phases of the period
    ticks = [lat / period for lat in latencies]
    return {"rate": rate, "trials": trials, "realtime": realtime, "latency_ms": {k: v * 1e3 for k, v in percentiles(latencies).items()},
            "latency_ticks": percentiles(ticks), "within_2_ticks": sum(t <= 2.0 for t in ticks) / len(ticks),
            "machine": machine()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=300)
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--realtime", action="store_true", help="context loops with SCHED_FIFO")
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    r = measure(args.trials, args.rate, realtime=args.realtime)
    print(f"activation at {r['rate']:g} Hz, {r['trials']} trials: latency p50 {r['latency_ms']['p50']:.3f} ms, "
          f"p99 {r['latency_ms']['p99']:.3f} ms, max {r['latency_ms']['max']:.3f} ms; "
          f"{100 * r['within_2_ticks']:.1f}% within 2 ticks")
    dump(args.json, r)


if __name__ == "__main__":
    main()
