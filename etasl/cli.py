"""The ``etasl`` command."""

from __future__ import annotations

import argparse
import sys
from importlib import metadata

from . import plugins
from .errors import EtaslError

#: Packages outside the core add their subcommands through this entry-point group (pyproject.toml).
COMMANDS_GROUP = "etasl.commands"
COMMAND_ORDER = ("fsm", "serve", "clients", "estimators")  # the order of the help text


def _simulate(args: argparse.Namespace) -> int:
    """A watchdog process bounds the spec's Lua and the statechart's hooks from outside (etasl.watchdog):
    if one does not return, it says which and ends the run; the sandbox's own limits come first."""
    from . import watchdog

    guard = watchdog.ProcessWatchdog()
    previous = watchdog.install(guard)
    try:
        return _run_simulation(args)
    finally:
        watchdog.install(previous)
        guard.close()


def _run_simulation(args: argparse.Namespace) -> int:
    from .controller import ControllerSettings
    from .progress import Progress
    from .sim import simulate
    from .specfile import load_spec_files, parse_settings

    ctx = load_spec_files(args.spec, parse_settings(args.set), lua_options=_lua_options(args))
    settings = ControllerSettings(backend=args.backend, regularization=args.regularization, native=args.native)
    bar = Progress("simulate") if sys.stderr.isatty() and args.duration / args.dt > 2000 else None
    coordination = args.coordination(args, ctx) if args.coordination else None  # e.g. etasl.fsm's --fsm
    coordinate = coordination.coordinate if coordination else None
    view = args.view(args) if args.view else None  # e.g. etasl.dashboard's --rerun: sees each tick
    hooks = {"before_tick": view.before_tick, "on_tick": view.on_tick} if view else {}
    try:
        trace = simulate(ctx, args.duration, args.dt, settings, progress=bar,
                         coordination=view.coordinated(coordinate) if view and coordinate else coordinate, **hooks)
    except BaseException:
        if view:
            view.close()
        raise
    finally:
        if bar:
            bar.close()
    if args.out:
        trace.write(args.out)
    for warning in trace.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    fired = [e for e in trace.events if e]
    print(f"simulated {len(trace.rows)} ticks of {args.dt} s ({trace.rows[-1][0] if trace.rows else 0:.3f} s); "
          f"{len(fired)} tick(s) with events" + (f"; trace in {args.out}" if args.out else "")
          + (f"; {coordination.summary()}" if coordination else ""))
    if trace.error:
        print(f"error: {trace.error}", file=sys.stderr)
    code = 1 if trace.error else 0
    if view is not None:
        view.finish(code)
    return code


def _lua_options(args: argparse.Namespace):
    from .lua import LuaOptions

    defaults = LuaOptions()
    return LuaOptions(
        max_memory=int(args.lua_max_memory * 2**20) if args.lua_max_memory else defaults.max_memory,
        max_instructions=args.lua_max_instructions or defaults.max_instructions,
        max_seconds=args.lua_max_seconds or defaults.max_seconds,
        allow_local_require=args.allow_require,
        crospi=_crospi_setup(args),
    )


def _crospi_setup(args: argparse.Namespace):
    from .specfile import crospi_setup

    return crospi_setup(args.package, args.setup, args.params, args.skill, args.set)


