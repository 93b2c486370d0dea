"""The dependency direction of the packages (see the README, "Layout"): clients -> core;
service -> core, fsm, estimators; estimators -> core; fsm -> core; nothing imports clients or service.
The core's command line loads the other packages' subcommands through entry points, and its
``simulate --fsm`` option imports etasl.fsm when it is used."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
OUTSIDE_CORE = ("fsm", "estimators", "service", "clients")
FOLDERS = {"etasl": "core", "fsm": "fsm", "estimators": "estimators", "service": "service", "clients": "clients"}
ALLOWED = {"core": {"core"}, "fsm": {"core", "fsm"}, "estimators": {"core", "estimators"},
           "service": {"core", "fsm", "estimators", "service"}, "clients": {"core", "clients"}}
LAZY_EXCEPTIONS = {("etasl/cli.py", "fsm")}  # simulate --fsm


def package_of(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "etasl":
        return None
    return parts[1] if len(parts) > 1 and parts[1] in OUTSIDE_CORE else "core"


def imported_packages(path: Path, folder: str) -> set[str]:
    """The etasl packages a file imports (relative imports resolved against its package)."""
    package = ["etasl"] if folder == "etasl" else ["etasl", folder]
    package += list(path.relative_to(ROOT / folder).parent.parts)
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            names = [".".join(base + ([node.module] if node.module else []))]
        else:
            continue
        found |= {p for p in map(package_of, names) if p is not None}
    return found


@pytest.mark.parametrize("folder", sorted(FOLDERS))
def test_imports_follow_the_dependency_direction(folder):
    owner = FOLDERS[folder]
    wrong = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        name = str(path.relative_to(ROOT))
        for package in imported_packages(path, folder) - ALLOWED[owner]:
            if (name, package) not in LAZY_EXCEPTIONS:
                wrong.append(f"{name} imports etasl.{package}")
    assert not wrong, "; ".join(wrong)


def test_the_checker_resolves_absolute_and_relative_imports():
    assert imported_packages(ROOT / "clients" / "client.py", "clients") == {"core"}
    assert "fsm" in imported_packages(ROOT / "etasl" / "cli.py", "etasl")
    assert {"core", "estimators", "fsm"} <= imported_packages(ROOT / "service" / "context_runner.py", "service") | \
        imported_packages(ROOT / "service" / "statechart.py", "service")
