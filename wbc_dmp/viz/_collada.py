"""Read COLLADA (.dae) meshes into one indexed triangle mesh per material.

Why: meshcat 0.3.2's viewer loads a ``.dae`` with three.js' ColladaLoader and then merges the
result with ``merge_geometries(..., preserve_materials=true)``, which pushes a multi-material
mesh's *array* of materials as a single entry; three.js then draws those groups with no material
at all. The UR5 meshes of ``example_robot_data`` have several ``<triangles>`` blocks per
geometry, so whole housings (shoulder, elbow, wrists) went missing from the picture. Sending each
material as its own binary mesh avoids that path, keeps the meshes' own colours and normals, and
is also much quicker for the browser to load than the COLLADA XML.

Supported subset (what Blender/SolidWorks exports such as the UR meshes use): ``<node>``
hierarchies with ``<matrix>``/``<translate>``/``<rotate>``/``<scale>``, ``<instance_geometry>``
with ``<bind_material>``, ``<triangles>`` and ``<polylist>`` (fan-triangulated) with ``VERTEX``
and optional ``NORMAL`` inputs, Phong/Lambert/Blinn diffuse colours, ``<unit>`` and
``<up_axis>``. Anything else raises :class:`ColladaError` and the caller falls back to
meshcat's own loader.
"""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as Et
from dataclasses import dataclass

import numpy as np

__all__ = ["ColladaError", "MeshPart", "read_collada"]

_NS = "{http://www.collada.org/2005/11/COLLADASchema}"


class ColladaError(ValueError):
    """The file uses COLLADA features this reader does not handle."""


@dataclass(frozen=True)
class MeshPart:
    """One material's triangles, in the file's frame (metres, z up).

    Attributes
    ----------
    rgba : tuple of 4 float
        Diffuse colour in [0, 1].
    positions : ndarray, shape (n_vertices, 3), float32
    normals : ndarray, shape (n_vertices, 3), float32, or None
    faces : ndarray, shape (n_faces, 3), uint32
    """

    rgba: tuple
    positions: np.ndarray
    normals: np.ndarray | None
    faces: np.ndarray


def read_collada(path: str | os.PathLike) -> list[MeshPart]:
    """Parts of a ``.dae`` file, one per material (cached per path and modification time)."""
    path = os.fspath(path)
    return _read_cached(path, os.stat(path).st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _read_cached(path: str, mtime_ns: int) -> list[MeshPart]:
    root = Et.parse(path).getroot()
    ids = {e.get("id"): e for e in root.iter() if e.get("id") is not None}

    scale, up = 1.0, "Z_UP"
    asset = root.find(f"{_NS}asset")
    if asset is not None:
        unit = asset.find(f"{_NS}unit")
        if unit is not None and unit.get("meter"):
            scale = float(unit.get("meter") or 1.0)
        axis = asset.find(f"{_NS}up_axis")
        if axis is not None and axis.text:
            up = axis.text.strip()
    root_T = np.diag([scale, scale, scale, 1.0])
    if up == "Y_UP":
        root_T = root_T @ np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])
    elif up == "X_UP":
        root_T = root_T @ np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    scene = root.find(f"{_NS}scene/{_NS}instance_visual_scene")
    if scene is None:
        raise ColladaError("no <scene>")
    visual_scene = ids.get(scene.get("url", "")[1:])
    if visual_scene is None:
        raise ColladaError("visual scene not found")

    chunks: dict[tuple, list] = {}  # rgba -> [(positions, normals, faces)]
    for node in visual_scene.findall(f"{_NS}node"):
        _walk(node, root_T, ids, chunks)
    if not chunks:
        raise ColladaError("no triangles")
    parts = []
    for rgba, items in chunks.items():
        pos, nrm, faces, offset = [], [], [], 0
        for p, n, f in items:
            pos.append(p)
            nrm.append(n)
            faces.append(f + offset)
            offset += len(p)
        normals = None if any(n is None for n in nrm) else np.concatenate(nrm).astype(np.float32)
        parts.append(
            MeshPart(rgba, np.concatenate(pos).astype(np.float32), normals, np.concatenate(faces).astype(np.uint32))
        )
    return parts


def _node_matrix(node) -> np.ndarray:
    T = np.eye(4)
    for child in node:
        tag = child.tag[len(_NS) :] if child.tag.startswith(_NS) else child.tag
        if tag == "matrix":
            T = T @ _floats(child.text).reshape(4, 4)
        elif tag == "translate":
            M = np.eye(4)
            M[:3, 3] = _floats(child.text)
            T = T @ M
        elif tag == "rotate":
            x, y, z, deg = _floats(child.text)
            T = T @ _axis_angle(np.array([x, y, z]), np.deg2rad(deg))
        elif tag == "scale":
            T = T @ np.diag(np.r_[_floats(child.text), 1.0])
        elif tag in ("lookat", "skew"):
            raise ColladaError(f"<{tag}> transform not supported")
    return T


