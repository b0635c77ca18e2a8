"""A low-poly copy of the Panda's visual meshes, for the robot camera (docs/decisions.md#sim.arm_visual_cell_m).

pybullet's tiny renderer transforms every triangle of every visual shape for every view, whatever the image size,
and pybullet_data's Panda draws ~102k of them: ~20 ms a view, more than half of a 320 x 240 view here. Collision
meshes are not a substitute: they lose the arm's dark parts and swell its silhouette. ``write_low_poly_panda``
instead simplifies each visual mesh by vertex clustering (vertices in one cube of ``cell_m`` merge into their mean;
triangles that collapse are dropped), keeping every surviving corner's texture coordinate and normal, so materials,
colours and shading stay those of the original. The URDF copy differs from pybullet_data's only in the visual mesh
paths: links, joints, inertias and collision shapes are the same text, so the physics is the same.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path

import numpy as np

__all__ = ["ARM_LINKS", "PANDA_FOLDER", "simplify_obj", "write_low_poly_panda"]

#: pybullet_data's Panda, relative to its data path
PANDA_FOLDER = "franka_panda"
#: the visual meshes of the shoulder to the forearm: from the robot camera they lie behind the hand and what it holds
ARM_LINKS = frozenset({"link1.obj", "link2.obj", "link3.obj", "link4.obj", "link5.obj"})
_VISUAL = "package://meshes/visual/"


def simplify_obj(text: str, cell_m: float) -> str:
    """A Wavefront OBJ (triangles, ``f v/vt/vn``) with vertices clustered into cubes of ``cell_m`` metres.

    Object, material and smoothing lines keep their place among the faces; a face whose corners fall into fewer than
    three cells is dropped, and so is a repeat of a face already kept. Only the vertices, texture coordinates and
    normals the kept faces use are written. Deterministic: the same text and cell give the same output.
    """
    if not cell_m > 0:
        raise ValueError(f"simplify_obj: cell_m must be > 0, got {cell_m!r}")
    kinds: dict[str, list[str]] = {"v": [], "vt": [], "vn": [], "f": [], "mtllib": []}
    marks: list[tuple[int, str]] = []  # (faces before it, line) for object / material / smoothing lines
    faces = kinds["f"]
    for raw in text.splitlines():
        line = raw.strip()
        key, _, rest = line.partition(" ")
        if key in kinds:
            kinds[key].append(line if key in ("vt", "vn", "mtllib") else rest)
        elif key in ("o", "g", "usemtl", "s"):
            marks.append((len(faces), line))
    header, uvs, normals = kinds["mtllib"], kinds["vt"], kinds["vn"]
    v = _numbers(kinds["v"], float).reshape(-1, 3)
    face_lines = faces
    if sum(f.count("/") for f in face_lines) != 6 * len(face_lines) or any(f.count(" ") != 2 for f in face_lines):
        raise ValueError("simplify_obj: only triangles with v/vt/vn corners are supported")
    # a corner without a texture coordinate (``v//vn``) reads as vt 0: index -1 after the shift, written back empty
    f = _numbers([line.replace("//", "/0/").replace("/", " ") for line in face_lines], int).reshape(-1, 9) - 1
    _, cluster, counts = np.unique(
        np.floor(v / cell_m).astype(np.int64), axis=0, return_inverse=True, return_counts=True
    )
    cluster = cluster.reshape(-1)
    means = np.zeros((counts.size, 3))
    np.add.at(means, cluster, v)
    means /= counts[:, None]
    cv = cluster[f[:, [0, 3, 6]]]
    keep = (cv[:, 0] != cv[:, 1]) & (cv[:, 1] != cv[:, 2]) & (cv[:, 0] != cv[:, 2])
    # a repeat of a kept triangle (same corners, same winding, any rotation) is dropped: rotate its least corner first
    rot = np.argmin(cv, axis=1)[:, None]
    dup_key = np.take_along_axis(cv, (rot + np.arange(3)) % 3, axis=1)
    idx = np.flatnonzero(keep)
    _, first = np.unique(dup_key[idx], axis=0, return_index=True)
    keep[:] = False
    keep[idx[first]] = True
    kept = f[keep]
    used_v = np.unique(cv[keep])
    used_vt, used_vn = np.unique(kept[:, [1, 4, 7]]), np.unique(kept[:, [2, 5, 8]])
    used_vt, used_vn = used_vt[used_vt >= 0], used_vn[used_vn >= 0]
    remap = np.zeros(counts.size, dtype=np.int64)
    remap[used_v] = np.arange(1, used_v.size + 1)
    remap_vt = np.zeros(len(uvs) + 1, dtype=np.int64)  # [-1] stays 0: no vt
    remap_vt[used_vt] = np.arange(1, used_vt.size + 1)
    remap_vn = np.zeros(len(normals) + 1, dtype=np.int64)
    remap_vn[used_vn] = np.arange(1, used_vn.size + 1)
    corners = np.stack([remap[cv], remap_vt[f[:, [1, 4, 7]]], remap_vn[f[:, [2, 5, 8]]]], axis=2)  # (F, 3, 3)
    out = [*header]
    out += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in means[used_v]]
    out += [uvs[i] for i in used_vt]
    out += [normals[i] for i in used_vn]
    m = 0
    for i in range(f.shape[0] + 1):
        while m < len(marks) and marks[m][0] == i:
            out.append(marks[m][1])
            m += 1
        if i < f.shape[0] and keep[i]:
            out.append("f " + " ".join(f"{a}/{b or ''}/{c}" for a, b, c in corners[i]))
    return "\n".join(out) + "\n"


@functools.lru_cache(maxsize=32)
def _simplified(path: str, cell_m: float) -> str:
    """``simplify_obj`` of the file at ``path``, once per process (~0.1 s a mesh; every stage writes the same)."""
    return simplify_obj(Path(path).read_text(), cell_m)


def _numbers(rows: list[str], kind: type) -> np.ndarray:
    """The whitespace-separated numbers of ``rows``, flattened, as float64 or int64."""
    return np.array(" ".join(rows).split(), dtype=np.float64 if kind is float else np.int64)


def write_low_poly_panda(
    data_path: str | Path, folder: str | Path, cell_m: float, *, link_cell_m: float | None = None
) -> Path:
    """Write ``folder/panda_low_poly.urdf``: pybullet_data's Panda with each visual mesh simplified (``simplify_obj``)
    and written beside it; every other mesh, material and texture is read from ``data_path``. Returns the URDF path.

    cell_m: the cell of the hand, the fingers and the wrist (``link6``); link_cell_m: that of the shoulder to the
    forearm (``ARM_LINKS``; None: ``cell_m``).
    """
    src = Path(data_path) / PANDA_FOLDER
    out = Path(folder) / "panda_low_poly"
    out.mkdir(parents=True, exist_ok=True)
    urdf = (src / "panda.urdf").read_text()
    for name in sorted(set(re.findall(re.escape(_VISUAL) + r"([\w.]+\.obj)", urdf))):
        mesh = (src / "meshes" / "visual" / name).read_text()
        cell = link_cell_m if link_cell_m is not None and name in ARM_LINKS else cell_m
        (out / name).write_text(_simplified(str(src / "meshes" / "visual" / name), cell))
        for mtl in re.findall(r"^mtllib\s+(\S+)", mesh, flags=re.M):
            (out / mtl).write_text((src / "meshes" / "visual" / mtl).read_text())
    for texture in (src / "meshes" / "visual").glob("*.png"):
        (out / texture.name).write_bytes(texture.read_bytes())
    urdf = urdf.replace(_VISUAL, f"{out.as_posix()}/").replace("package://", f"{src.as_posix()}/")
    path = out / "panda_low_poly.urdf"
    path.write_text(urdf)
    return path
