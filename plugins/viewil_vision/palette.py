"""Palette files: object name -> the HSV ranges of its colour, for the ``color`` object detector.

A palette is JSON (``.json``) or TOML (``.toml``)::

    {"format": "viewil-palette", "version": 1,
     "objects": {"cup":    {"hsv": [[170, 120, 50, 6, 255, 255]]},
                 "orange": {"hsv": [[9, 130, 60, 20, 255, 255]]}}}

    format = "viewil-palette"          # optional, checked when given
    version = 1                        # optional, checked when given
    [objects.cup]
    hsv = [[170, 120, 50, 6, 255, 255]]

Each object has one or more ranges ``[h_min, s_min, v_min, h_max, s_max, v_max]`` on OpenCV's HSV scale (H 0-179,
S and V 0-255; h_min > h_max wraps through red; ``viewil_vision.hsv``). Two objects' ranges may not overlap (a
pixel would belong to both). Every problem raises ``ConfigError`` naming the file and the key.

``DEFAULT_PALETTE`` (used when no file is given) matches the simulated scene: ``cup`` is the pybullet-panda world's
red cup (rgba 0.85, 0.08, 0.08: HSV about (0, 231, 217)) and four distractor colours: ``orange`` (hue 9-20, the
nearest to the cup's), ``yellow`` (22-35), ``blue`` (100-130) and ``purple`` (135-160). Hue 40-85 (green) is left
free for the ``marker`` hand detector's default glove. Saturation floors keep out grey table and skin
(skin-toned (224, 172, 138) is HSV (12, 98, 224): below orange's 130).
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from view_core.errors import ConfigError
from viewil_vision.hsv import HsvRange, check_range

__all__ = ["FORMAT", "VERSION", "DEFAULT_PALETTE", "Palette", "load_palette", "check_palette"]

FORMAT = "viewil-palette"
VERSION = 1
#: name -> HSV ranges
Palette = dict[str, tuple[HsvRange, ...]]

DEFAULT_PALETTE: Palette = {
    "cup": ((170, 120, 50, 6, 255, 255),),
    "orange": ((9, 130, 60, 20, 255, 255),),
    "yellow": ((22, 120, 60, 35, 255, 255),),
    "blue": ((100, 120, 50, 130, 255, 255),),
    "purple": ((135, 80, 50, 160, 255, 255),),
}


def _hues(r: HsvRange) -> set[int]:
    h0, h1 = r[0], r[3]
    return set(range(h0, h1 + 1)) if h0 <= h1 else set(range(h0, 180)) | set(range(0, h1 + 1))


def _overlap(a: HsvRange, b: HsvRange) -> bool:
    sv = all(max(a[k], b[k]) <= min(a[k + 3], b[k + 3]) for k in (1, 2))
    return sv and bool(_hues(a) & _hues(b))


def check_palette(data: Any, *, source: str) -> Palette:
    """The palette in parsed file contents ``data``; ConfigError naming ``source`` and the key otherwise."""

    def fail(key: str, problem: str) -> ConfigError:
        return ConfigError(f"{source}: {key}: {problem}", source=source, key=key)

    if not isinstance(data, dict):
        raise fail("(top level)", f"expected a table/object, got {type(data).__name__}")
    unknown = sorted(set(data) - {"format", "version", "objects"})
    if unknown:
        raise fail(unknown[0], "unknown key; a palette has format, version and objects")
    if "format" in data and data["format"] != FORMAT:
        raise fail("format", f"expected {FORMAT!r}, got {data['format']!r}")
    if "version" in data and (isinstance(data["version"], bool) or data["version"] != VERSION):
        raise fail("version", f"this reader knows version {VERSION}, got {data['version']!r}")
    objects = data.get("objects")
    if not isinstance(objects, dict) or not objects:
        raise fail("objects", f"expected a non-empty table of name -> {{hsv = [...]}}, got {objects!r}")
    palette: Palette = {}
    for name, entry in objects.items():
        key = f"objects.{name}"
        if not name.strip():
            raise fail(key, "an object name must not be empty")
        if not isinstance(entry, dict):
            raise fail(key, f"expected a table with hsv, got {entry!r}")
        extra = sorted(set(entry) - {"hsv"})
        if extra:
            raise fail(f"{key}.{extra[0]}", "unknown key; an object has hsv")
        ranges = entry.get("hsv")
        if not isinstance(ranges, list) or not ranges:
            raise fail(
                f"{key}.hsv", f"expected a non-empty list of [h_min, s_min, v_min, h_max, s_max, v_max], got {ranges!r}"
            )
        checked = []
        for i, r in enumerate(ranges):
            problem = check_range(r)
            if problem:
                raise fail(f"{key}.hsv[{i}]", problem)
            checked.append(tuple(int(v) for v in r))
        palette[name] = tuple(checked)  # type: ignore[arg-type]  # six ints, checked above
    names = list(palette)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            if any(_overlap(ra, rb) for ra in palette[a] for rb in palette[b]):
                raise fail(f"objects.{b}", f"its HSV ranges overlap those of {a!r}: a pixel would belong to both")
    return palette


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"duplicate key {k!r}")
        out[k] = v
    return out


def load_palette(path: str | Path) -> Palette:
    """Read and check the palette file at ``path`` (.json or .toml)."""
    p = Path(path)
    source = str(p)
    if p.suffix.lower() not in (".json", ".toml"):
        raise ConfigError(f"{source}: a palette file is .json or .toml, got {p.suffix!r}", source=source)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{source}: cannot read the palette: {exc}", source=source) from exc
    try:
        if p.suffix.lower() == ".toml":
            data = tomllib.loads(text)
        else:
            data = json.loads(text, object_pairs_hook=_no_duplicates)
    except ValueError as exc:  # JSONDecodeError and TOMLDecodeError are ValueErrors
        raise ConfigError(f"{source}: not valid {p.suffix[1:].upper()}: {exc}", source=source) from exc
    return check_palette(data, source=source)
