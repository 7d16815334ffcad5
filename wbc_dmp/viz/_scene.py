"""What every view draws, in one place: node names, colours, the fixed camera, the UR5 loader.

The live view, the offline replay and the screenshot helpers all build their scene here, so a
replay frame and a rendered configuration differ only by what is asked of them.

Camera in meshcat 0.3.2 (read from ``meshcat/viewer/dist/main.js`` and checked on screenshots):
the camera object sits at ``/Cameras/default/rotated/<object>``, ``rotated`` being a fixed
``Rx(pi/2)`` that turns three.js' y-up into meshcat's z-up, and its OrbitControls call
``camera.lookAt(controls.target)`` with the target ``(0, 0, 0)`` read as a *world* point. So a
transform on ``/Cameras/default`` moves the eye but the camera keeps looking at the world
origin. :func:`apply_camera` therefore keeps ``/Cameras/default`` at the identity, puts the
eye at ``eye - target`` through the camera's ``position`` property (in three.js coordinates:
``(dx, dz, -dy)``), sets ``fov``, and shifts ``/meshcat`` (everything this package draws),
``/Grid`` and ``/Axes`` by ``-target`` so that the chosen target lands on the origin.

The floor grid. meshcat's ``/Grid`` is a 20 m three.js ``GridHelper``: 82 lines, each one 20 m
segment. A camera inside its footprint, as ours is (a few metres from the robot), has most of those
segments pass behind it, and headless Chromium's WebGL (SwiftShader) drops a line segment with an end
behind the camera whole, so only the far part of the grid is drawn: a band across the top of the
frame, above and behind the arm. :func:`apply_camera` therefore replaces the grid's object by the
same grid (same size, spacing and colours) cut into :data:`FLOOR_PIECE` pieces (:func:`floor_grid`):
only the pieces behind the camera drop out, and the floor is drawn under the robot.
Pinocchio's ``setCameraTarget``/``setCameraPosition``/``setCameraPreset`` call methods that
meshcat 0.3.2 does not have, and are not used.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as Et
from dataclasses import dataclass

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as tf
import numpy as np

__all__ = [
    "Camera",
    "DEFAULT_CAMERA",
    "COLORS",
    "ROBOT_NODE",
    "OVERLAY_NODE",
    "TARGET_NODE",
    "GOAL_NODE",
    "REFERENCE_NODE",
    "TOOL_NODE",
    "TOOL_FRAME_NODE",
    "REFERENCE_FRAME_NODE",
    "add_triads",
    "pose_matrix",
    "load_ur5_models",
    "resolve_models",
    "add_robot",
    "add_markers",
    "apply_camera",
    "fit_camera",
    "floor_grid",
    "apply_plain_style",
    "place",
    "polyline",
]

# Node names, relative to the visualizer's root ``/meshcat``.
ROBOT_NODE = "robot"
OVERLAY_NODE = "overlay"
TARGET_NODE = "overlay/target"
GOAL_NODE = "overlay/goal_estimate"
REFERENCE_NODE = "overlay/reference"
TOOL_NODE = "overlay/tool"
#: triads (x red, y green, z blue) of the tool frame and of the DMP's orientation reference
TOOL_FRAME_NODE = "overlay/tool_frame"
REFERENCE_FRAME_NODE = "overlay/reference_frame"
TOOL_FRAME_SCALE = 0.12
REFERENCE_FRAME_SCALE = 0.07

#: 0xRRGGBB per overlay; chosen to be far from the robot's greys and blue-greys.
COLORS = {
    "target": 0xE01B1B,  # red sphere
    "goal_estimate": 0x12A84B,  # small green sphere
    "reference": 0x1F5FE0,  # blue line: DMP reference path
    "tool": 0xF08C00,  # orange line: executed tool path
}
TARGET_RADIUS = 0.035
GOAL_RADIUS = 0.018

# The UR5 reaches about 0.95 m from its shoulder (z = 0.089 m); a sphere of radius 1.0 m about
# (0, 0, 0.09) holds every configuration. The default camera sees all of that sphere.
WORKSPACE_CENTRE = (0.0, 0.0, 0.09)
WORKSPACE_RADIUS = 1.0


@dataclass(frozen=True)
class Camera:
    """A fixed perspective camera.

    Attributes
    ----------
    target : tuple of 3 float
        Point looked at, world frame (m).
    eye : tuple of 3 float
        Camera position, world frame (m). The image's up is world +z.
    fov : float
        Vertical field of view (degrees).
    """

    target: tuple = WORKSPACE_CENTRE
    eye: tuple = (1.675, -2.68, 1.43)
    fov: float = 40.0

    def offset(self) -> np.ndarray:
        """``eye - target``, shape (3,)."""
        return np.asarray(self.eye, float) - np.asarray(self.target, float)


#: Sees the whole UR5 workspace sphere (radius 1 m, distance 3.35 m, half-fov 20 deg), from the
#: front right and above, so no configuration is clipped.
DEFAULT_CAMERA = Camera()


def load_ur5_models():
    """Load the UR5 of ``example_robot_data`` as the pinocchio models a scene draws (not the
    :class:`~wbc_dmp.robot.Robot` the controller uses: that is :func:`wbc_dmp.robot.load_ur5`).

    Returns
    -------
    model : pinocchio.Model
    collision_model, visual_model : pinocchio.GeometryModel
    """
    import example_robot_data

    robot = example_robot_data.load("ur5")
    return robot.model, robot.collision_model, robot.visual_model


_ur5 = None  # loaded once per process; pinocchio models are only read here


def resolve_models(model=None, collision_model=None, visual_model=None):
    """Return the given models, or the UR5's (loaded once per process) when none is given.

    A ``model`` without a ``visual_model`` cannot be drawn and raises ``ValueError``.
    """
    global _ur5
    if model is None and collision_model is None and visual_model is None:
        if _ur5 is None:
            _ur5 = load_ur5_models()
        return _ur5
    if model is None or visual_model is None:
        raise ValueError("give model and visual_model (and optionally collision_model), or none")
    return model, collision_model, visual_model


class _IndexedMesh(mg.Geometry):
    """Binary indexed triangle mesh with per-vertex normals (three.js ``BufferGeometry``)."""

    def __init__(self, positions, normals, faces) -> None:
        super().__init__()
        self.positions = np.asarray(positions, dtype=np.float32)
        self.normals = None if normals is None else np.asarray(normals, dtype=np.float32)
        self.faces = np.asarray(faces, dtype=np.uint32)

    def lower(self, object_data):
        attrs = {"position": mg.pack_numpy_array(self.positions.T)}
        if self.normals is not None:
            attrs["normal"] = mg.pack_numpy_array(self.normals.T)
        return {
            "uuid": self.uuid,
            "type": "BufferGeometry",
            "data": {"attributes": attrs, "index": mg.pack_numpy_array(self.faces.T)},
        }


def _rgb_int(rgba) -> int:
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def _flat_mesh(geometry_object) -> _IndexedMesh | None:
    """A flat-shaded mesh from a coal BVH loaded from an .stl/.obj file, else ``None``.

    (meshcat 0.3.2 draws its own STL path black here.) coal has already applied ``meshScale`` to
    the vertices and pinocchio applies it again in the placement, so it is divided out here.
    """
    try:
        import coal
    except ImportError:
        return None
    geom = geometry_object.geometry
    if not (isinstance(geom, coal.BVHModelBase) and geometry_object.meshPath.lower().endswith((".stl", ".obj"))):
        return None
    scale = np.asarray(geometry_object.meshScale, dtype=float).reshape(3)
    vertices = np.asarray(geom.vertices(), dtype=float) / np.where(scale == 0, 1.0, scale)
    tris = np.array([[t[0], t[1], t[2]] for t in (geom.tri_indices(i) for i in range(geom.num_tris))], dtype=np.int64)
    corners = vertices[tris]  # (n, 3, 3): unshared vertices give flat faces
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return _IndexedMesh(corners.reshape(-1, 3), np.repeat(n, 3, axis=0), np.arange(3 * len(tris)).reshape(-1, 3))


@functools.cache
def _robot_visualizer_class():
    """pinocchio's ``MeshcatVisualizer``, with ``.dae`` meshes sent one binary mesh per material.

    See :mod:`wbc_dmp.viz._collada` for why (meshcat 0.3.2 drops the parts of multi-material
    COLLADA meshes). Any other geometry, a colour override, or a ``.dae`` outside the supported
    subset goes through pinocchio's own loader unchanged.
    """
    from pinocchio.visualize import MeshcatVisualizer

    from ._collada import ColladaError, read_collada

    class RobotVisualizer(MeshcatVisualizer):
        def loadViewerGeometryObject(self, geometry_object, geometry_type, color=None):
            path = geometry_object.meshPath
            if color is None and path.lower().endswith(".dae"):
                try:
                    parts = read_collada(path)
                except (ColladaError, OSError, ValueError, Et.ParseError):
                    parts = None
                if parts:
                    node = self.viewer[self.getViewerNodeName(geometry_object, geometry_type)]
                    for i, part in enumerate(parts):
                        material = mg.MeshPhongMaterial(color=_rgb_int(part.rgba))
                        if part.rgba[3] < 1.0:
                            material.transparent, material.opacity = True, float(part.rgba[3])
                        node[f"part{i}"].set_object(
                            mg.Mesh(_IndexedMesh(part.positions, part.normals, part.faces), material)
                        )
                    return
            mesh = _flat_mesh(geometry_object)
            if mesh is not None:
                rgba = geometry_object.meshColor if color is None else color
                self.viewer[self.getViewerNodeName(geometry_object, geometry_type)].set_object(
                    mg.Mesh(mesh, mg.MeshPhongMaterial(color=_rgb_int(rgba)))
                )
                return
            return super().loadViewerGeometryObject(geometry_object, geometry_type, color)

    return RobotVisualizer


def add_robot(vis: meshcat.Visualizer, model, collision_model=None, visual_model=None, show_collisions: bool = False):
    """Load the robot's meshes under ``/meshcat/robot`` and return the pinocchio visualizer.

    The visualizer is pinocchio's ``MeshcatVisualizer`` (``display(q)``, node names, placements
    unchanged) except that COLLADA meshes are sent as binary meshes, one per material (see
    :mod:`wbc_dmp.viz._collada`). Collision geometry is sent only when ``show_collisions`` (it
    would otherwise be sent hidden, which costs page size and loading time for nothing).
    """
    cls = _robot_visualizer_class()
    viz = cls(model, collision_model if show_collisions else None, visual_model)
    viz.initViewer(viewer=vis, open=False, loadModel=False)
    viz.loadViewerModel(rootNodeName=ROBOT_NODE)
    if show_collisions:
        viz.displayCollisions(True)
        viz.displayVisuals(False)
    return viz


def add_markers(vis: meshcat.Visualizer) -> None:
    """Create the target and goal-estimate spheres (hidden until first placed)."""
    for node, radius, colour in (
        (TARGET_NODE, TARGET_RADIUS, COLORS["target"]),
        (GOAL_NODE, GOAL_RADIUS, COLORS["goal_estimate"]),
    ):
        vis[node].set_object(mg.Sphere(radius), mg.MeshLambertMaterial(color=colour))
        vis[node].set_property("visible", False)


def add_triads(vis: meshcat.Visualizer, reference: bool = True) -> None:
    """Create the tool frame's triad (and the orientation reference's, smaller), hidden until placed."""
    nodes = [(TOOL_FRAME_NODE, TOOL_FRAME_SCALE)] + (
        [(REFERENCE_FRAME_NODE, REFERENCE_FRAME_SCALE)] if reference else []
    )
    for node, scale in nodes:
        vis[node].set_object(mg.triad(scale))
        vis[node].set_property("visible", False)


def pose_matrix(p, q_wxyz) -> np.ndarray:
    """4x4 homogeneous matrix of position ``p`` (3,) and unit quaternion ``q`` (w, x, y, z)."""
    T = tf.quaternion_matrix(np.asarray(q_wxyz, float))  # meshcat's transformations: w first
    T[:3, 3] = p
    return T


def place_pose(vis: meshcat.Visualizer, node: str, p, q_wxyz) -> None:
    """Put a triad ``node`` at pose (p, q); ``None`` or a NaN hides it."""
    if p is None or q_wxyz is None or not (np.all(np.isfinite(p)) and np.all(np.isfinite(q_wxyz))):
        vis[node].set_property("visible", False)
        return
    vis[node].set_transform(pose_matrix(p, q_wxyz))
    vis[node].set_property("visible", True)


def place(vis: meshcat.Visualizer, node: str, p) -> None:
    """Put ``node`` at point ``p`` (shape (3,)); ``None`` or a NaN hides it."""
    if p is None or not np.all(np.isfinite(p)):
        vis[node].set_property("visible", False)
        return
    vis[node].set_transform(tf.translation_matrix(np.asarray(p, float)))
    vis[node].set_property("visible", True)


def polyline(points, colour: int) -> mg.Line:
    """A connected line through ``points`` (shape (n, 3), n >= 2)."""
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float32).T)
    return mg.Line(mg.PointsGeometry(pts), mg.LineBasicMaterial(color=colour, linewidth=2))


#: the floor grid's lines are cut into pieces this long (m)
FLOOR_PIECE = 0.5


def floor_grid(size: float = 20.0, divisions: int = 40, piece: float | None = None) -> mg.LineSegments:
    """meshcat's floor grid (a ``size`` m square at z = 0, ``divisions`` cells a side, its centre lines
    0x444444 and the others 0x888888, as three.js' ``GridHelper(20, 40)``), with every line cut into
    pieces of at most ``piece`` m (default :data:`FLOOR_PIECE`; see the module docstring for why)."""
    piece = FLOOR_PIECE if piece is None else float(piece)
    half = size / 2.0
    ticks = np.linspace(-half, half, divisions + 1)
    n_cut = max(int(np.ceil(size / piece)), 1)
    cuts = np.linspace(-half, half, n_cut + 1)
    a, b = cuts[:-1], cuts[1:]
    segs = []
    cols = []
    for i, k in enumerate(ticks):
        grey = 0x44 / 255.0 if i == divisions // 2 else 0x88 / 255.0
        for along_x in (True, False):
            start = np.c_[a, np.full(n_cut, k)] if along_x else np.c_[np.full(n_cut, k), a]
            end = np.c_[b, np.full(n_cut, k)] if along_x else np.c_[np.full(n_cut, k), b]
            pts = np.empty((2 * n_cut, 3))
            pts[0::2, :2], pts[1::2, :2] = start, end
            pts[:, 2] = 0.0
            segs.append(pts)
            cols.append(np.full((2 * n_cut, 3), grey))
    pos = np.ascontiguousarray(np.concatenate(segs).T, dtype=np.float32)
    col = np.ascontiguousarray(np.concatenate(cols).T, dtype=np.float32)
    return mg.LineSegments(mg.PointsGeometry(pos, color=col), mg.LineBasicMaterial(vertexColors=True))


def apply_camera(vis: meshcat.Visualizer, camera: Camera = DEFAULT_CAMERA) -> None:
    """Fix the camera (see the module docstring for why the scene, not the camera, is moved) and put
    the floor grid, in pieces, at z = 0 under the robot."""
    shift = tf.translation_matrix(-np.asarray(camera.target, float))
    for node in ("/meshcat", "/Grid", "/Axes"):
        vis[node].set_transform(shift)
    vis["/Grid"].set_object(floor_grid())
    vis["/Cameras/default"].set_transform(np.eye(4))
    d = camera.offset()
    cam = vis["/Cameras/default/rotated/<object>"]
    cam.set_property("position", [float(d[0]), float(d[2]), float(-d[1])])
    cam.set_property("fov", float(camera.fov))


def apply_plain_style(vis: meshcat.Visualizer) -> None:
    """White page, no grid, no axes: what the pixel-counting helpers expect.

    Hiding ``/Background`` leaves the WebGL canvas transparent over the page's white body.
    (Setting its colours does not give white: the bundled three.js draws the gradient black.)
    """
    vis["/Background"].set_property("visible", False)
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)


def fit_camera(
    points,
    direction=None,
    fov: float = 40.0,
    aspect: float = 4.0 / 3.0,
    fill: float = 0.8,
    pad: float = 0.08,
) -> Camera:
    """A camera that frames ``points``: looking along ``-direction`` at their bounding box's centre,
    from the nearest distance at which every point (grown by ``pad``) lies within ``fill`` of the
    frame's half-height and half-width.

    Parameters
    ----------
    points : array, shape (n, 3)
        World points to frame (m); rows with NaN are ignored.
    direction : array, shape (3,), optional
        From the target towards the eye (any length); default that of :data:`DEFAULT_CAMERA`
        (front right, 23 deg above the horizon).
    fov : float
        Vertical field of view (deg).
    aspect : float
        The narrowest width / height the page is expected at (a 4:3 window; wider ones show more).
    fill : float
        Fraction of the half-frame the farthest-out point may reach.
    pad : float
        Margin added around each point (m): the meshes' extent about their frame origins.

    Returns
    -------
    Camera
    """
    p = np.asarray(points, float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.size == 0:
        return Camera(fov=fov)
    d = DEFAULT_CAMERA.offset() if direction is None else np.asarray(direction, float)
    back = d / np.linalg.norm(d)  # target -> eye
    fwd = -back
    up = np.array([0.0, 0.0, 1.0]) - fwd[2] * fwd
    up /= np.linalg.norm(up)
    right = np.cross(fwd, up)
    centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
    rel = p - centre
    x, y, z = np.abs(rel @ right) + pad, np.abs(rel @ up) + pad, rel @ fwd
    k_y = fill * np.tan(np.radians(fov) / 2.0)
    k_x = k_y * aspect
    dist = float(np.max(np.maximum(y / k_y, x / k_x) - z))
    dist = max(dist, 0.3)
    return Camera(
        target=tuple(float(v) for v in centre), eye=tuple(float(v) for v in centre + dist * back), fov=float(fov)
    )
