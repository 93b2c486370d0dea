"""``etasl serve``: the command line of the controller service, and the network options it shares
with the client commands (``etasl upload``, ``activate``, ``control``, ``watch``, ``status``, ``ls``)."""

from __future__ import annotations

import argparse
import os
import signal
from pathlib import Path

from .config import DEFAULT_ENDPOINT, Limits, NetworkConfig, ServiceConfig, default_store
from .dashboard import TARGETS, web_ports  # rerun itself is imported only when a Dashboard is made
from .errors import ServiceError
from .keys import DEFAULT_PREFIX

PASSWORD_VARIABLE = "ETASL_ZENOH_PASSWORD"


def add_network_arguments(parser: argparse.ArgumentParser, serving: bool) -> None:
    """Zenoh options: endpoints, a Zenoh configuration file, user/password, TLS."""
    group = parser.add_argument_group("Zenoh")
    if serving:
        group.add_argument("--listen", action="append", metavar="ENDPOINT",
                           help=f"an endpoint to listen on (repeatable; default {DEFAULT_ENDPOINT})")
    group.add_argument("--connect", action="append", metavar="ENDPOINT",
                       help="an endpoint to connect to (repeatable)" + ("" if serving else f"; default {DEFAULT_ENDPOINT}"))
    group.add_argument("--mode", choices=("peer", "client", "router"), default="peer", help="Zenoh mode (default peer)")
    group.add_argument("--zenoh-config", metavar="FILE", help="a Zenoh configuration file (JSON5); the options here go on top")
    group.add_argument("--cfg", action="append", default=[], metavar="PATH:VALUE",
                       help="a Zenoh configuration entry, VALUE in JSON5 (repeatable), as for the zenoh command")
    group.add_argument("--prefix", default=DEFAULT_PREFIX, help=f"the key prefix of the service (default {DEFAULT_PREFIX})")
    group.add_argument("--user", help="Zenoh user name (user/password authentication)")
    group.add_argument("--password", help=f"Zenoh password (or set {PASSWORD_VARIABLE})")
    if serving:
        group.add_argument("--auth-dictionary", metavar="FILE",
                           help="accept only the user:password lines of this file (enables authentication)")
    group.add_argument("--tls-root-ca", metavar="FILE", help="TLS: the certificate authority to trust")
    group.add_argument("--tls-certificate", metavar="FILE",
                       help="TLS: " + ("the service's certificate" if serving else "this client's certificate (mTLS)"))
    group.add_argument("--tls-private-key", metavar="FILE", help="TLS: the private key of that certificate")
    group.add_argument("--tls-mtls", action="store_true", help="TLS: both sides show certificates")


def network_from_args(args: argparse.Namespace, serving: bool) -> NetworkConfig:
    password = args.password if args.password is not None else os.environ.get(PASSWORD_VARIABLE) if args.user else None
    default = () if args.zenoh_config else (DEFAULT_ENDPOINT,)  # a configuration file has its own endpoints
    endpoints = dict(listen=tuple(args.listen or default), connect=tuple(args.connect or ())) if serving \
        else dict(listen=(), connect=tuple(args.connect or default))
    return NetworkConfig(mode=args.mode, config_file=args.zenoh_config, options=tuple(args.cfg), user=args.user,
                         password=password, dictionary_file=getattr(args, "auth_dictionary", None),
                         tls_certificate=args.tls_certificate, tls_private_key=args.tls_private_key,
                         tls_root_ca=args.tls_root_ca, tls_mtls=args.tls_mtls, **endpoints)


def rerun_target(values: list[str] | None) -> str | None:
    """``--rerun`` alone: spawn a viewer; ``--rerun web [PORT [GRPC_PORT]]``; ``--rerun grpc [URL]``;
    ``--rerun FILE.rrd``."""
    if values is None:
        return None
    if not values:
        return "spawn"
    target = " ".join(values)
    if values[0] == "web":
        web_ports(target, name=f"--rerun {target}")
    elif len(values) > 2 or (len(values) == 2 and values[0] != "grpc"):
        raise ServiceError(f"--rerun {target}: use {TARGETS}")
    return target


def add_serve_command(commands: argparse._SubParsersAction) -> None:
    serve = commands.add_parser("serve", help="run the controller service (contexts over Zenoh)",
                                description="A long-running controller service: contexts uploaded, activated "
                                            "and watched over Zenoh (see the README for the key space).")
    add_network_arguments(serve, serving=True)
    serve.add_argument("--store", metavar="DIR", help=f"where uploaded specs and settings are kept (default {default_store()})")
    serve.add_argument("--no-store", action="store_true", help="keep nothing on disk")
    serve.add_argument("--rerun", nargs="*", metavar="TARGET",
                       help="stream every context to Rerun: spawn (default), web [PORT [GRPC_PORT]] "
                            "(defaults 9090, 9876; listens on all interfaces), grpc [URL], or FILE.rrd")
    serve.add_argument("--spin-us", type=float, default=0.0,
                       help="busy-wait the last microseconds of each period (lower jitter, more CPU; default 0)")
    serve.add_argument("--realtime", action="store_true", help="run context loops with SCHED_FIFO where allowed")
    serve.add_argument("--max-upload-bytes", type=int, default=Limits.upload_bytes, help="largest upload accepted")
    serve.add_argument("--max-contexts", type=int, default=Limits.contexts, help="most contexts held")
    serve.add_argument("--build-timeout", type=float, default=Limits.build_seconds,
                       help="seconds a spec may take to build before it is refused")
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


def run_serve(args: argparse.Namespace) -> int:
    """Runs until Ctrl-C or SIGTERM, then stops every context with its robot at rest."""
    from .server import Service

    service = Service(config_from_args(args), log=lambda text: print(text, flush=True))
    previous = {s: signal.signal(s, lambda *_: service.request_stop()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        service.start()
        service.wait()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        service.stop()
    return 0

