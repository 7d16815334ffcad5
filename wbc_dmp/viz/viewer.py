"""Live meshcat view of a run: robot, target, goal estimate, reference path and tool path.

:class:`LiveView` talks to a meshcat server on 127.0.0.1 (its own :class:`MeshcatServer` unless
one is given) and draws at a watchable rate however fast it is called: a :class:`RateLimiter`
decides which calls are drawn, and can pace a faster-than-real-time simulation down to
wall-clock speed.

Paths grow incrementally: points are collected on every call (closer than ``min_step`` to the
last one are dropped) and, on a drawn call, only the current piece of at most ``chunk_points``
points is re-sent; a full piece is left in the scene and a new one starts at its last point. So a
drawn frame costs O(chunk_points), not O(length of the path).

Every request to the server times out (``timeout_s``) instead of blocking forever as meshcat's
own client does when the server is gone.
"""

from __future__ import annotations

import contextlib
import io
import time
import webbrowser
from collections.abc import Callable

import meshcat
import numpy as np
import zmq
from meshcat.visualizer import ViewerWindow

from ._scene import (
    COLORS,
    DEFAULT_CAMERA,
    GOAL_NODE,
    REFERENCE_NODE,
    TARGET_NODE,
    TOOL_FRAME_NODE,
    TOOL_NODE,
    Camera,
    add_markers,
    add_robot,
    add_triads,
    apply_camera,
    apply_plain_style,
    place,
    place_pose,
    polyline,
    resolve_models,
)
from .server import MeshcatServer

__all__ = ["LiveView", "RateLimiter"]


