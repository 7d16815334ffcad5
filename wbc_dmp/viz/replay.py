"""A self-contained offline HTML replay of a logged run (``meshcat.animation`` + ``static_html``).

The page holds meshcat's viewer (three.js bundled), the robot meshes and one animation; it opens
from disk with no network and no server. It shows what :class:`~wbc_dmp.viz.viewer.LiveView`
shows: the robot, the target (red sphere), the goal estimate (small green sphere), the DMP
reference path (blue) and the executed tool path (orange), on meshcat's floor grid, framed by a
camera fitted to the run (:func:`~wbc_dmp.viz._scene.fit_camera`: the robot's swept meshes and the
paths), with a title, a legend of the spheres and paths, and a readout of the run's time (and of
the deadline, when given) over the view (:mod:`wbc_dmp.viz._hud`).

Frames. The log ``t`` (any rate, increasing) is subsampled to ``fps``: frame ``k`` is shown at
animation time ``k / fps`` and displays the log sample nearest to ``t[0] + k / fps``; the first
frame is always sample 0 and the last frame always sample ``n - 1`` (placed at the first frame
time at or after ``t[-1]``), so playback runs at wall-clock speed within one frame.

Paths. three.js animation tracks cannot grow a line (``geometry.drawRange`` is not a property a
track can bind to), so with ``progressive=True`` each path is cut into at most ``max_chunks``
pieces, each a line node whose ``visible`` is animated: a piece appears when the robot has
passed its end, so the drawn path lags the tool by less than one piece
(``ceil(n_frames / max_chunks)`` frames). ``progressive=False`` draws both paths whole.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import meshcat.transformations as tf
import numpy as np
from meshcat.animation import Animation, AnimationClip, AnimationTrack

from ._hud import hud_html, inject_hud
from ._offline import offline_visualizer
from ._scene import (
    COLORS,
    DEFAULT_CAMERA,
    GOAL_NODE,
    REFERENCE_FRAME_NODE,
    REFERENCE_NODE,
    TARGET_NODE,
    TOOL_FRAME_NODE,
    TOOL_NODE,
    WORKSPACE_CENTRE,
    WORKSPACE_RADIUS,
    Camera,
    add_markers,
    add_robot,
    add_triads,
    apply_camera,
    apply_plain_style,
    fit_camera,
    polyline,
    pose_matrix,
    resolve_models,
)

__all__ = ["Replay", "subsample_indices", "write_replay_html"]


@dataclass(frozen=True)
class Replay:
    """What :func:`write_replay_html` wrote.

    Attributes
    ----------
    path : Path
        The HTML file.
    fps : float
        Animation frame rate.
    frame_index : ndarray, shape (n_frames,)
        Log sample shown at each frame.
    chunk_frames : int
        Frames per path piece (progressive paths), 0 when paths are drawn whole.
    camera : Camera
        The page's initial camera (the one given, or the one fitted to the run).
    """

    path: Path
    fps: float
    frame_index: np.ndarray
    chunk_frames: int
    camera: Camera = DEFAULT_CAMERA

    @property
    def n_frames(self) -> int:
        return int(self.frame_index.size)

    @property
    def duration(self) -> float:
        """Animation time of the last frame (s)."""
        return (self.n_frames - 1) / self.fps

    def frame_time(self, k: int) -> float:
        """Animation time (s) at which frame ``k`` is shown (negative ``k`` counts from the end)."""
        k = range(self.n_frames)[k]
        return k / self.fps


def subsample_indices(t, fps: float) -> np.ndarray:
    """Log samples shown at ``fps`` (see the module docstring).

    Parameters
    ----------
    t : array, shape (n,)
        Increasing sample times (s).
    fps : float

    Returns
    -------
    index : ndarray of int, shape (n_frames,)
        ``index[0] == 0`` and ``index[-1] == n - 1``; non-decreasing.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"t must have shape (n,), n >= 1; got {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError("t must be finite and non-decreasing")
    if fps <= 0:
        raise ValueError("fps must be positive")
    n = t.size
    if n == 1 or t[-1] == t[0]:
        return np.array([0, n - 1]) if n > 1 else np.array([0])
    n_frames = int(np.ceil((t[-1] - t[0]) * fps - 1e-9)) + 1
    wanted = t[0] + np.arange(n_frames) / fps
    after = np.clip(np.searchsorted(t, wanted, side="left"), 0, n - 1)
    before = np.clip(after - 1, 0, n - 1)
    index = np.where(np.abs(t[before] - wanted) <= np.abs(t[after] - wanted), before, after)
    index[0], index[-1] = 0, n - 1
    return np.maximum.accumulate(index)


