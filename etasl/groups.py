"""Groups of constraints and monitors: hierarchical names rooted at ``global``, activated by name.

``activate_cmd("+a -b -c*")`` (tokens split on spaces, commas and semicolons): ``+name`` activates,
``-name`` deactivates, ``-prefix*`` deactivates every active group whose name starts with prefix,
``-*`` deactivates all.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from .errors import SpecError

ROOT = "global"


@dataclass
class Groups:
    """The group stack used while a spec is being defined, and the set of active groups."""

    known: list[str] = field(default_factory=lambda: [ROOT])
    stack: list[str] = field(default_factory=lambda: [ROOT])
    active: set[str] = field(default_factory=lambda: {ROOT})
    version: int = 0  # counts changes of the active set, so users can cache per active set cheaply

    @property
    def current(self) -> str:
        return self.stack[-1]

    def push(self, name: str) -> str:
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_:\-]+", name):
            raise SpecError(f"pushGroup: group name {name!r} must be a non-empty word (letters, digits, _ : -)")
        full = f"{self.current}.{name}"
        if full not in self.known:
            self.known.append(full)
        self.stack.append(full)
        return full

    def pop(self) -> str:
        if len(self.stack) == 1:
            raise SpecError("popGroup: the group stack is at 'global'; there is no pushGroup to undo")
        return self.stack.pop()

    def resolve(self, name: str) -> str:
        """A known full group name for ``name``; ``global.`` may be left out."""
        for candidate in (name, f"{ROOT}.{name}"):
            if candidate in self.known:
                return candidate
        raise SpecError(f"unknown group {name!r}; known groups: {', '.join(self.known)}")

    def restore(self, active) -> None:
        """Sets the active set as a whole (restoring a stored state); every name must be known."""
        names = {self.resolve(name) for name in active}
        if names != self.active:
            self.active = names
            self.version += 1

    def apply(self, cmd: str) -> tuple[set[str], set[str]]:
        """Carries out an activate_cmd string; returns (the groups named with +, the groups deactivated).

        The whole command is checked before anything changes, so a bad token leaves the set as it was.
        """
        if not isinstance(cmd, str):
            raise SpecError(f"activate_cmd takes a string, got {type(cmd).__name__}")
        tokens = [t for t in re.split(r"[\s,;]+", cmd) if t]
        active, started = set(self.active), set()
        for token in tokens:
            sign, name = token[0], token[1:]
            if sign not in "+-" or not name:
                raise SpecError(f"activate_cmd {cmd!r}: token {token!r} must be +name, -name or -prefix*")
            if sign == "-" and name.endswith("*"):
                prefix = name[:-1]
                active = {g for g in active if not (g.startswith(prefix) or g.startswith(f"{ROOT}.{prefix}"))}
            elif sign == "+":
                group = self.resolve(name)
                active.add(group)
                started.add(group)
            else:
                active.discard(self.resolve(name))
        deactivated = self.active - active
        if active != self.active:
            self.version += 1
        self.active = active
        return started & active, deactivated
