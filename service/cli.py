"""``etasl serve``: the command line of the controller service."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

from etasl.dashboard import rerun_target
from etasl.ending import end_without_finalization
from etasl.network.arguments import add_network_arguments, network_from_args

from .config import Limits, ServiceConfig, default_store


def add_serve_command(commands: argparse._SubParsersAction) -> None:
    serve = commands.add_parser("serve", help="run the controller service (contexts over Zenoh)",
                                description="A long-running controller service: contexts uploaded, activated "
                                            "and watched over Zenoh (see docs/service.md for the key space).",
                                epilog="examples:\n  etasl serve\n  etasl serve --listen tcp/0.0.0.0:7447 "
                                       "--auth-dictionary users.txt --store /var/lib/etasl\n"
                                       "  etasl serve --no-store --rerun web")
    add_network_arguments(serve, serving=True)
    serve.add_argument("--store", metavar="DIR", help=f"where uploaded specs and settings are kept (default {default_store()})")
    serve.add_argument("--no-store", action="store_true", help="keep nothing on disk")
    serve.add_argument("--rerun", nargs="*", metavar="TARGET",
                       help="stream every context to Rerun: spawn (default), web [PORT [GRPC_PORT]] "
                            "(defaults 9090, 9876; listens on all interfaces), grpc [URL], or FILE.rrd")
    serve.add_argument("--spin-us", type=float, default=0.0,
                       help="busy-wait the last microseconds of each period (lower jitter, more CPU; default 0)")
    serve.add_argument("--realtime", action="store_true", help="run context loops with SCHED_FIFO where allowed")
    serve.add_argument("--max-upload-bytes", type=int, default=Limits.upload_bytes, metavar="N",
                       help=f"largest upload accepted, in bytes (default {Limits.upload_bytes}; a client then needs "
                            "etasl upload --max-upload-bytes N for uploads beyond the default's message size)")
    serve.add_argument("--max-contexts", type=int, default=Limits.contexts,
                       help=f"most contexts held (default {Limits.contexts})")
    serve.add_argument("--build-timeout", type=float, default=Limits.build_seconds,
                       help=f"seconds a spec may take to build before it is refused (default {Limits.build_seconds:g})")
    serve.add_argument("--worker-memory", type=float, default=Limits.worker_bytes / 2**20, metavar="MIB",
                       help="address space of each context's worker process in MiB (default 4096)")
    serve.add_argument("--spare-workers", type=int, default=1, help="worker processes started ahead (default 1)")
    serve.set_defaults(run=run_serve)


def config_from_args(args: argparse.Namespace) -> ServiceConfig:
    limits = Limits(upload_bytes=args.max_upload_bytes, contexts=args.max_contexts, build_seconds=args.build_timeout,
                    worker_bytes=int(args.worker_memory * 2**20))
    store = None if args.no_store else Path(args.store) if args.store else default_store()
    return ServiceConfig(network=network_from_args(args, serving=True), prefix=args.prefix, store=store, limits=limits,
                         spin_us=args.spin_us, realtime=args.realtime, spare_workers=args.spare_workers,
                         rerun=rerun_target(args.rerun))


class LogLines:
    """Writes the service's log lines to standard output. Once that is closed (the reader of a pipe
    is gone), says so in one line on standard error and writes there from then on; standard output
    then goes to /dev/null, so that neither the exit nor a worker meets the closed pipe again."""

    def __init__(self) -> None:
        self.stream = sys.stdout

    def __call__(self, text: str) -> None:
        try:
            print(text, file=self.stream, flush=True)
        except (OSError, ValueError) as error:
            if self.stream is not sys.stdout:
                return  # standard error is closed too: nowhere left to say anything
            self.stream = sys.stderr
            self._silence_stdout()
            self(f"etasl service: standard output is closed ({getattr(error, 'strerror', None) or error}); "
                 "log lines go to standard error")
            self(text)

    @staticmethod
    def _silence_stdout() -> None:
        try:
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, sys.stdout.fileno())
            os.close(null)
        except (OSError, ValueError):
            pass


def run_serve(args: argparse.Namespace) -> int:
    """Runs until Ctrl-C or SIGTERM, then stops every context with its robot at rest."""
    from .server import Service

    service = Service(config_from_args(args), log=LogLines())
    previous = {s: signal.signal(s, lambda *_: service.request_stop()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        service.start()
        service.wait()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        service.stop()
    # Zenoh's threads call into Python: one doing so while the interpreter finalizes aborts the process
    # ("FATAL: exception not rethrown"), and everything is stored and closed by now
    end_without_finalization(0)
    return 0