class LineFormatter(argparse.HelpFormatter):
    """Descriptions and epilogs keep their line breaks: each line is wrapped on its own, and an
    indented line (an example command) is left as it is."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        lines = []
        for line in text.splitlines():
            lines.append(indent + line if line.startswith(" ") else super()._fill_text(line, width, indent))
        return "\n".join(lines)


class CommandParser(argparse.ArgumentParser):
    """The parser of ``etasl`` and of each subcommand (argparse makes them of its parent's class): a
    LineFormatter by default, and ``dash_words=True`` for a command whose positional words may start
    with one '-' (``etasl activate demo +a -b``): such a word that is none of its options is positional."""

    def __init__(self, *args, dash_words: bool = False, **kwargs):
        kwargs.setdefault("formatter_class", LineFormatter)
        super().__init__(*args, **kwargs)
        self.dash_words = dash_words

    def _parse_optional(self, arg_string: str):
        if (self.dash_words and arg_string[:1] == "-" and arg_string[1:2] not in ("", "-")
                and arg_string not in self._option_string_actions):
            return None
        return super()._parse_optional(arg_string)


def version() -> str:
    try:
        return metadata.version("etasl")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    from .solver.qp import BACKENDS

    parser = CommandParser(prog="etasl", description="eTaSL task specifications and controller",
                           epilog="examples:\n  etasl simulate task.lua --duration 5 --out trace.csv\n"
                                  "  etasl serve\n  etasl upload demo task.lua\n"
                                  "`etasl COMMAND --help` tells more of each command.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                     help="one of these (etasl COMMAND --help tells more):")
    sim = commands.add_parser("simulate", help="run a spec on the simulated robot and write a trace",
                              epilog="examples:\n  etasl simulate task.lua --duration 5 --out trace.csv\n"
                                     "  etasl simulate robot.lua task.lua --set speed=0.2 --backend piqp\n"
                                     "  etasl simulate task.py --fsm task.fsm.lua --rerun")
    sim.add_argument("spec", nargs="+", help="spec files (.py with def spec(ctx), .lua, or a .json document), in order")
    sim.add_argument("--duration", type=float, default=10.0, help="seconds to simulate (default 10)")
    sim.add_argument("--dt", type=float, default=0.01, help="sample time in seconds (default 0.01)")
    sim.add_argument("--out", help="write the trace to this file: CSV, or for a name ending in .mcap MCAP with ROS 2 "
                                   "messages (joint states, Frame outputs as tf, events, statechart state)")
    sim.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a parameter for the spec")
    sim.add_argument("--backend", choices=BACKENDS, default=BACKENDS[0],
                     help=f"QP backend ({', '.join(BACKENDS)}; default {BACKENDS[0]})")
    sim.add_argument("--regularization", type=float, default=None,
                     help="the regularization mu (default: the spec's solver property, else 1e-4)")
    sim.add_argument("--native", action="store_true", help="build generated C code in the background")
    sim.add_argument("--allow-require", action="store_true",
                     help="let Lua specs require .lua files that are beside them")
    sim.add_argument("--lua-max-memory", type=float, default=None, metavar="MIB",
                     help="memory cap of a Lua spec in MiB (default 64)")
    sim.add_argument("--lua-max-instructions", type=int, default=None, metavar="N",
                     help="instruction cap of a Lua spec (default 50,000,000)")
    sim.add_argument("--lua-max-seconds", type=float, default=None, metavar="S",
                     help="CPU-time cap of a Lua spec in seconds (default 30); a watchdog ends the run "
                          "if the spec's Lua runs 1.5 times that plus 1 s")
    sim.add_argument("--package", action="append", default=[], metavar="NAME=DIR",
                     help="a package for libamentlua's get_package_share_directory and $[NAME]/ paths (repeatable; "
                          "also ETASL_PACKAGE_PATH)")
    sim.add_argument("--setup", metavar="FILE", help="a crospi *.setup.json: the robot of task_requirements' robot_model")
    sim.add_argument("--params", metavar="FILE", help="task parameters: a crospi task list (with --skill) or a JSON object")
    sim.add_argument("--skill", metavar="NAME", help="the task of --params whose parameters the task file gets")
    # packages add options through etasl.commands entry points: a coordination of the groups (etasl.fsm:
    # --fsm) and a view of each tick (etasl.dashboard: --rerun), as factories of the parsed arguments
    sim.set_defaults(run=_simulate, coordination=None, view=None)
    order = {name: i for i, name in enumerate(COMMAND_ORDER)}
    for entry in sorted(plugins.entry_points(COMMANDS_GROUP), key=lambda e: order.get(e.name, len(order))):
        try:
            entry.load()(commands)
        except Exception as error:  # one broken package must not take the other commands with it
            print(f"etasl: the commands of {entry.value} are not available: {type(error).__name__}: {error}",
                  file=sys.stderr)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except EtaslError as error:
        print(f"etasl: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
