"""Writing RGB frames to a video file with PyAV (``pip install 'viewil[vision]'``, imported on first use).

``write_video`` is what ``viewil prior extract --overlay`` and ``viewil recording show --out`` share: the container
chosen by the file's suffix, H.264 where the build has it (else MPEG-4), yuv420p (so frames are padded to even
sizes by repeating their last row and column), at the recording's frame rate (``frame_rate``).
"""

from __future__ import annotations

from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from view_core.errors import ConfigError

__all__ = ["frame_rate", "write_video"]


def _av() -> ModuleType:
    try:
        import av
    except ImportError as exc:
        raise ImportError("PyAV is needed to write videos: pip install 'viewil[vision]'") from exc
    return av


def frame_rate(times_s: np.ndarray) -> Fraction:
    """The frame rate of frames at ``times_s`` (N,): 1 / the median interval, to a thousandth (30 for one frame)."""
    if times_s.shape[0] < 2:
        return Fraction(30)
    dt = float(np.median(np.diff(times_s)))
    return Fraction(max(1, round(1000.0 / dt)), 1000).limit_denominator(1001)


def write_video(
    out: str | Path,
    frames: Iterable[np.ndarray],
    *,
    width_px: int,
    height_px: int,
    rate: Fraction,
    option: str,
) -> int:
    """Encode ``frames`` ((H, W, 3) uint8 RGB, at most ``height_px`` x ``width_px``) into ``out``; returns how many.

    option: the command-line option that named ``out``, for the error when it cannot be written there.
    """
    av = _av()
    out = Path(out)
    w, h = width_px + width_px % 2, height_px + height_px % 2
    codec = "libx264" if "libx264" in av.codecs_available else "mpeg4"
    key = option.lstrip("-")
    try:
        container = av.open(str(out), mode="w")
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{option} {out}: cannot write a video there: {exc}", key=key) from exc
    n = 0
    with container:
        stream: Any = container.add_stream(codec, rate=rate)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        for img in frames:
            if img.shape[:2] != (h, w):
                img = np.pad(img, ((0, h - img.shape[0]), (0, w - img.shape[1]), (0, 0)), mode="edge")
            for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                container.mux(packet)
            n += 1
        for packet in stream.encode():
            container.mux(packet)
    return n
