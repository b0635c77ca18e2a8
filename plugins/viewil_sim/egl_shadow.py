"""A smaller shadow map for pybullet's EGL renderer plugin, which has no setting for it.

The plugin's renderer (bullet's ``GLInstancingRenderer``) draws shadows into a 16-bit depth texture of 4096 x 4096
texels, made at its first frame, and clears it and draws the scene into it every frame, whatever the image's size
and whatever ``getCameraImage(shadow=...)`` says. Nothing reaches it from Python: ``configureDebugVisualizer(
shadowMapResolution=...)`` sets the GUI's renderer, not the plugin's, and the plugin's ``executePluginCommand``
accepts no command. On Mesa llvmpipe that texture costs a third of a frame (docs/decisions.md,
``demo_record.shadow_map_px``). Finding the pointer reads the plugin's file once per process (~40 ms).

The renderer sizes the texture as min(4096, ``GL_MAX_TEXTURE_SIZE``), and asks GL for that limit through the
plugin's own table of GL functions (glad's ``glad_glGetIntegerv`` pointer, filled when the plugin loads).
``clamp_shadow_map`` finds that pointer through the symbol table of the plugin's file, checks that it points into
a GL library's code, and puts in its place a function that asks the real one and reports the limit as at most
``px``; ``ShadowClamp.restore`` puts the real one back (after the first frame, when the texture exists). Where
anything does not match (a stripped build, no such symbol, an unexpected pointer, not Linux) nothing is changed
and the frames keep the plugin's own shadow map: ``clamp_shadow_map`` returns None.

The table is one per process, shared by every client's plugin, and refilled whenever a client loads the plugin;
so whichever replacement is in place when a renderer makes its shadow map answers: ``answered()`` counts the
answers (and keeps the last size given), which tells a renderer whether its first frame got one.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["GL_MAX_TEXTURE_SIZE", "ShadowClamp", "answered", "clamp_shadow_map", "symbol_offset"]

log = logging.getLogger("viewil_sim.egl_shadow")

#: the GL enum the renderer's shadow map size is bounded by
GL_MAX_TEXTURE_SIZE = 0x0D33
_SLOT = "glad_glGetIntegerv"
_GET_INTEGERV = ctypes.CFUNCTYPE(None, ctypes.c_uint, ctypes.POINTER(ctypes.c_int))


@dataclass
class _Process:
    """What this process's replacements did (the plugin's table is the process's): replacement address -> the
    real function's, every replacement made (kept alive: a client may still call through a pointer it read before
    a restore; a few hundred bytes each, one per world), and how many limits they answered, the last one's size.
    """

    real_of: dict[int, int] = field(default_factory=dict)
    alive: list[object] = field(default_factory=list)
    answers: int = 0
    last_px: int | None = None


_PROCESS = _Process()


def answered() -> tuple[int, int | None]:
    """(how many ``GL_MAX_TEXTURE_SIZE`` queries the replacements answered in this process, the last one's px)."""
    return _PROCESS.answers, _PROCESS.last_px


@functools.cache
def _symbols(path: str, size: int, mtime_ns: int) -> dict[str, int]:
    """Name -> value of each 8-byte data object in the ELF64 (little-endian) file's ``.symtab`` (empty if none);
    size and mtime_ns key the cache (a file replaced in place is read again).
    """
    data = Path(path).read_bytes()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        return {}
    (shoff,) = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + k * shentsize) for k in range(shnum)]
    out: dict[str, int] = {}
    for _, kind, _, _, offset, length, link, _, _, entsize in sections:
        if kind != 2 or entsize != 24:  # SHT_SYMTAB
            continue
        strings = sections[link][4]
        for at in range(offset, offset + length, 24):
            name, info, _, _, value, sym_size = struct.unpack_from("<IBBHQQ", data, at)
            if info & 0xF == 1 and sym_size == 8:  # STT_OBJECT, pointer-sized
                end = data.index(b"\0", strings + name)
                out[data[strings + name : end].decode("latin-1")] = value
    return out


def symbol_offset(path: str | Path, name: str) -> int | None:
    """The offset from its load address of the 8-byte data object ``name`` in the shared library ``path``, from
    the file's symbol table; None where the file has none or no such object.
    """
    real = os.path.realpath(path)
    st = os.stat(real)
    return _symbols(real, st.st_size, st.st_mtime_ns).get(name)


def _mappings() -> list[tuple[int, int, str, str, int]]:
    """(start, end, permissions, path, file offset) of this process's memory mappings (Linux)."""
    out = []
    with open("/proc/self/maps", encoding="utf-8") as maps:
        for line in maps:
            parts = line.split(maxsplit=5)
            start, end = (int(x, 16) for x in parts[0].split("-"))
            out.append((start, end, parts[1], parts[5].strip() if len(parts) > 5 else "", int(parts[2], 16)))
    return out


@dataclass(eq=False, kw_only=True)
class ShadowClamp:
    """The plugin's ``glGetIntegerv`` pointer (``slot``) replaced by ``replacement``, which reports the limit as at
    most ``px`` and otherwise forwards to ``real`` (``clamp_shadow_map``).
    """

    px: int
    slot: ctypes.c_void_p
    real: int
    replacement: int
    restored: bool = False

    def restore(self) -> None:
        """Put the real function back, unless another replacement or a reload of the plugin has taken the place
        since. Safe to call twice.
        """
        if not self.restored:
            self.restored = True
            if self.slot.value == self.replacement:
                self.slot.value = self.real


def clamp_shadow_map(plugin_path: str | Path, px: int) -> ShadowClamp | None:
    """Make the EGL plugin loaded from ``plugin_path`` (loaded already: its table is filled then) give the next
    shadow map it makes at most ``px`` x ``px`` texels (module docstring); None where that cannot be done safely.
    """
    if px < 16:
        raise ValueError(f"shadow map: expected at least 16 texels a side, got {px}")
    if not os.path.exists("/proc/self/maps"):
        return None
    real_path = os.path.realpath(plugin_path)
    offset = symbol_offset(real_path, _SLOT)
    if offset is None:
        log.info("no %s in %s's symbol table: the EGL shadow map keeps its size", _SLOT, real_path)
        return None
    maps = _mappings()
    bases = [start - file_offset for start, _, _, path, file_offset in maps if path == real_path]
    if not bases:
        return None
    slot = ctypes.c_void_p.from_address(min(bases) + offset)
    real = _PROCESS.real_of.get(slot.value or 0, slot.value or 0)  # another world's replacement: the real below it
    code = [path for start, end, perms, path, _ in maps if start <= real < end and "x" in perms]
    if not code or not code[0].startswith("/") or code[0] == real_path:
        log.info("%s does not point into a GL library's code: the EGL shadow map keeps its size", _SLOT)
        return None
    forward = _GET_INTEGERV(real)

    def get_integerv(pname: int, values: ctypes._Pointer[ctypes.c_int]) -> None:
        forward(pname, values)
        if pname == GL_MAX_TEXTURE_SIZE:
            values[0] = min(int(values[0]), px)
            _PROCESS.answers += 1
            _PROCESS.last_px = int(values[0])

    function = _GET_INTEGERV(get_integerv)
    replacement = ctypes.cast(function, ctypes.c_void_p).value or 0
    _PROCESS.alive.append((function, forward))
    _PROCESS.real_of[replacement] = real
    slot.value = replacement
    return ShadowClamp(px=px, slot=slot, real=real, replacement=replacement)
