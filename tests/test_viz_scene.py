"""wbc_dmp.viz without a browser: frame subsampling, the rate limiter, the offline scene recorder,
the COLLADA reader, the live view's incremental paths and its timeouts."""

from __future__ import annotations

import contextlib
import io

import meshcat.geometry as mg
import meshcat.transformations as tf
import numpy as np
import pytest
from meshcat.animation import Animation, AnimationFrameVisualizer
from meshcat.commands import SetAnimation, SetObject, SetProperty, SetTransform
from meshcat.path import Path as MPath
from meshcat.visualizer import ViewerWindow

from wbc_dmp.viz import (
    LiveView,
    MeshcatServer,
    RateLimiter,
    count_commands,
    load_ur5_models,
    subsample_indices,
    write_replay_html,
)
from wbc_dmp.viz._collada import read_collada
from wbc_dmp.viz._offline import OfflineWindow


@pytest.fixture(scope="module")
def ur5():
    return load_ur5_models()


# ------------------------------------------------------------------ subsampling
def test_subsample_regular_log():
    t = np.arange(0.0, 2.0 + 1e-12, 0.001)
    idx = subsample_indices(t, 30)
    assert idx.size == 61 and idx[0] == 0 and idx[-1] == t.size - 1
    assert np.all(np.diff(idx) >= 0)
    assert np.max(np.abs(t[idx] - np.arange(61) / 30)) <= 0.0005 + 1e-12


def test_subsample_irregular_and_edge_cases():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.001, 0.02, 500))
    idx = subsample_indices(t, 25)
    assert idx[0] == 0 and idx[-1] == 499
    # every frame shows the log sample nearest its time (the last frame is pinned to the end)
    wanted = t[0] + np.arange(idx.size) / 25
    nearest = np.abs(t[None, :] - wanted[:-1, None]).argmin(axis=1)
    assert np.allclose(t[idx[:-1]], t[nearest])
    assert wanted[-1] >= t[-1] - 1e-9 > wanted[-2]
    assert list(subsample_indices([3.0], 30)) == [0]
    with pytest.raises(ValueError):
        subsample_indices([0.0, 1.0, 0.5], 30)
    with pytest.raises(ValueError):
        subsample_indices([0.0, 1.0], 0)


def test_replay_checks_shapes(tmp_path, ur5):
    t = np.linspace(0, 1, 11)
    with pytest.raises(ValueError, match="q must have shape"):
        write_replay_html(tmp_path / "r.html", *ur5, t, np.zeros((10, 6)))
    with pytest.raises(ValueError, match="tool must have shape"):
        write_replay_html(tmp_path / "r.html", *ur5, t, np.zeros((11, 6)), tool=np.zeros((11, 2)))


def test_replay_is_self_contained(tmp_path, ur5):
    t = np.linspace(0, 1, 101)
    q = np.zeros((101, 6))
    q[:, 1] = np.linspace(-1.5, -0.5, 101)
    pts = np.c_[np.linspace(0.3, 0.5, 101), np.zeros(101), np.linspace(0.2, 0.4, 101)]
    rep = write_replay_html(tmp_path / "r.html", *ur5, t, q, pts, pts, pts, pts, fps=20, max_chunks=8)
    html = rep.path.read_text()
    assert rep.n_frames == 21 and rep.duration == pytest.approx(1.0) and rep.chunk_frames == 3
    assert "<script src" not in html and "viewer.connect" not in html  # no file, no server
    cmds = _commands(html)
    assert len(cmds) == count_commands(html)
    anims = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anims) == 1
    clips = {a["path"]: a["clip"] for a in anims[0]["animations"]}
    links = [p for p in clips if "/robot/visuals/" in p]
    assert len(links) == len(ur5[2].geometryObjects)
    for path in links:  # one key per frame, at frame numbers, played at fps
        clip = clips[path]
        assert clip["fps"] == 20
        for track in clip["tracks"]:
            assert [k["time"] for k in track["keys"]] == list(range(21))
    # 20 segments in pieces of 3 frames, per path, each shown once the robot has passed it
    pieces = [p for p in clips if "/overlay/tool/" in p]
    assert len(pieces) == 7
    shown_at = sorted(c["tracks"][0]["keys"][1]["time"] for p, c in clips.items() if p in pieces)
    assert shown_at == [3, 6, 9, 12, 15, 18, 20]


# ------------------------------------------------------------------ rate limiter
class FakeClock:
    def __init__(self):
        self.now = 0.0
        self.slept = 0.0

    def __call__(self):
        return self.now

    def sleep(self, dt):
        self.slept += dt
        self.now += dt


def test_rate_limiter_wall_clock():
    clock = FakeClock()
    lim = RateLimiter(30.0, clock=clock, sleep=clock.sleep)
    drawn = []
    for k in range(1000):  # 1 kHz of calls for 1 s
        clock.now = k * 0.001
        drawn.append(lim())
    assert 29 <= sum(drawn) <= 31 and drawn[0]


def test_rate_limiter_sim_time_and_pacing():
    clock = FakeClock()
    lim = RateLimiter(30.0, realtime_factor=None, clock=clock, sleep=clock.sleep)
    n = sum(lim(t) for t in np.arange(0, 2.0, 0.001))  # a fast sim: wall clock stands still
    assert 59 <= n <= 61 and clock.slept == 0.0

    clock = FakeClock()
    lim = RateLimiter(30.0, realtime_factor=0.5, clock=clock, sleep=clock.sleep)
    for t in np.arange(0, 2.0, 0.001):
        lim(t)
    assert clock.now == pytest.approx(2.0 / 0.5, abs=2 / 30)  # slow motion: 2 s take 4 s

    lim.reset()
    assert lim(0.0)  # a new run starts drawing at once
    assert lim(5.0) and lim(0.0)  # time going backwards restarts