class RateLimiter:
    """Let through at most ``rate_hz`` calls per second, optionally paced to wall-clock time.

    Parameters
    ----------
    rate_hz : float
        Most frames drawn per second (of simulated time when ``t`` is given, else of wall time).
    realtime_factor : float or None
        With ``t`` given: sleep so that simulated time advances at ``realtime_factor`` times
        wall-clock speed (1.0 = real time, 0.5 = slow motion). ``None`` never sleeps: calls in
        between are simply skipped. If the caller falls more than 0.25 s behind, the pacing
        re-anchors instead of rushing to catch up.
    clock, sleep : callables
        Injected for tests (default ``time.monotonic`` and ``time.sleep``).
    """

    def __init__(
        self,
        rate_hz: float = 30.0,
        realtime_factor: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError("rate_hz must be positive")
        if realtime_factor is not None and realtime_factor <= 0:
            raise ValueError("realtime_factor must be positive or None")
        self.period = 1.0 / float(rate_hz)
        self.realtime_factor = realtime_factor
        self._clock, self._sleep = clock, sleep
        self.reset()

    def reset(self) -> None:
        """Forget the past: the next call is drawn."""
        self._last_t: float | None = None
        self._last_wall: float | None = None
        self._anchor: tuple[float, float] | None = None  # (sim time, wall time)

    def __call__(self, t: float | None = None) -> bool:
        """Whether to draw now; ``t`` is the simulated time (s), if any."""
        now = self._clock()
        if t is None:
            if self._last_wall is not None and now - self._last_wall < self.period:
                return False
            self._last_wall = now
            return True
        t = float(t)
        if self._last_t is not None and t < self._last_t:
            self.reset()  # time went backwards: a new run
        if self._last_t is not None and t - self._last_t < self.period * (1.0 - 1e-9):
            return False
        if self.realtime_factor is not None:
            if self._anchor is None:
                self._anchor = (t, now)
            due = self._anchor[1] + (t - self._anchor[0]) / self.realtime_factor
            if due > now:
                self._sleep(due - now)
            elif now - due > 0.25:
                self._anchor = (t, now)
        self._last_t = t
        self._last_wall = self._clock()
        return True


class _TimeoutWindow(ViewerWindow):
    """meshcat's client window with send/receive timeouts on its zmq REQ socket."""

    zmq_socket: zmq.Socket | None

    def __init__(self, zmq_url: str, timeout_s: float) -> None:
        self._timeout_ms = int(timeout_s * 1000)
        with contextlib.redirect_stdout(io.StringIO()):  # it prints the URL; LiveView does
            try:
                super().__init__(zmq_url=zmq_url, start_server=False, server_args=[])
            except zmq.Again as exc:
                self.close()
                raise TimeoutError(f"no meshcat server answering at {zmq_url}") from exc

    def connect_zmq(self) -> None:
        old = getattr(self, "zmq_socket", None)
        if old is not None:
            old.close(linger=0)
        super().connect_zmq()
        sock = self.zmq_socket
        assert sock is not None  # connect_zmq made it
        for opt in (zmq.RCVTIMEO, zmq.SNDTIMEO):
            sock.setsockopt(opt, self._timeout_ms)
        sock.setsockopt(zmq.LINGER, 0)

    def send(self, command) -> None:
        try:
            super().send(command)
        except zmq.Again as exc:
            raise TimeoutError(f"meshcat server at {self.zmq_url} did not answer") from exc

    def get_scene(self) -> str:
        try:
            return super().get_scene()
        except zmq.Again as exc:
            raise TimeoutError(f"meshcat server at {self.zmq_url} did not answer") from exc

    def close(self) -> None:
        sock, self.zmq_socket = getattr(self, "zmq_socket", None), None
        if sock is not None:
            sock.close(linger=0)


class _LivePath:
    """A polyline in the scene that grows piece by piece (see the module docstring)."""

    def __init__(self, vis: meshcat.Visualizer, node: str, colour: int, min_step: float, chunk_points: int) -> None:
        self.vis, self.node, self.colour = vis, node, colour
        self.min_step, self.chunk_points = float(min_step), max(2, int(chunk_points))
        self.clear(delete=False)

    def clear(self, delete: bool = True) -> None:
        if delete:
            self.vis[self.node].delete()
        self._piece: list[np.ndarray] = []
        self._n_pieces = 0
        self._dirty = False
        self.n_points = 0

    def append(self, p) -> None:
        if p is None:
            return
        p = np.asarray(p, dtype=float).reshape(3)
        if not np.all(np.isfinite(p)):
            return
        if self._piece and np.linalg.norm(p - self._piece[-1]) < self.min_step:
            return
        self._piece.append(p.copy())
        self.n_points += 1
        self._dirty = True

    def flush(self) -> None:
        if not self._dirty:
            return
        if len(self._piece) >= 2:
            self.vis[f"{self.node}/c{self._n_pieces:05d}"].set_object(polyline(np.array(self._piece), self.colour))
        if len(self._piece) >= self.chunk_points:
            self._n_pieces += 1
            self._piece = [self._piece[-1]]
        self._dirty = False


class LiveView:
    """Live meshcat view of the robot and the task.

    Parameters
    ----------
    model, collision_model, visual_model : pinocchio models, optional
        The UR5 of ``example_robot_data`` when none is given.
    server : MeshcatServer, optional
        A running server to draw into. Without it (and without ``zmq_url``) the view starts its
        own server and stops it in :meth:`close`.
    zmq_url : str, optional
        Address of an already running meshcat server.
    rate_hz, realtime_factor : float
        See :class:`RateLimiter`.
    camera : Camera
        Initial camera (the page stays interactive).
    plain : bool
        White background without grid and axes.
    open_browser : bool
        Open the page in the default browser.
    print_url : bool
        Print the page's URL.
    min_step : float
        Path points closer than this (m) to the previous one are dropped.
    chunk_points : int
        Points per path piece.
    timeout_s : float
        Timeout of each request to the server.

    Examples
    --------
    >>> with LiveView(rate_hz=30, realtime_factor=1.0) as view:        # doctest: +SKIP
    ...     for k in range(n):
    ...         view.display(q[k], target[k], goal[k], ref[k], tool[k], t=t[k])
    """

    def __init__(
        self,
        model=None,
        collision_model=None,
        visual_model=None,
        *,
        server: MeshcatServer | None = None,
        zmq_url: str | None = None,
        rate_hz: float = 30.0,
        realtime_factor: float | None = None,
        camera: Camera = DEFAULT_CAMERA,
        plain: bool = False,
        open_browser: bool = False,
        print_url: bool = True,
        min_step: float = 1e-3,
        chunk_points: int = 200,
        timeout_s: float = 10.0,
    ) -> None:
        model, collision_model, visual_model = resolve_models(model, collision_model, visual_model)
        self._own_server: MeshcatServer | None = None
        if zmq_url is None:
            if server is None:
                server = self._own_server = MeshcatServer().start()
            elif not server.running:
                raise ValueError(f"{server!r} is not running")
            zmq_url = server.zmq_url
        assert zmq_url is not None  # a running server has its URLs
        self.server = server
        try:
            self._window = _TimeoutWindow(zmq_url, timeout_s)
            self.vis = meshcat.Visualizer(window=self._window)
            self.vis.delete()  # this view owns /meshcat
            if plain:
                apply_plain_style(self.vis)
            apply_camera(self.vis, camera)
            self.robot = add_robot(self.vis, model, collision_model, visual_model)
            add_markers(self.vis)
            add_triads(self.vis, reference=False)
            self._paths = {
                "reference": _LivePath(self.vis, REFERENCE_NODE, COLORS["reference"], min_step, chunk_points),
                "tool": _LivePath(self.vis, TOOL_NODE, COLORS["tool"], min_step, chunk_points),
            }
        except BaseException:
            self.close()
            raise
        self.limiter = RateLimiter(rate_hz, realtime_factor)
        self.n_drawn = 0
        if print_url:
            print(f"wbc_dmp live view: {self.url}", flush=True)
        if open_browser:
            webbrowser.open(self.url, new=2)

    @property
    def url(self) -> str:
        """The page to open in a browser (``http://127.0.0.1:PORT/static/``)."""
        return self._window.web_url

    @property
    def zmq_url(self) -> str:
        return self._window.zmq_url

    def display(
        self,
        q,
        target=None,
        goal_est=None,
        ref_point=None,
        tool_point=None,
        *,
        t: float | None = None,
        force: bool = False,
        tool_q=None,
    ) -> bool:
        """Show one instant; drawn only when the rate limiter lets it through.

        Parameters
        ----------
        q : array, shape (nq,)
            Joint positions.
        target, goal_est : array, shape (3,), optional
            Target and current goal estimate; ``None`` or NaN hides the sphere.
        ref_point, tool_point : array, shape (3,), optional
            DMP reference point and tool point; appended to their paths on every call.
        t : float, optional
            Simulated time (s): rate limiting and pacing follow it; else wall time.
        tool_q : array, shape (4,), optional
            Tool orientation (w, x, y, z): the tool frame's triad is drawn at ``tool_point``.
        force : bool
            Draw regardless of the rate limiter (e.g. the final state).

        Returns
        -------
        drawn : bool
        """
        self._paths["reference"].append(ref_point)
        self._paths["tool"].append(tool_point)
        if not (self.limiter(t) or force):
            return False
        self.robot.display(np.asarray(q, dtype=float))
        place(self.vis, TARGET_NODE, target)
        place(self.vis, GOAL_NODE, goal_est)
        if tool_q is not None:
            place_pose(self.vis, TOOL_FRAME_NODE, tool_point, tool_q)
        for path in self._paths.values():
            path.flush()
        self.n_drawn += 1
        return True

    def reset_paths(self) -> None:
        """Erase both paths (e.g. before a new run) and restart the rate limiter."""
        for path in self._paths.values():
            path.clear()
        self.limiter.reset()

    def static_html(self) -> str:
        """The current scene as a self-contained HTML page (meshcat's ``static_html()``)."""
        return self.vis.static_html()

    def close(self) -> None:
        """Close the connection, and stop the server if this view started it."""
        window = getattr(self, "_window", None)
        if window is not None:
            window.close()
        if self._own_server is not None:
            self._own_server.stop()
            self._own_server = None

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
