"""The statechart parts of the ``etasl`` command: ``simulate ... --fsm FILE`` and ``fsm draw FILE``.

``simulate`` belongs to the core; this package adds its ``--fsm`` option and the coordination that
the option asks for, so the core's command line names no statechart code."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

from .engine import Statechart
from .loader import load_statechart
from .machine import build


def prepare_statechart(path: str, ctx) -> Statechart:
    """Loads and builds a statechart for a run on ``ctx``; prints its warnings on stderr."""
    from .coordinator import statechart_warnings

    machine = build(load_statechart(path))
    for warning in statechart_warnings(machine, ctx):
        print(f"warning: {path}: {warning}", file=sys.stderr)
    return Statechart(machine)


@dataclass(frozen=True)
class StatechartRun:
    """``simulate --fsm``: the statechart that coordinates a run, and what the command reports of it."""

    statechart: Statechart

    def coordinate(self, controller):
        from .coordinator import Coordinator

        return Coordinator(controller, self.statechart)

    def summary(self) -> str:
        return summary(self.statechart)


def coordination_from_args(args: argparse.Namespace, ctx) -> StatechartRun | None:
    return StatechartRun(prepare_statechart(args.fsm, ctx)) if args.fsm else None


def summary(statechart: Statechart) -> str:
    """The end of a run, for the command's report."""
    text = f"statechart in {statechart.active_leaf or 'no state'}"
    return text + (f" (stopped: {statechart.error})" if statechart.error else "")


def _draw(args: argparse.Namespace) -> int:
    from .draw import write_pictures

    machine = build(load_statechart(args.fsm))
    for warning in machine.warnings:
        print(f"warning: {args.fsm}: {warning}", file=sys.stderr)
    prefix = Path(args.out) if args.out else Path(args.fsm).with_suffix("")
    written = write_pictures(machine, prefix, title=Path(args.fsm).stem)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def add_fsm_commands(commands) -> None:
    """Adds ``fsm draw`` to the ``etasl`` command's subcommands and ``--fsm`` to ``simulate``."""
    simulate = commands.choices.get("simulate")
    if simulate is not None:
        simulate.add_argument("--fsm", help="a statechart (rFSM .lua or Python .py) coordinating the spec's groups; "
                              "the trace gains the column fsm_state")
        simulate.set_defaults(coordination=coordination_from_args)
    fsm = commands.add_parser("fsm", help="statecharts (rFSM .lua or Python .py files)")
    sub = fsm.add_subparsers(dest="fsm_command", required=True)
    draw = sub.add_parser("draw", help="write a statechart as Graphviz dot and Mermaid text (and PNG with Graphviz)")
    draw.add_argument("fsm", help="the statechart file (.lua returning rfsm.state{...}, or .py with def statechart())")
    draw.add_argument("--out", help="prefix of the files written (default: the statechart file without its suffix)")
    draw.set_defaults(run=_draw)
