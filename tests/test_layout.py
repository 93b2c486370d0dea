"""The dependency direction of the packages (see the README, "Layout"): clients -> core, dashboard;
service -> core, fsm, estimators, drivers (the driver contract's payloads), dashboard; estimators -> core, dashboard (its command line's --rerun); fsm -> core; drivers -> core; pbd -> core; dashboard -> core; nothing
imports clients or service.
The core's command line loads the other packages' subcommands (and etasl.fsm's ``simulate --fsm``,
etasl.dashboard's ``simulate --rerun``) through entry points; the Lua front-end loads plug-in libraries (``require("pbd")``) the same way.
etasl.pbd (etasl/pbd/) and etasl.dashboard (etasl/dashboard.py) live in the etasl folder but are
plug-ins: the core names neither."""

import ast
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
OUTSIDE_CORE = ("fsm", "estimators", "service", "clients", "drivers", "pbd", "dashboard")
FOLDERS = {"etasl": "core", "fsm": "fsm", "estimators": "estimators", "service": "service", "clients": "clients",
           "drivers": "drivers"}
#: Plug-ins inside the etasl folder: the first part of their path below it.
PLUGINS_IN_CORE_FOLDER = {"pbd": "pbd", "dashboard.py": "dashboard"}
ALLOWED = {"core": {"core"}, "fsm": {"core", "fsm"}, "estimators": {"core", "estimators", "dashboard"},
           "service": {"core", "fsm", "estimators", "service", "drivers", "dashboard"},
           "clients": {"core", "clients", "dashboard"}, "drivers": {"core", "drivers"}, "pbd": {"core", "pbd"},
           "dashboard": {"core", "dashboard"}}


def package_of(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "etasl":
        return None
    return parts[1] if len(parts) > 1 and parts[1] in OUTSIDE_CORE else "core"


def imported_packages(source: str, package: list[str]) -> set[str]:
    """The etasl packages a module of ``package`` (e.g. ["etasl", "solver"]) imports, relative imports
    resolved, imports inside functions included."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            names = [".".join(base + ([node.module] if node.module else []))]
        else:
            continue
        found |= {p for p in map(package_of, names) if p is not None}
    return found


def package_of_file(path: Path, folder: str) -> list[str]:
    return (["etasl"] if folder == "etasl" else ["etasl", folder]) + list(path.relative_to(ROOT / folder).parent.parts)


def kind_of_file(path: Path, folder: str) -> str:
    """The package a source file belongs to: its folder's, or a plug-in's inside the etasl folder."""
    first = path.relative_to(ROOT / folder).parts[0]
    return PLUGINS_IN_CORE_FOLDER.get(first, FOLDERS[folder]) if folder == "etasl" else FOLDERS[folder]


def wrong_imports(folder: str) -> list[str]:
    wrong = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        imported = imported_packages(path.read_text(), package_of_file(path, folder))
        wrong += [f"{path.relative_to(ROOT)} imports etasl.{p}" for p in imported - ALLOWED[kind_of_file(path, folder)]]
    return wrong


@pytest.mark.parametrize("folder", sorted(FOLDERS))
def test_imports_follow_the_dependency_direction(folder):
    wrong = wrong_imports(folder)
    assert not wrong, "; ".join(wrong)


def test_simulate_rerun_comes_to_the_core_through_an_entry_point():
    """``simulate --rerun`` is etasl.dashboard's, added as ``simulate --fsm`` is etasl.fsm's."""
    commands = {e.name: e.value for e in metadata.entry_points(group="etasl.commands")}
    assert commands["dashboard"] == "etasl.dashboard:add_simulate_rerun"
    from etasl.cli import build_parser

    simulate = build_parser()._subparsers._group_actions[0].choices["simulate"]
    options = {o for action in simulate._actions for o in action.option_strings}
    assert {"--rerun", "--robot", "--rerun-linger", "--fsm"} <= options


def test_pbd_comes_to_the_core_through_entry_points():
    """require("pbd"), its table constructor and object kind, and `etasl pbd` are entry points; the
    core's Lua libraries, field checks and command line name none of it."""
    libraries = {e.name: e.value for e in metadata.entry_points(group="etasl.lua_libraries")}
    commands = {e.name: e.value for e in metadata.entry_points(group="etasl.commands")}
    assert libraries["pbd"] == "etasl.pbd.lua_library:LIBRARY"
    assert commands["pbd"] == "etasl.pbd.commands:add_pbd_commands"
    from etasl.lua import LIBRARIES

    assert "pbd" not in LIBRARIES and not (ROOT / "etasl" / "lua" / "lib" / "pbd.lua").exists()
    naming = [str(p.relative_to(ROOT)) for p in sorted((ROOT / "etasl").rglob("*.py"))
              if kind_of_file(p, "etasl") == "core" and "DemonstratedTrajectory" in p.read_text()]
    assert not naming, f"the core names DemonstratedTrajectory: {', '.join(naming)}"


PROBE = """
import sys
from etasl.context import Context
from etasl.lua.loader import LuaOptions, LuaSession
session = LuaSession(Context(), {}, LuaOptions())
session.sandbox.run(session.sandbox.load('require("context")', "=probe")[0], what="probe")
print("models" if any(m in sys.modules for m in ("etasl.pbd.task", "etasl.pbd.trajectory")) else "none")
session.sandbox.run(session.sandbox.load('require("pbd")', "=probe")[0], what="probe")
from etasl.cli import build_parser
build_parser()
print("rerun" if "rerun" in sys.modules else "no rerun")
"""


def test_a_lua_spec_without_require_pbd_loads_no_pbd_model_and_the_command_line_no_rerun():
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["none", "no", "rerun"]


def test_the_checker_sees_absolute_relative_and_late_imports():
    source = "from ..fsm import engine\nimport etasl.service.keys\ndef f():\n    from .x import y\n"
    assert imported_packages(source, ["etasl", "solver"]) == {"fsm", "service", "core"}  # ..fsm: etasl.fsm
    assert imported_packages("from .. import errors\n", ["etasl", "clients"]) == {"core"}
    assert imported_packages("def f():\n    from etasl.clients import cli\n", ["etasl"]) == {"clients"}
    assert imported_packages("from ..pbd.task import DemonstratedTrajectory\n", ["etasl", "lua"]) == {"pbd"}
    assert imported_packages("from .dashboard import Dashboard\n", ["etasl"]) == {"dashboard"}
    assert kind_of_file(ROOT / "etasl" / "pbd" / "task.py", "etasl") == "pbd"
    assert kind_of_file(ROOT / "etasl" / "lua" / "api.py", "etasl") == "core"


@pytest.mark.parametrize("group", ["etasl.commands", "etasl.lua_libraries", "etasl.document_sections",
                                   "etasl.upload_files", "etasl.lua_functions", "etasl.no_such_group"])
def test_the_entry_points_read_once_are_the_installed_ones(group):
    from etasl import plugins

    assert sorted(plugins.entry_points(group)) == sorted(metadata.entry_points(group=group))
