"""Lua task specifications: the original eTaSL's language, run in a sandbox over the Python core."""

from .loader import LIBRARIES, LuaOptions, load_lua_files

__all__ = ["LIBRARIES", "LuaOptions", "load_lua_files"]