def write_replay_html(
    path,
    model,
    collision_model,
    visual_model,
    t,
    q,
    target=None,
    goal_est=None,
    reference=None,
    tool=None,
    *,
    tool_q=None,
    reference_q=None,
    fps: float = 30.0,
    camera: Camera | None = None,
    plain: bool = False,
    autoplay: bool = True,
    progressive: bool = True,
    max_chunks: int = 120,
    title: str | None = None,
    deadline=None,
) -> Replay:
    """Write an offline HTML replay of a run.

    Parameters
    ----------
    path : path-like
        Output ``.html`` file (parent folders are created).
    model, collision_model, visual_model : pinocchio models or None
        ``None`` for all three: the UR5 of ``example_robot_data``.
    t : array, shape (n,)
        Log times (s), increasing.
    q : array, shape (n, nq)
        Joint positions.
    target, goal_est : array, shape (n, 3), optional
        Target and goal-estimate positions; rows with NaN hide the sphere.
    reference, tool : array, shape (n, 3), optional
        DMP reference point and executed tool point; their traces are drawn.
    tool_q, reference_q : array, shape (n, 4), optional
        Tool orientation and the DMP's orientation reference (w, x, y, z): a triad at the tool
        point (and a smaller one at the reference point) turns with each, so the tool frame's
        orientation can be watched.
    fps : float
        Replay frame rate; the log is subsampled to it.
    camera : Camera, optional
        Initial camera (the page stays interactive); default: fitted to the run, the robot's meshes
        over every frame and the paths (and the spheres within 0.3 m of the robot's reach) within
        80 % of a 4:3 frame.
    plain : bool
        White background without grid (as the screenshots use); ``False`` keeps meshcat's look.
    autoplay : bool
        Start playing when the page opens.
    progressive : bool
        Reveal the paths as the robot goes (see the module docstring).
    max_chunks : int
        Most pieces per progressive path.
    title : str, optional
        The page's title, shown over the view (default: "wbc-dmp replay: <robot>, <duration> s").
    deadline : array, shape (n,), optional
        The desired deadline T_hat (s) at each log sample, shown beside the time.

    Returns
    -------
    Replay
    """
    import pinocchio as pin

    model, collision_model, visual_model = resolve_models(model, collision_model, visual_model)
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    n = t.size
    if q.shape != (n, model.nq):
        raise ValueError(f"q must have shape ({n}, {model.nq}); got {q.shape}")
    series = {}
    for name, arr in (("target", target), ("goal_est", goal_est), ("reference", reference), ("tool", tool)):
        if arr is not None:
            arr = np.asarray(arr, dtype=float)
            if arr.shape != (n, 3):
                raise ValueError(f"{name} must have shape ({n}, 3); got {arr.shape}")
            series[name] = arr
    if deadline is not None:
        deadline = np.asarray(deadline, dtype=float)
        if deadline.shape != (n,):
            raise ValueError(f"deadline must have shape ({n},); got {deadline.shape}")
    index = subsample_indices(t, fps)
    n_frames = index.size
    frames = list(range(n_frames))

    vis = offline_visualizer()
    if plain:
        apply_plain_style(vis)
    viz = add_robot(vis, model, collision_model, visual_model)
    viz.display(q[index[0]])  # static first frame, with any mesh scale in the matrices
    anim = Animation(default_framerate=fps)

    # Robot: position + quaternion tracks per visual geometry (scale stays from the first frame).
    data, vdata = viz.data, viz.visual_data
    objs = list(visual_model.geometryObjects)
    pos = np.empty((len(objs), n_frames, 3))
    quat = np.empty((len(objs), n_frames, 4))
    for k, i in enumerate(index):
        pin.forwardKinematics(model, data, q[i])
        pin.updateGeometryPlacements(model, data, visual_model, vdata)
        for j in range(len(objs)):
            M = vdata.oMg[j]
            pos[j, k] = M.translation
            w, x, y, z = tf.quaternion_from_matrix(M.homogeneous)
            quat[j, k] = (x, y, z, w)
    if camera is None:
        camera = fit_camera(_framed_points(pos, series, index))
    apply_camera(vis, camera)
    for j, obj in enumerate(objs):
        _continuous_quaternions(quat[j])
        node = vis[viz.getViewerNodeName(obj, pin.GeometryType.VISUAL)]
        anim.clips[node.path] = AnimationClip(
            tracks={
                "position": AnimationTrack("position", "vector3", frames, pos[j].tolist()),
                "quaternion": AnimationTrack("quaternion", "quaternion", frames, quat[j].tolist()),
            },
            fps=fps,
        )

    # Target and goal estimate.
    if "target" in series or "goal_est" in series:
        add_markers(vis)
    for name, node_name in (("target", TARGET_NODE), ("goal_est", GOAL_NODE)):
        if name in series:
            _marker_clip(vis, anim, node_name, series[name][index], frames, fps)

    # Frames: the tool's triad (and the orientation reference's) turning along the run.
    frames_q = [(TOOL_FRAME_NODE, "tool", tool_q), (REFERENCE_FRAME_NODE, "reference", reference_q)]
    frames_q = [(nd, key, np.asarray(qq, float)) for nd, key, qq in frames_q if qq is not None and key in series]
    if frames_q:
        add_triads(vis, reference=any(nd == REFERENCE_FRAME_NODE for nd, _, _ in frames_q))
    for node_name, key, qq in frames_q:
        if qq.shape != (n, 4):
            raise ValueError(f"{key}_q must have shape ({n}, 4); got {qq.shape}")
        pts, qs = series[key][index], qq[index]
        xyzw = np.ascontiguousarray(qs[:, [1, 2, 3, 0]])
        _continuous_quaternions(xyzw)
        node = vis[node_name]
        node.set_transform(pose_matrix(pts[0], qs[0]))
        node.set_property("visible", True)
        anim.clips[node.path] = AnimationClip(
            tracks={
                "position": AnimationTrack("position", "vector3", frames, pts.tolist()),
                "quaternion": AnimationTrack("quaternion", "quaternion", frames, xyzw.tolist()),
            },
            fps=fps,
        )

    # Paths.
    chunk = 0
    for name, node_name in (("reference", REFERENCE_NODE), ("tool", TOOL_NODE)):
        if name not in series:
            continue
        colour = COLORS["tool" if name == "tool" else "reference"]
        pts = series[name][index]
        if not progressive:
            good = pts[np.all(np.isfinite(pts), axis=1)]
            if len(good) >= 2:
                vis[node_name].set_object(polyline(good, colour))
            continue
        chunk = max(1, int(np.ceil(n_frames / max_chunks)))
        for c, start in enumerate(range(0, n_frames - 1, chunk)):
            stop = min(start + chunk, n_frames - 1)
            piece = pts[start : stop + 1]
            piece = piece[np.all(np.isfinite(piece), axis=1)]
            if len(piece) < 2:
                continue
            node = vis[f"{node_name}/p{c:04d}"]
            node.set_object(polyline(piece, colour))
            node.set_property("visible", False)
            anim.clips[node.path] = AnimationClip(
                tracks={"visible": AnimationTrack("visible", "boolean", [0, stop], [False, True])}, fps=fps
            )

    vis.set_animation(anim, play=autoplay, repetitions=1)
    if title is None:
        title = f"wbc-dmp replay: {model.name or 'robot'}, {t[-1] - t[0]:.1f} s"
    shown = [k for k in ("target", "goal_est", "reference", "tool") if k in series] + (["frames"] if frames_q else [])
    per_frame = None
    if deadline is not None:
        per_frame = [float(v) if np.isfinite(v) else None for v in deadline[index]]
    hud = hud_html(title, shown, float(t[0]), float(t[-1]), float(fps), per_frame)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(inject_hud(vis.static_html(), hud, title), encoding="utf-8")
    return Replay(path=path, fps=float(fps), frame_index=index, chunk_frames=chunk, camera=camera)