def _walk(node, parent_T, ids, chunks) -> None:
    T = parent_T @ _node_matrix(node)
    for inst in node.findall(f"{_NS}instance_geometry"):
        geometry = ids.get(inst.get("url", "")[1:])
        if geometry is None:
            raise ColladaError(f"geometry {inst.get('url')} not found")
        bindings = {}
        for im in inst.iter(f"{_NS}instance_material"):
            bindings[im.get("symbol")] = im.get("target", "")[1:]
        _add_geometry(geometry, T, bindings, ids, chunks)
    for inst in node.findall(f"{_NS}instance_node"):
        target = ids.get(inst.get("url", "")[1:])
        if target is None:
            raise ColladaError(f"node {inst.get('url')} not found")
        _walk(target, T, ids, chunks)
    for child in node.findall(f"{_NS}node"):
        _walk(child, T, ids, chunks)


def _add_geometry(geometry, T, bindings, ids, chunks) -> None:
    mesh = geometry.find(f"{_NS}mesh")
    if mesh is None:
        raise ColladaError("geometry without <mesh>")
    vertices = mesh.find(f"{_NS}vertices")
    pos_input = vertices.find(f"{_NS}input[@semantic='POSITION']") if vertices is not None else None
    if pos_input is None:
        raise ColladaError("<vertices> without POSITION")
    positions = _source(ids, pos_input.get("source"))
    R = T[:3, :3]
    normal_matrix = np.linalg.inv(R).T
    for prim in mesh:
        tag = prim.tag[len(_NS) :]
        if tag not in ("triangles", "polylist"):
            if tag in ("polygons", "lines", "linestrips", "trifans", "tristrips"):
                raise ColladaError(f"<{tag}> not supported")
            continue
        count = int(prim.get("count", "0"))
        if count == 0:
            continue
        inputs = prim.findall(f"{_NS}input")
        stride = 1 + max(int(i.get("offset", "0")) for i in inputs)
        p_el = prim.find(f"{_NS}p")
        idx = np.array(p_el.text.split(), dtype=np.int64).reshape(-1, stride)
        if tag == "polylist":
            vcount = np.array(prim.find(f"{_NS}vcount").text.split(), dtype=np.int64)
            idx = idx[_fan_corners(vcount)]
        vert_off = norm_off = None
        normals = None
        for i in inputs:
            if i.get("semantic") == "VERTEX":
                vert_off = int(i.get("offset", "0"))
            elif i.get("semantic") == "NORMAL":
                norm_off = int(i.get("offset", "0"))
                normals = _source(ids, i.get("source"))
        if vert_off is None:
            raise ColladaError("primitive without VERTEX input")
        # One vertex per distinct (position, normal) pair.
        keys = idx[:, [vert_off] + ([norm_off] if norm_off is not None else [])]
        uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
        p = positions[uniq[:, 0]] @ R.T + T[:3, 3]
        n = None
        if norm_off is not None:
            assert normals is not None  # read with the offset
            n = normals[uniq[:, 1]] @ normal_matrix.T
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        faces = inverse.reshape(-1, 3)
        c = p[faces]  # drop triangles with two coincident corners (assimp does too)
        keep = ~(
            np.all(c[:, 0] == c[:, 1], axis=1) | np.all(c[:, 1] == c[:, 2], axis=1) | np.all(c[:, 0] == c[:, 2], axis=1)
        )
        faces = faces[keep]
        rgba = _material_rgba(bindings.get(prim.get("material"), prim.get("material")), ids)
        chunks.setdefault(rgba, []).append((p, n, faces))


def _fan_corners(vcount: np.ndarray) -> np.ndarray:
    """Corner indices that fan-triangulate polygons of ``vcount`` corners each."""
    starts = np.r_[0, np.cumsum(vcount)[:-1]]
    out: list[int] = []
    for s, c in zip(starts, vcount, strict=True):
        for k in range(1, c - 1):
            out.extend((s, s + k, s + k + 1))
    return np.array(out, dtype=np.int64)


def _material_rgba(material_id, ids) -> tuple:
    default = (0.7, 0.7, 0.7, 1.0)
    material = ids.get(material_id or "")
    if material is None:
        return default
    effect_ref = material.find(f"{_NS}instance_effect")
    effect = ids.get(effect_ref.get("url", "")[1:]) if effect_ref is not None else None
    if effect is None:
        return default
    colour = effect.find(f".//{_NS}diffuse/{_NS}color")
    if colour is None:
        return default
    c = _floats(colour.text)
    rgba = tuple(round(float(v), 6) for v in (list(c) + [1.0] * 4)[:4])
    return rgba


def _source(ids, ref: str) -> np.ndarray:
    src = ids.get((ref or "")[1:])
    if src is None:
        raise ColladaError(f"source {ref} not found")
    if src.tag == f"{_NS}vertices":
        return _source(ids, src.find(f"{_NS}input[@semantic='POSITION']").get("source"))
    arr = src.find(f"{_NS}float_array")
    acc = src.find(f"{_NS}technique_common/{_NS}accessor")
    stride = int(acc.get("stride", "3")) if acc is not None else 3
    data = _floats(arr.text)
    return data.reshape(-1, stride)[:, :3]


def _floats(text: str) -> np.ndarray:
    return np.array((text or "").split(), dtype=np.float64)


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    x, y, z = axis
    c, s, C = np.cos(angle), np.sin(angle), 1 - np.cos(angle)
    M = np.eye(4)
    M[:3, :3] = [
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ]
    return M
