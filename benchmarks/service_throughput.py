"""State stream throughput: samples per second a client receives from the service.

N contexts tick at 1 kHz with decimation 1 (a state sample every tick, with the constraint errors
and monitor values); one client subscribes to ``etasl/*/state`` and counts what arrives in a window
of a few seconds. Also: the size of a sample, and the time a worker spends building and sending one.

    .venv/bin/python benchmarks/service_throughput.py [--contexts 1 4] [--seconds 4]
"""

from __future__ import annotations

import argparse
import threading
import time

from service_common import dump, machine, positioning_context, running_service, store, wait

from etasl.clients.client import EtaslClient


def measure(contexts: int, seconds: float = 4.0, rate: float = 1000.0) -> dict:
    ctx = positioning_context()
    ctx.activate_cmd("+going_to_pos1")
    with running_service(store(), spare_workers=2) as svc, EtaslClient(svc.network) as client:
        names = [f"c{i:02d}" for i in range(contexts)]
        for name in names:
            client.upload_document(name, ctx, settings={"rate": rate, "decimation": 1})
        wait(lambda: all(s["tick"] > 500 for s in client.statuses().values()))
        counter = {"n": 0, "bytes": 0}
        lock = threading.Lock()

        def count(sample):
            with lock:
                counter["n"] += 1
                counter["bytes"] += len(sample.payload.to_bytes())

        subscriber = client.session.declare_subscriber(client.keys.every("state"), count)
        ticks0 = sum(s["tick"] for s in client.statuses().values())
        time.sleep(0.5)
        with lock:
            counter.update(n=0, bytes=0)
        start = time.monotonic()
        time.sleep(seconds)
        with lock:
            n, size = counter["n"], counter["bytes"]
        elapsed = time.monotonic() - start
        statuses = client.statuses()
        subscriber.undeclare()
        ticks = sum(s["tick"] for s in statuses.values()) - ticks0
        compute = [s["deadlines"]["compute_us"]["mean"] for s in statuses.values()]
    return {"contexts": contexts, "rate": rate, "received_per_s": n / elapsed, "bytes_per_sample": size / max(n, 1),
            "megabytes_per_s": size / elapsed / 1e6, "ticked_per_s": ticks / (elapsed + 0.5),
            "tick_with_sample_us": sum(compute) / len(compute), "machine": machine()}


def line(r: dict) -> str:
    return (f"{r['contexts']:>2} context(s) at {r['rate']:g} Hz, a sample per tick: received {r['received_per_s']:.0f} "
            f"samples/s ({r['megabytes_per_s']:.2f} MB/s, {r['bytes_per_sample']:.0f} B each); "
            f"ticked {r['ticked_per_s']:.0f}/s; tick incl. sample {r['tick_with_sample_us']:.0f} us")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--contexts", type=int, nargs="+", default=[1, 4])
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    results = []
    for n in args.contexts:
        results.append(measure(n, args.seconds))
        print(line(results[-1]), flush=True)
    dump(args.json, {"runs": results})


if __name__ == "__main__":
    main()
