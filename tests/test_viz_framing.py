"""The replay's fitted camera and its floor grid, as numbers (the browser test looks at the pixels)."""

from __future__ import annotations

import numpy as np
import pytest

from wbc_dmp.viz._scene import DEFAULT_CAMERA, FLOOR_PIECE, fit_camera, floor_grid


@pytest.mark.parametrize("seed", range(5))
def test_fit_camera_puts_every_point_inside_the_frame_and_one_near_its_edge(seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(200, 3)) * rng.uniform(0.1, 1.0, size=3) + rng.normal(size=3)
    fill, aspect, pad, fov = 0.8, 4 / 3, 0.05, 40.0
    cam = fit_camera(pts, fov=fov, aspect=aspect, fill=fill, pad=pad)
    off = cam.offset()
    assert np.allclose(off / np.linalg.norm(off), DEFAULT_CAMERA.offset() / np.linalg.norm(DEFAULT_CAMERA.offset()))
    fwd = -off / np.linalg.norm(off)
    up = np.array([0, 0, 1.0]) - fwd[2] * fwd
    up /= np.linalg.norm(up)
    right = np.cross(fwd, up)
    rel = pts - np.asarray(cam.eye)
    depth = rel @ fwd
    t = np.tan(np.radians(fov) / 2)
    v = (np.abs(rel @ up) + pad) / depth / t  # fraction of the half-height
    h = (np.abs(rel @ right) + pad) / depth / (t * aspect)
    assert np.all(depth > 0) and max(v.max(), h.max()) <= fill + 1e-9
    assert max(v.max(), h.max()) >= fill - 1e-6  # as near as it can be: some point reaches the limit


def test_floor_grid_is_meshcat_s_grid_in_short_pieces():
    g = floor_grid()
    pos = np.asarray(g.geometry.position).T  # (n, 3)
    a, b = pos[0::2], pos[1::2]
    assert np.allclose(pos[:, 2], 0.0) and np.abs(pos[:, :2]).max() == pytest.approx(10.0)
    assert np.linalg.norm(b - a, axis=1).max() <= FLOOR_PIECE + 1e-6
    # 41 lines each way, 20 m each: the same lines as three.js' GridHelper(20, 40)
    assert np.linalg.norm(b - a, axis=1).sum() == pytest.approx(2 * 41 * 20.0, rel=1e-6)
