"""Issue 26.6: the offline replay of a real closed-loop run (``wbc-dmp run stress --html FILE``) looks
right in a real headless Chromium at 1280x800 (Debian's /usr/bin/chromium through Playwright):

* the floor grid is drawn under the robot, not as a band across the top of the frame;
* the camera frames the arm: it is at least 40 % of the frame height, and neither it nor its paths
  touch the border, at the start, midway and at the end;
* the page has a title, a legend of the spheres and paths, and a time readout that follows the animation.

Masks come from real screenshots of the same frame with parts of the scene hidden (the difference
of two renders is what the hidden part drew), so no colour of the arm or the grid is assumed.
A failing check saves its screenshots under ``test-artifacts/viz/``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wbc_dmp.viz import Renderer, bounding_box, chromium_available, pixel_count, save_png

pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.skipif(not chromium_available(), reason="no executable /usr/bin/chromium (Debian package 'chromium')"),
]

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts" / "viz"
SIZE = (1280, 800)
DIFF = 12  # levels: a pixel the hidden part drew differs by more than this in some channel


@pytest.fixture(scope="module")
def stress_html(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay") / "stress.html"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    p = subprocess.run(
        [sys.executable, "-m", "wbc_dmp.cli", "run", "stress", "--html", str(out)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    return out


@pytest.fixture(scope="module")
def renderer():
    with Renderer(size=SIZE) as r:
        yield r


#: scene paths hidden in each layer shot; differences of two layers are masks
LAYERS = {
    "grid": ["meshcat", "Axes"],  # the floor grid (and the background)
    "robot": ["meshcat/overlay", "Axes", "Grid"],  # the robot alone
    "scene": ["Axes", "Grid"],  # the robot, its spheres and paths
    "none": ["meshcat", "Axes", "Grid"],  # the background alone
}
SEEKS = [0.0, 10.0, "end"]


@pytest.fixture(scope="module")
def layers(renderer, stress_html):
    """``layers[seek][name]``: a screenshot of the replay at each of SEEKS with LAYERS[name] hidden (one page load)."""
    shots = renderer.render_layers(stress_html, SEEKS, list(LAYERS.values()))
    return {seek: dict(zip(LAYERS, row, strict=True)) for seek, row in zip(SEEKS, shots, strict=True)}


def _mask(shots, name) -> np.ndarray:
    """What LAYERS[name] showed over the background alone, shape (H, W) bool."""
    return np.abs(shots[name].astype(np.int16) - shots["none"].astype(np.int16)).max(axis=-1) > DIFF


def _fail(name, message, **images):
    paths = [save_png(img, ARTIFACTS / f"replay_look-{name}-{k}.png") for k, img in images.items()]
    pytest.fail(f"{message}\nscreenshots: " + ", ".join(map(str, paths)), pytrace=False)


def test_the_floor_grid_is_under_the_robot(layers):
    shots = layers[10.0]
    grid, robot, shot = _mask(shots, "grid"), _mask(shots, "robot"), shots["scene"]
    rb = bounding_box(robot)
    assert rb is not None and pixel_count(grid) > 2000, (pixel_count(grid), rb)
    h = SIZE[1]
    rows = np.nonzero(grid.any(axis=1))[0]
    # a floor seen from above: it reaches the bottom of the frame, every 100-row band of the lower half
    # holds some of it, and it passes just under the robot's base (the bug drew it in rows 19..169 only)
    bands = [int(grid[r : r + 100].sum()) for r in range(h // 2, h, 100)]
    band = int(grid[rb.bottom + 1 : rb.bottom + 81, rb.left : rb.right + 1].sum())  # just under the base
    ok = min(bands) >= 200 and band >= 30 and rows.max() >= 0.95 * h
    if not ok:
        _fail(
            "grid",
            f"grid rows {rows.min()}..{rows.max()}, pixels per 100-row band of the lower half {bands}, "
            f"{band} in the 80 rows under the robot's base (lowest row {rb.bottom})",
            shot=shot,
            grid=np.where(grid[..., None], 0, 255).astype(np.uint8).repeat(3, axis=2),
        )


@pytest.mark.parametrize("seek", SEEKS)
def test_the_camera_frames_the_arm_and_its_paths(layers, seek):
    shots = layers[seek]
    robot, scene, shot = _mask(shots, "robot"), _mask(shots, "scene"), shots["scene"]
    rb, sb = bounding_box(robot), bounding_box(scene)
    assert rb is not None and sb is not None
    height = (rb.bottom - rb.top + 1) / SIZE[1]
    if not (height >= 0.40 and not sb.touches_edge(robot.shape, 3)):
        _fail(f"frame-{seek}", f"at {seek}: arm {100 * height:.0f} % of the frame height (>= 40 %), scene box {sb}",
              shot=shot)  # fmt: skip


def test_the_page_has_a_title_a_legend_and_a_time_readout(renderer, stress_html):
    read = """() => {
      const box = (id) => { const r = document.getElementById(id).getBoundingClientRect();
        return [r.left, r.top, r.right, r.bottom, getComputedStyle(document.getElementById(id)).display]; };
      return {doc: document.title, title: document.getElementById('wbc-title').textContent,
              legend: Array.from(document.querySelectorAll('#wbc-legend .row')).map(e => e.textContent),
              time: document.getElementById('wbc-time').textContent,
              boxes: [box('wbc-title'), box('wbc-legend'), box('wbc-time')]};
    }"""
    first, mid, last = renderer.read_frames(stress_html, [0.0, 7.5, "end"], read)
    assert first["doc"] == first["title"] and first["title"].startswith("wbc-dmp replay") and "20.0 s" in first["title"]
    legend = " | ".join(first["legend"])
    for what in ("target", "goal the DMP uses", "DMP reference path", "executed tool path", "tool frame"):
        assert what in legend, legend
    for b in first["boxes"]:  # on screen
        assert b[4] != "none" and 0 <= b[0] < b[2] <= SIZE[0] and 0 <= b[1] < b[3] <= SIZE[1], b
    assert first["time"].startswith("t =") and "0.00 s of 20.00 s" in first["time"], first["time"]
    assert "7.50 s of 20.00 s" in mid["time"], mid["time"]
    assert "20.00 s of 20.00 s" in last["time"], last["time"]
    # and the deadline of that instant: the stress run's T_hat is cut at t = 15 s
    dl = [x["time"].split("deadline")[-1] for x in (first, mid, last)]
    assert all("deadline" in x["time"] for x in (first, mid, last)) and dl[0] == dl[1] != dl[2], dl
    # the plain renders the pixel checks use hide it
    (plain,) = renderer.read_frames(
        stress_html, [0.0], "() => getComputedStyle(document.getElementById('wbc-title')).display", plain=True
    )
    assert plain == "none"
