"""Triangle meshes of a MuJoCo model's visible geoms, in each geom's own frame.

Mesh geoms take their vertices and faces from ``model.mesh_vert`` / ``model.mesh_face``
(MuJoCo has already moved them into the geom frame: ``geom_pos``/``geom_quat`` place that
frame in its body). Primitive geoms are meshed with :mod:`trimesh.creation` (a dependency
of the ``view`` extra) from ``geom_size`` (m): sphere ``r``; capsule and cylinder ``r``,
half-length along ``z``; box half-extents; ellipsoid radii. Planes are not meshed: the
viewer draws its own floor grid.

Visible means what MuJoCo's viewer shows by default: ``geom_group < 3`` and a colour with
non-zero alpha (the material's colour when the geom has a material). A body that has a
geom named ``*visual*`` hides its ``*collision*`` geoms (robosuite models put both in
visible groups).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

_PRIMITIVES = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}
"""Geom types drawn as meshes (planes and height fields are left out)."""


@dataclass(frozen=True)
class GeomMesh:
    """One visible geom as a triangle mesh in the geom frame.

    Attributes:
        geom_id: MuJoCo geom id (its world pose is ``data.geom_xpos/geom_xmat[geom_id]``).
        name: geom name, or ``geom<id>``.
        kind: ``sphere``, ``capsule``, ``cylinder``, ``box``, ``ellipsoid`` or ``mesh``.
        vertices: ``(V, 3)`` float32 (m, geom frame).
        faces: ``(F, 3)`` uint32 vertex indices.
        rgb: colour, 0-255.
        opacity: 0-1.
        moving: whether the geom is on a body that some joint moves.

    """

    geom_id: int
    name: str
    kind: str
    vertices: NDArray[np.float32]
    faces: NDArray[np.uint32]
    rgb: tuple[int, int, int]
    opacity: float
    moving: bool


def _primitive(kind: str, size: NDArray[np.float64]
               ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    import trimesh.creation as tc

    if kind == "sphere":
        m = tc.icosphere(subdivisions=2, radius=float(size[0]))
    elif kind == "capsule":
        m = tc.capsule(height=2.0 * float(size[1]), radius=float(size[0]), count=[16, 16])
    elif kind == "cylinder":
        m = tc.cylinder(radius=float(size[0]), height=2.0 * float(size[1]), sections=32)
    elif kind == "box":
        m = tc.box(extents=2.0 * np.asarray(size[:3], dtype=np.float64))
    else:  # ellipsoid
        m = tc.icosphere(subdivisions=3, radius=1.0)
        m.apply_scale(np.asarray(size[:3], dtype=np.float64))
    return np.asarray(m.vertices), np.asarray(m.faces)


def _colour(model: mujoco.MjModel, g: int) -> tuple[tuple[int, int, int], float]:
    mat = int(model.geom_matid[g])
    rgba = np.asarray(model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g], dtype=float)
    rgb = np.clip(np.round(255 * rgba[:3]), 0, 255).astype(int)
    return (int(rgb[0]), int(rgb[1]), int(rgb[2])), float(rgba[3])


def _name(model: mujoco.MjModel, g: int) -> str:
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"


def visible_geoms(model: mujoco.MjModel) -> list[int]:
    """Ids of the geoms the viewer draws (see the module docstring)."""
    names = [_name(model, g).lower() for g in range(model.ngeom)]
    has_visual = {int(model.geom_bodyid[g]) for g in range(model.ngeom) if "visual" in names[g]}
    out = []
    for g in range(model.ngeom):
        if int(model.geom_type[g]) not in _PRIMITIVES or int(model.geom_group[g]) >= 3:
            continue
        if _colour(model, g)[1] <= 0.0:
            continue
        if "collision" in names[g] and int(model.geom_bodyid[g]) in has_visual:
            continue
        out.append(g)
    return out


def geom_meshes(model: mujoco.MjModel) -> list[GeomMesh]:
    """A :class:`GeomMesh` for every geom of :func:`visible_geoms`."""
    out = []
    for g in visible_geoms(model):
        kind = _PRIMITIVES[int(model.geom_type[g])]
        if kind == "mesh":
            k = int(model.geom_dataid[g])
            va, vn = int(model.mesh_vertadr[k]), int(model.mesh_vertnum[k])
            fa, fn = int(model.mesh_faceadr[k]), int(model.mesh_facenum[k])
            verts = np.asarray(model.mesh_vert[va:va + vn], dtype=np.float64)
            faces = np.asarray(model.mesh_face[fa:fa + fn], dtype=np.int64)
        else:
            verts, faces = _primitive(kind, np.asarray(model.geom_size[g]))
        rgb, opacity = _colour(model, g)
        body = int(model.geom_bodyid[g])
        moving = int(model.body_weldid[body]) != 0
        out.append(GeomMesh(g, _name(model, g), kind, verts.astype(np.float32),
                            faces.astype(np.uint32), rgb, opacity, moving))
    return out


def planes(model: mujoco.MjModel) -> list[int]:
    """Ids of the model's plane geoms (drawn as the floor)."""
    return [g for g in range(model.ngeom)
            if int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_PLANE)]


__all__ = ["GeomMesh", "geom_meshes", "planes", "visible_geoms"]
