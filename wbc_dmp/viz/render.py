"""Deterministic screenshots of meshcat pages in a real headless Chromium, and pixel helpers.

A page is rendered by Debian's ``/usr/bin/chromium`` driven by Playwright for Python (no browser
download): WebGL through SwiftShader, a fixed viewport, a fresh empty profile per
:class:`Renderer`, no network (the context is offline; every request the page makes is logged
in :attr:`Renderer.requests`). The flags are those in ``CHROMIUM_ARGS``; ``--use-gl=swiftshader``
is deliberately absent (it breaks WebGL there).

When is a page ready? ``static_html()`` applies its scene with one asynchronous
``fetch("data:...").then(... viewer.handle_command_bytearray(...))`` per command. An init script
counts the commands ``MeshCat.Viewer.prototype.handle_command`` has applied; the screenshot is
taken once all commands written in the page are applied, the dat.GUI panel is hidden, and the
viewer has rendered and two animation frames have passed. A replay is seeked with meshcat's own
animator (``viewer.animator.pause()`` then ``seek(t)``, see ``Animator`` in
``meshcat/viewer/dist/main.js``) before that last step.

Pixel helpers work on ``uint8`` arrays of shape (H, W, 3) against the plain white background that
``plain=True`` scenes have.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._offline import offline_visualizer
from ._scene import (
    COLORS,
    DEFAULT_CAMERA,
    GOAL_NODE,
    REFERENCE_NODE,
    TARGET_NODE,
    TOOL_NODE,
    Camera,
    add_markers,
    add_robot,
    apply_camera,
    apply_plain_style,
    place,
    polyline,
    resolve_models,
)

__all__ = [
    "CHROMIUM",
    "CHROMIUM_ARGS",
    "DEFAULT_SIZE",
    "Renderer",
    "BBox",
    "ImageDiff",
    "chromium_available",
    "count_commands",
    "configuration_html",
    "render_configuration",
    "render_replay_frames",
    "foreground_mask",
    "colour_mask",
    "pixel_count",
    "bounding_box",
    "image_difference",
    "save_png",
    "load_png",
]

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
DEFAULT_SIZE = (640, 480)  # (width, height) in CSS pixels, device scale factor 1

_COMMAND_MARK = "viewer.handle_command_bytearray("

# Counts the scene commands the page has applied. Runs before any page script; patches
# MeshCat.Viewer.prototype.handle_command the moment the bundle defines window.MeshCat.
_INIT_SCRIPT = """
(() => {
  let mc;
  window.__wbc_handled = 0;
  Object.defineProperty(window, 'MeshCat', {
    configurable: true,
    get() { return mc; },
    set(v) {
      mc = v;
      const original = v.Viewer.prototype.handle_command;
      v.Viewer.prototype.handle_command = function (cmd) {
        const result = original.call(this, cmd);
        window.__wbc_handled += 1;
        return result;
      };
    },
  });
})();
"""

_PREPARE_JS = """
([plain, hide]) => {
  viewer.gui.domElement.style.display = 'none';
  if (plain) {
    for (const el of document.querySelectorAll('.wbc-hud')) { el.style.display = 'none'; }
    viewer.scene_tree.find(['Background']).object.visible = false;
    viewer.hide_background();
    viewer.scene_tree.find(['Grid']).object.visible = false;
    viewer.scene_tree.find(['Axes']).object.visible = false;
  }
  for (const path of hide) {
    viewer.scene_tree.find(path.split('/').filter(x => x.length > 0)).object.visible = false;
  }
  viewer.set_3d_pane_size();
}
"""

_SEEK_JS = """
(t) => {
  const a = viewer.animator;
  if (a.actions.length === 0) { throw new Error('this page has no animation'); }
  a.pause();
  for (const action of a.actions) { action.enabled = true; action.paused = false; action.play(); }
  const time = (t === null) ? a.duration : t;
  a.seek(time);
  return [time, a.duration];
}
"""

# Shows every scene path a layer list has hidden before (as it was), then hides this layer's paths.
_LAYER_JS = """
(hide) => {
  window.__wbc_layer_state = window.__wbc_layer_state || new Map();
  const state = window.__wbc_layer_state;
  for (const [obj, visible] of state) { obj.visible = visible; }
  for (const path of hide) {
    const obj = viewer.scene_tree.find(path.split('/').filter(x => x.length > 0)).object;
    if (!state.has(obj)) { state.set(obj, obj.visible); }
    obj.visible = false;
  }
}
"""

_SETTLE_JS = """
() => new Promise(resolve => {
  viewer.render();
  requestAnimationFrame(() => requestAnimationFrame(() => resolve(true)));
})
"""


def count_commands(html: str) -> int:
    """Number of scene commands in a ``static_html()`` page."""
    return html.count(_COMMAND_MARK)


def chromium_available(path: str = CHROMIUM) -> bool:
    """Whether the Chromium executable exists and is executable."""
    return os.path.isfile(path) and os.access(path, os.X_OK)


class Renderer:
    """One headless Chromium (fresh empty profile) that renders many meshcat pages.

    Parameters
    ----------
    size : (int, int)
        Viewport ``(width, height)``; screenshots have shape ``(height, width, 3)``.
    executable_path : str
        The Chromium binary (Debian's by default; nothing is downloaded).
    timeout_s : float
        Per page: load plus scene application.
    offline : bool
        Emulate no network in the browser context.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(
        self,
        size: tuple[int, int] = DEFAULT_SIZE,
        executable_path: str = CHROMIUM,
        timeout_s: float = 60.0,
        offline: bool = True,
    ) -> None:
        if not chromium_available(executable_path):
            raise FileNotFoundError(f"no Chromium at {executable_path}")
        from playwright.sync_api import sync_playwright

        self.size = (int(size[0]), int(size[1]))
        self.offline = bool(offline)
        self.timeout_ms = float(timeout_s) * 1000.0
        self.requests: list[str] = []  # URLs requested by the last page
        self.errors: list[str] = []  # uncaught page errors of the last page
        self._pw = sync_playwright().start()
        try:
            # user_data_dir="": Playwright makes a fresh empty profile and removes it with the
            # browser, also when this process is killed (its driver outlives us long enough).
            self._context = self._pw.chromium.launch_persistent_context(
                "",
                executable_path=executable_path,
                headless=True,
                args=list(CHROMIUM_ARGS),
                viewport={"width": self.size[0], "height": self.size[1]},
                device_scale_factor=1,
                offline=offline,
                handle_sigint=False,
                handle_sigterm=False,
                handle_sighup=False,
            )
        except BaseException:
            self._pw.stop()
            raise
        self._context.add_init_script(_INIT_SCRIPT)
        self._context.set_default_timeout(self.timeout_ms)

    # ---------------------------------------------------------------------------------
    def render_html(
        self,
        page_source: str | os.PathLike,
        *,
        seek: float | str | None = None,
        plain: bool = True,
        hide: Sequence[str] = (),
        out: str | os.PathLike | None = None,
    ) -> np.ndarray:
        """Screenshot a meshcat page.

        Parameters
        ----------
        page_source : str or path-like
            HTML text (a ``str``, e.g. ``static_html()`` output), or the path of an HTML file
            (a ``Path``; opened as a ``file://`` URL).
        seek : float or "end" or None
            For a page with an animation: the animation time (s) to show, ``"end"`` for the
            last frame. ``None`` leaves the page as loaded.
        plain : bool
            Hide background, grid and axes (white page), and a replay's title, legend and time readout.
        hide : sequence of str
            Scene paths to hide, e.g. ``"meshcat/overlay"``.
        out : path-like, optional
            Also write the screenshot there as PNG.

        Returns
        -------
        image : ndarray, shape (height, width, 3), uint8
        """
        (image,) = self.render_frames(page_source, [seek], plain=plain, hide=hide)
        if out is not None:
            save_png(image, out)
        return image

    def render_frames(
        self,
        page_source: str | os.PathLike,
        seeks: Sequence[float | str | None],
        *,
        plain: bool = True,
        hide: Sequence[str] = (),
    ) -> list[np.ndarray]:
        """Load a page once and screenshot it at each animation time in ``seeks``.

        Same parameters as :meth:`render_html`; returns one image per entry of ``seeks``.
        """
        if isinstance(page_source, os.PathLike):
            file = Path(page_source).resolve()
            return self._render(
                file.as_uri(), count_commands(file.read_text(encoding="utf-8")), list(seeks), plain, hide
            )
        # Loading from a file is about twice as fast as page.set_content for multi-MB pages;
        # the file is removed as soon as the page has loaded it.
        html = str(page_source)
        fd, name = tempfile.mkstemp(prefix="wbc-dmp-page-", suffix=".html")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(html)
        file = Path(name)
        return self._render(file.as_uri(), count_commands(html), list(seeks), plain, hide, remove=file)

    def render_layers(
        self, page_source: os.PathLike, seeks: Sequence[float | str | None], layers: Sequence[Sequence[str]]
    ) -> list[list[np.ndarray]]:
        """Load a page file once (meshcat's look: background, grid, axes) and, at each animation time in
        ``seeks``, screenshot it once per entry of ``layers`` with those scene paths hidden (e.g.
        ``[[], ["Grid"]]``): the difference of two shots of one frame is what a hidden part drew.

        Returns ``images[i_seek][i_layer]``, each of shape (height, width, 3), uint8.
        """
        file = Path(page_source).resolve()
        n = count_commands(file.read_text(encoding="utf-8"))
        flat = self._render(file.as_uri(), n, list(seeks), False, (), layers=[list(map(str, h)) for h in layers])
        k = len(layers)
        return [flat[i * k : (i + 1) * k] for i in range(len(seeks))]

    def read_frames(
        self, page_source: os.PathLike, seeks: Sequence[float | str | None], script: str, *, plain: bool = False
    ) -> list:
        """Load a page file once and, at each animation time in ``seeks``, evaluate ``script`` (a
        JavaScript function of no argument, e.g. ``"() => document.title"``) once the frame is drawn.

        Returns one value per entry of ``seeks`` (what ``script`` returned, JSON-converted).
        """
        file = Path(page_source).resolve()
        n = count_commands(file.read_text(encoding="utf-8"))
        return self._render(file.as_uri(), n, list(seeks), plain, (), read=script)

    def render_url(
        self,
        url: str,
        n_commands: int,
        *,
        plain: bool = True,
        hide: Sequence[str] = (),
        out: str | os.PathLike | None = None,
    ) -> np.ndarray:
        """Screenshot a live meshcat page (e.g. ``LiveView.url``) once it has ``n_commands``.

        The server replays its scene tree to a new page, one websocket message per command, the
        same commands its ``static_html()`` holds: pass ``count_commands(view.static_html())``.
        The page needs its websocket, so the context is put online for this page only.
        """
        self._context.set_offline(False)
        try:
            (image,) = self._render(url, int(n_commands), [None], plain, hide)
        finally:
            self._context.set_offline(self.offline)
        if out is not None:
            save_png(image, out)
        return image

    def _render(
        self,
        url: str,
        n_commands: int,
        seeks: list,
        plain: bool,
        hide: Sequence[str],
        remove: Path | None = None,
        read: str | None = None,
        layers: list[list[str]] | None = None,
    ) -> list:
        self.requests, self.errors = [], []
        page = self._context.new_page()
        page.on("request", lambda r: self.requests.append(r.url))
        page.on("pageerror", lambda e: self.errors.append(str(e)))
        images = []
        try:
            try:
                page.goto(url, wait_until="load")
            finally:
                if remove is not None:
                    remove.unlink(missing_ok=True)
            try:
                page.wait_for_function(f"window.__wbc_handled >= {n_commands}", timeout=self.timeout_ms)
            except Exception as exc:
                done = page.evaluate("window.__wbc_handled")
                raise RuntimeError(
                    f"meshcat page applied {done} of {n_commands} commands; page errors: {self.errors}"
                ) from exc
            page.evaluate(_PREPARE_JS, [bool(plain), [str(h) for h in hide]])
            for seek in seeks:
                if seek is not None:
                    page.evaluate(_SEEK_JS, None if seek == "end" else float(seek))
                if layers is not None:
                    for hidden in layers:
                        page.evaluate(_LAYER_JS, hidden)
                        page.evaluate(_SETTLE_JS)
                        images.append(_decode_png(page.screenshot(type="png")))
                    continue
                page.evaluate(_SETTLE_JS)
                if read is not None:
                    images.append(page.evaluate(read))
                else:
                    images.append(_decode_png(page.screenshot(type="png")))
        finally:
            page.close()
        return images

    def close(self) -> None:
        """Close the browser (Playwright removes its profile directory)."""
        context, self._context = getattr(self, "_context", None), None  # type: ignore[assignment]
        if context is not None:
            try:
                context.close()
            finally:
                self._pw.stop()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ------------------------------------------------------------------------- scenes
def configuration_html(
    q,
    model=None,
    collision_model=None,
    visual_model=None,
    *,
    camera: Camera = DEFAULT_CAMERA,
    plain: bool = True,
    target=None,
    goal_est=None,
    reference=None,
    tool=None,
) -> str:
    """The ``static_html()`` page of the robot at ``q``, with optional overlays.

    Parameters
    ----------
    q : array, shape (nq,)
    model, collision_model, visual_model : pinocchio models, optional
        The UR5 when none is given.
    camera : Camera
    plain : bool
        White background, no grid, no axes.
    target, goal_est : array, shape (3,), optional
        Target sphere and goal-estimate sphere.
    reference, tool : array, shape (n, 3), optional
        DMP reference path and executed tool path.

    Built without a server (:mod:`wbc_dmp.viz._offline`).
    """
    model, collision_model, visual_model = resolve_models(model, collision_model, visual_model)
    vis = offline_visualizer()
    if plain:
        apply_plain_style(vis)
    apply_camera(vis, camera)
    viz = add_robot(vis, model, collision_model, visual_model)
    viz.display(np.asarray(q, dtype=float))
    if any(x is not None for x in (target, goal_est, reference, tool)):
        add_markers(vis)
        place(vis, TARGET_NODE, target)
        place(vis, GOAL_NODE, goal_est)
        for node, pts, colour in ((REFERENCE_NODE, reference, COLORS["reference"]), (TOOL_NODE, tool, COLORS["tool"])):
            if pts is not None and len(pts) >= 2:
                vis[node].set_object(polyline(pts, colour))
    return vis.static_html()


def render_configuration(
    q,
    model=None,
    collision_model=None,
    visual_model=None,
    *,
    renderer: Renderer | None = None,
    camera: Camera = DEFAULT_CAMERA,
    out: str | os.PathLike | None = None,
    **overlays,
) -> np.ndarray:
    """Screenshot of the robot at ``q`` (white background, fixed camera).

    ``overlays`` are passed to :func:`configuration_html`. Without a ``renderer`` a browser is
    launched and closed for this one image.

    Returns
    -------
    image : ndarray, shape (height, width, 3), uint8
    """
    html = configuration_html(q, model, collision_model, visual_model, camera=camera, plain=True, **overlays)
    if renderer is not None:
        return renderer.render_html(html, out=out)
    with Renderer() as r:
        return r.render_html(html, out=out)


def render_replay_frames(
    replay, frames: Sequence[int], *, renderer: Renderer | None = None, plain: bool = True, hide: Sequence[str] = ()
) -> list[np.ndarray]:
    """Screenshots of a replay written by :func:`~wbc_dmp.viz.replay.write_replay_html`.

    Parameters
    ----------
    replay : Replay
    frames : sequence of int
        Frame numbers (negative counts from the end; ``-1`` is the last frame).
    renderer : Renderer, optional
        Without one, a browser is launched and closed for these images.
    plain, hide
        As in :meth:`Renderer.render_html` (``hide=["meshcat/overlay"]`` leaves the robot alone).

    Returns
    -------
    images : list of ndarray, shape (height, width, 3), uint8
    """
    last = replay.n_frames - 1
    seeks = ["end" if range(replay.n_frames)[k] == last else replay.frame_time(k) for k in frames]
    if renderer is not None:
        return renderer.render_frames(Path(replay.path), seeks, plain=plain, hide=hide)
    with Renderer() as r:
        return r.render_frames(Path(replay.path), seeks, plain=plain, hide=hide)


# ------------------------------------------------------------------------- pixels
@dataclass(frozen=True)
class BBox:
    """Inclusive pixel bounds of a mask: rows ``top..bottom``, columns ``left..right``."""

    top: int
    bottom: int
    left: int
    right: int

    def touches_edge(self, shape: tuple[int, ...], margin: int = 1) -> bool:
        """Whether the box comes within ``margin`` pixels of the image border."""
        h, w = shape[:2]
        return self.top < margin or self.left < margin or self.bottom > h - 1 - margin or self.right > w - 1 - margin


@dataclass(frozen=True)
class ImageDiff:
    """Pixels whose largest channel difference exceeds ``tol``."""

    n_different: int
    fraction: float
    max_abs: int
    tol: int


def foreground_mask(image: np.ndarray, background=(255, 255, 255), tol: int = 16) -> np.ndarray:
    """Pixels that differ from ``background`` by more than ``tol`` in some channel.

    Parameters
    ----------
    image : array, shape (H, W, 3) or (H, W, 4), uint8
    Returns
    -------
    mask : array, shape (H, W), bool
    """
    img = np.asarray(image)[..., :3].astype(np.int16)
    bg = np.asarray(background, dtype=np.int16).reshape(1, 1, 3)
    return np.abs(img - bg).max(axis=-1) > tol


def colour_mask(image: np.ndarray, colour: int, tol: int = 60) -> np.ndarray:
    """Pixels within ``tol`` (largest channel difference) of ``0xRRGGBB`` ``colour``."""
    rgb = ((colour >> 16) & 255, (colour >> 8) & 255, colour & 255)
    return ~foreground_mask(image, rgb, tol)


def pixel_count(mask: np.ndarray) -> int:
    """Number of ``True`` pixels."""
    return int(np.count_nonzero(mask))


def bounding_box(mask: np.ndarray) -> BBox | None:
    """Inclusive bounding box of the ``True`` pixels, ``None`` for an empty mask."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return None
    return BBox(int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1]))


def image_difference(a: np.ndarray, b: np.ndarray, tol: int = 0) -> ImageDiff:
    """Compare two images of equal shape pixel by pixel."""
    a = np.asarray(a)[..., :3].astype(np.int16)
    b = np.asarray(b)[..., :3].astype(np.int16)
    if a.shape != b.shape:
        raise ValueError(f"shapes differ: {a.shape} vs {b.shape}")
    d = np.abs(a - b).max(axis=-1)
    n = int(np.count_nonzero(d > tol))
    return ImageDiff(n, n / d.size, int(d.max(initial=0)), int(tol))


def save_png(image: np.ndarray, path: str | os.PathLike) -> Path:
    """Write an (H, W, 3) uint8 image as PNG, creating parent folders."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(path)
    return path


def load_png(path: str | os.PathLike) -> np.ndarray:
    """Read a PNG as an (H, W, 3) uint8 array."""
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def _decode_png(png: bytes) -> np.ndarray:
    import io

    from PIL import Image

    with Image.open(io.BytesIO(png)) as im:
        return np.asarray(im.convert("RGB")).copy()
