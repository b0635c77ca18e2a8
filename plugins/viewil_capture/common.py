"""What the importers and the commands share: the warning class, the import summary, rigid transforms from JSON."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from view_core.errors import ConfigError

__all__ = ["CaptureWarning", "ImportSummary", "check_rigid", "load_transform", "identity_extrinsics"]

#: R^T R may differ from I by this much in a rigid transform read from a file (printed with a few decimals)
RIGID_TOL = 1e-4


class CaptureWarning(UserWarning):
    """An import or a calibration went on with a default a user should know about (identity extrinsics, frames
    left out, lens distortion not modelled).
    """


@dataclass(frozen=True, kw_only=True)
class ImportSummary:
    """What an importer wrote: ``path``, ``n_frames`` of ``width_px`` x ``height_px``; ``dropped``: the source
    frames or framesets left out, with the reasons in ``notes``.
    """

    path: Path
    n_frames: int
    width_px: int
    height_px: int
    dropped: int
    notes: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        return {
            "path": str(self.path),
            "n_frames": self.n_frames,
            "width_px": self.width_px,
            "height_px": self.height_px,
            "dropped": self.dropped,
            "notes": list(self.notes),
        }


def check_rigid(value: Any, *, where: str, source: str | None = None) -> np.ndarray:
    """``value`` as a (4, 4) float64 rigid transform (rotation and translation), or ConfigError naming ``where``."""
    try:
        T = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        T = np.zeros(0)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ConfigError(f"{where}: expected a 4 x 4 transform of finite numbers, got {value!r}", source=source)
    R = T[:3, :3]
    rigid = np.allclose(T[3], [0, 0, 0, 1]) and np.allclose(R.T @ R, np.eye(3), atol=RIGID_TOL)
    if not rigid or np.linalg.det(R) < 0:
        raise ConfigError(f"{where}: not a rigid transform (rotation and translation): {T.tolist()}", source=source)
    return T


def load_transform(path: str | Path, key: str) -> np.ndarray:
    """A JSON file holding a 4 x 4 rigid transform, bare or as ``{key: [[...], ...]}``."""
    source = str(path)
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{source}: cannot read {key}: {exc}", source=source) from exc
    if isinstance(data, dict):
        if key not in data:
            raise ConfigError(f"{source}: expected {key} (a 4 x 4 list), got the keys {sorted(data)}", source=source)
        data = data[key]
    return check_rigid(data, where=f"{source}: {key}", source=source)


def identity_extrinsics(source: str) -> np.ndarray:
    """The identity, with a ``CaptureWarning`` saying that the base frame is the camera's until calibrated."""
    warnings.warn(
        f"{source}: no camera-to-base extrinsics given: base_from_camera is the identity (the base frame is the "
        "camera's) until `viewil calibrate` sets it",
        CaptureWarning,
        stacklevel=3,
    )
    return np.eye(4)