def _framed_points(pos: np.ndarray, series: dict, index: np.ndarray) -> np.ndarray:
    """What the fitted camera frames, shape (m, 3): the robot's visual geometry origins over every frame,
    its base, the DMP and tool paths, and the spheres where they are within 0.3 m of the robot's reach."""
    parts = [pos.reshape(-1, 3), np.zeros((1, 3))]
    for key in ("reference", "tool"):
        if key in series:
            parts.append(series[key][index])
    for key in ("target", "goal_est"):
        if key in series:
            p = series[key][index]
            near = np.linalg.norm(p - np.asarray(WORKSPACE_CENTRE), axis=1) <= WORKSPACE_RADIUS + 0.3
            parts.append(p[near])
    return np.concatenate(parts)


def _continuous_quaternions(quat: np.ndarray) -> None:
    """Flip signs in place so consecutive keys are in the same hemisphere (short slerps)."""
    for k in range(1, len(quat)):
        if np.dot(quat[k], quat[k - 1]) < 0:
            quat[k] = -quat[k]


def _marker_clip(vis, anim, node_name, pts, frames, fps) -> None:
    """Position track for a sphere; a ``visible`` track where some rows are NaN."""
    finite = np.all(np.isfinite(pts), axis=1)
    node = vis[node_name]
    if not finite.any():
        return
    filled = pts.copy()
    first = int(np.argmax(finite))
    filled[:first] = pts[first]
    for k in range(first + 1, len(pts)):
        if not finite[k]:
            filled[k] = filled[k - 1]
    node.set_transform(tf.translation_matrix(filled[0]))
    node.set_property("visible", bool(finite[0]))
    tracks = {"position": AnimationTrack("position", "vector3", frames, filled.tolist())}
    if not finite.all():
        tracks["visible"] = AnimationTrack("visible", "boolean", frames, [bool(v) for v in finite])
    anim.clips[node.path] = AnimationClip(tracks=tracks, fps=fps)