# ------------------------------------------------------------------ offline recorder
def test_offline_static_html_equals_server_static_html():
    """The in-process recorder returns byte for byte what a real server returns."""
    box = MPath(("meshcat", "box"))
    anim = Animation()
    AnimationFrameVisualizer(anim, box, 0).set_transform(np.eye(4))
    AnimationFrameVisualizer(anim, box, 10).set_transform(tf.translation_matrix([0.1, 0, 0]))
    cmds = [
        SetObject(mg.Box([0.1, 0.2, 0.3]), mg.MeshLambertMaterial(color=0xFF0000), box),
        SetTransform(np.eye(4), box),
        SetProperty("visible", False, box),
        SetObject(mg.Box([0.1, 0.2, 0.3]), mg.MeshLambertMaterial(color=0x00FF00), box),
        SetAnimation(anim),
    ]
    offline = OfflineWindow()
    for c in cmds:
        offline.send(c)
    with MeshcatServer() as server, contextlib.redirect_stdout(io.StringIO()):
        window = ViewerWindow(zmq_url=server.zmq_url, start_server=False, server_args=[])
        for c in cmds:
            window.send(c)
        served = window.get_scene()
        window.zmq_socket.close(linger=0)
    assert offline.get_scene() == served


# ------------------------------------------------------------------ COLLADA reader
def test_collada_reader_matches_the_collision_free_mesh_loader(ur5):
    """Same triangles and extent as coal's loader (pinocchio's geometry) for every UR5 mesh."""
    _, _, visual_model = ur5
    for obj in visual_model.geometryObjects:
        parts = read_collada(obj.meshPath)
        # assimp (coal's loader) drops triangles with coincident corners; so does the reader
        assert sum(len(p.faces) for p in parts) == obj.geometry.num_tris, obj.name
        pts = np.concatenate([p.positions for p in parts])
        ref = np.asarray(obj.geometry.vertices())
        assert np.allclose(pts.min(0), ref.min(0), atol=1e-5), obj.name
        assert np.allclose(pts.max(0), ref.max(0), atol=1e-5), obj.name
        for p in parts:
            assert p.faces.max() < len(p.positions)
            assert np.allclose(np.linalg.norm(p.normals, axis=1), 1.0, atol=1e-4)
        assert len({p.rgba for p in parts}) == len(parts) >= 2  # one part per material


# ------------------------------------------------------------------ live view
def test_live_view_paths_grow_by_pieces_and_server_ends(ur5):
    with contextlib.redirect_stdout(io.StringIO()) as out:
        view = LiveView(*ur5, rate_hz=30.0, chunk_points=50, min_step=1e-3)
    assert view.url in out.getvalue() and view.url.startswith("http://127.0.0.1:")
    server = view._own_server
    try:
        q = np.zeros(6)
        s = np.linspace(0, 1, 1001)
        tool = np.c_[0.3 + 0.2 * s, -0.1 + 0.2 * s, 0.3 + 0 * s]  # 0.28 m: ~280 kept points
        drawn = [
            view.display(q, [0.5, 0, 0.3], [0.48, 0, 0.3], p + 0.01, p, t=ti) for ti, p in zip(s, tool, strict=True)
        ]
        view.display(q, None, None, tool[-1], tool[-1], t=1.0, force=True)
        assert 29 <= sum(drawn) <= 32
        n_points = view._paths["tool"].n_points
        assert 250 <= n_points <= 290
        kept = np.array(view._paths["tool"]._piece)
        html = view.static_html()
        pieces = {
            c["path"]: _line_points(c)
            for c in _commands(html)
            if c["type"] == "set_object" and "/overlay/tool/" in c["path"]
        }
        assert len(pieces) >= 5
        assert all(len(p) <= 50 + 40 for p in pieces.values())  # a piece + one frame's points
        ordered = [pieces[k] for k in sorted(pieces)]
        for a, b in zip(ordered, ordered[1:], strict=False):
            assert np.array_equal(a[-1], b[0])  # contiguous: each piece starts where one ended
        path = np.concatenate([ordered[0]] + [p[1:] for p in ordered[1:]])
        assert len(path) == n_points
        assert np.allclose(path[-1], tool[-1]) and np.allclose(path[0], tool[0])
        assert np.array_equal(path[-len(kept) :], kept.astype(np.float32))
        assert np.all(np.linalg.norm(np.diff(path, axis=0), axis=1) >= 1e-3 - 1e-7)
        view.reset_paths()
        assert not [c for c in _commands(view.static_html()) if "/overlay/tool/" in c["path"]]
    finally:
        view.close()
    assert not server.running


def _commands(html: str) -> list[dict]:
    """The meshcat commands a static page applies, decoded from its data: URLs."""
    import base64
    import re

    import umsgpack

    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def _line_points(cmd: dict) -> np.ndarray:
    """The (n, 3) points of a ``set_object`` command carrying a line."""
    (geometry,) = cmd["object"]["geometries"]
    ext = geometry["data"]["attributes"]["position"]["array"]
    return np.frombuffer(ext.data, dtype=np.float32).reshape(-1, 3)


def test_live_view_times_out_instead_of_hanging(ur5):
    server = MeshcatServer().start()
    with contextlib.redirect_stdout(io.StringIO()):
        view = LiveView(*ur5, server=server, timeout_s=0.5)
    try:
        server.stop()
        with pytest.raises(TimeoutError):
            view.display(np.zeros(6), force=True)
    finally:
        view.close()
