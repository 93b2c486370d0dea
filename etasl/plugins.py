"""Entry points of the installed packages (plug-ins: commands, Lua libraries, document sections, ...).

Read once per process: one scan reads every installed package's metadata (about 8 ms here), and a
service would otherwise pay it again for each group and each upload. A package installed while a
process runs is seen by the next process.
"""

from __future__ import annotations

import functools
from importlib import metadata


@functools.cache
def _by_group() -> dict[str, tuple[metadata.EntryPoint, ...]]:
    found = metadata.entry_points()  # SelectableGroups in 3.11, EntryPoints from 3.12: both select
    return {group: tuple(found.select(group=group)) for group in found.groups}


def entry_points(group: str) -> tuple[metadata.EntryPoint, ...]:
    """The entry points of one group."""
    return _by_group().get(group, ())
