"""wbc_dmp.viz in a real headless Chromium (Debian's /usr/bin/chromium through Playwright).

Every check that fails saves its screenshots under ``test-artifacts/viz/`` and names them in the
assertion message. ``WBC_VIZ_KEEP=1`` saves every screenshot there, passing or not.

Tolerances (all measured on 640x480 SwiftShader renders, white background):
* foreground: a pixel differing from white by more than 16 levels in some channel;
* "the same image": at most 0.01 % of the pixels (30) differ by more than 8 levels. Measured:
  two loads of one configuration are bit-identical; a replay frame and a render of the same
  configuration differ by at most 1 pixel, by 1 level.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from wbc_dmp.viz import (
    COLORS,
    Camera,
    LiveView,
    Renderer,
    bounding_box,
    chromium_available,
    colour_mask,
    configuration_html,
    count_commands,
    foreground_mask,
    image_difference,
    load_ur5_models,
    pixel_count,
    render_replay_frames,
    running_servers,
    save_png,
    write_replay_html,
)

if os.environ.get("WBC_DMP_REQUIRE_BROWSER") == "1" and not chromium_available():
    raise RuntimeError(
        "WBC_DMP_REQUIRE_BROWSER=1 (as in .ci/run) but /usr/bin/chromium is missing: apt-get install -y chromium"
    )

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not chromium_available(),
        reason="no executable /usr/bin/chromium (Debian package 'chromium'); "
        "the browser tests render with it through Playwright",
    ),
]

ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts" / "viz"
KEEP = os.environ.get("WBC_VIZ_KEEP") == "1"

RAISED = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])  # upper arm and forearm up
FOLDED = np.array([0.0, -0.3, 2.6, -2.3, -np.pi / 2, 0.0])  # forearm folded back, low
MIN_FOREGROUND = 1500  # pixels; the UR5 covers about 4000-5000 with the default camera
EDGE_MARGIN = 3  # pixels between the robot's bounding box and the image border
SAME_TOL = 8  # levels
SAME_FRACTION = 1e-4  # of the pixels


# ---------------------------------------------------------------------------- helpers
def _name(request) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", request.node.name)


def _diff_image(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=-1)
    out = np.full(a.shape, 255, np.uint8)
    out[d > 0] = (255, 160, 0)
    out[d > SAME_TOL] = (220, 0, 0)
    return out


def check(request, ok: bool, message: str, **images: np.ndarray) -> None:
    """Assert ``ok``; on failure save ``images`` and name them in the message."""
    if ok and not KEEP:
        return
    paths = [save_png(img, ARTIFACTS / f"{_name(request)}-{key}.png") for key, img in images.items()]
    if not ok:
        pytest.fail(f"{message}\nscreenshots: " + ", ".join(str(p) for p in paths), pytrace=False)


def assert_same(request, a, b, what: str, **more) -> None:
    diff = image_difference(a, b, tol=SAME_TOL)
    check(
        request,
        diff.fraction <= SAME_FRACTION,
        f"{what}: {diff.n_different} pixels ({100 * diff.fraction:.3f} %) differ by more than "
        f"{SAME_TOL} levels (max {diff.max_abs}); allowed {100 * SAME_FRACTION:.3f} %",
        first=a,
        second=b,
        diff=_diff_image(a, b),
        **more,
    )


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def ur5():
    return load_ur5_models()


@pytest.fixture(scope="module")
def renderer():
    with Renderer() as r:
        yield r


@pytest.fixture(scope="module")
def shots(renderer, ur5):
    """Renders of named configurations, each made once per module."""
    cache: dict[str, np.ndarray] = {}

    def shot(name: str, q) -> np.ndarray:
        if name not in cache:
            cache[name] = renderer.render_html(configuration_html(q, *ur5))
        return cache[name]

    return shot


@pytest.fixture(scope="module")
def replay(tmp_path_factory, ur5):
    """A logged run from RAISED to FOLDED at 1 kHz, with a moving target and its estimate."""
    import pinocchio as pin

    model = ur5[0]
    data = model.createData()
    tool_id = model.getFrameId("tool0")
    t = np.arange(0.0, 1.5 + 1e-9, 0.001)
    s = 0.5 - 0.5 * np.cos(np.pi * t / t[-1])
    q = RAISED + (FOLDED - RAISED) * s[:, None]
    tool = np.empty((t.size, 3))
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        tool[k] = data.oMf[tool_id].translation
    reference = tool + np.outer(np.sin(np.pi * t / t[-1]), [0.0, 0.06, 0.06])
    target = np.c_[0.45 + 0.05 * t, -0.45 + 0 * t, 0.55 - 0.05 * t]
    goal_est = target + np.outer(np.exp(-2 * t), [-0.15, 0.0, 0.15]) + [0.0, 0.0, 0.08]
    rep = write_replay_html(  # the renders of configurations use the default camera; so does this replay
        tmp_path_factory.mktemp("replay") / "replay.html", *ur5, t, q, target, goal_est, reference, tool, fps=30,
        camera=Camera(),
    )  # fmt: skip
    return rep, q


# ---------------------------------------------------------------------------- tests
@pytest.mark.parametrize("name", ["raised", "folded"])
def test_robot_visible_and_not_clipped(request, shots, name):
    img = shots(name, {"raised": RAISED, "folded": FOLDED}[name])
    mask = foreground_mask(img)
    n, box = pixel_count(mask), bounding_box(mask)
    check(request, n >= MIN_FOREGROUND, f"{name}: {n} foreground pixels < {MIN_FOREGROUND}", image=img)
    check(
        request,
        box is not None and not box.touches_edge(img.shape, EDGE_MARGIN),
        f"{name}: robot bounding box {box} within {EDGE_MARGIN} px of the border {img.shape[1]}x{img.shape[0]}",
        image=img,
    )


def test_configurations_differ_and_raised_is_higher(request, shots):
    raised, folded = shots("raised", RAISED), shots("folded", FOLDED)
    m_r, m_f = foreground_mask(raised), foreground_mask(folded)
    xor, union = pixel_count(m_r ^ m_f), pixel_count(m_r | m_f)
    check(
        request,
        xor >= 0.3 * union,
        f"silhouettes too alike: {xor} of {union} pixels differ",
        raised=raised,
        folded=folded,
    )
    top_r, top_f = bounding_box(m_r).top, bounding_box(m_f).top
    check(
        request,
        top_r + 50 <= top_f,
        f"raised arm's top row {top_r} is not at least 50 px above the folded arm's {top_f}",
        raised=raised,
        folded=folded,
    )


def test_same_configuration_renders_identically(request, renderer, shots, ur5):
    first = shots("raised", RAISED)
    again = renderer.render_html(configuration_html(RAISED, *ur5))  # a new page, new scene
    assert_same(request, first, again, "two renders of one configuration")


def test_replay_first_and_last_frames_match_the_logged_configurations(request, renderer, shots, replay):
    rep, q = replay
    assert running_servers() == []  # the replay needs no server...
    first, middle, last = render_replay_frames(
        rep, [0, rep.n_frames // 2, -1], renderer=renderer, hide=["meshcat/overlay"]
    )
    schemes = {u.split(":", 1)[0] for u in renderer.requests}
    check(
        request,
        schemes <= {"file", "data"},  # ...and no network (the context is offline)
        f"replay page requested {sorted(set(renderer.requests))}",
        first=first,
    )
    assert np.array_equal(q[rep.frame_index[0]], q[0]) and np.array_equal(q[rep.frame_index[-1]], q[-1])
    assert_same(request, first, shots("raised", q[0]), "replay frame 0 vs render of q[0]")
    assert_same(request, last, shots("folded", q[-1]), "replay last frame vs render of q[-1]")
    # and it does move in between
    for end, label in ((first, "first"), (last, "last")):
        d = image_difference(middle, end, tol=SAME_TOL)
        check(request, d.n_different > 500, f"middle frame looks like the {label} frame", middle=middle, **{label: end})


def test_camera_looks_at_its_target_with_its_fov(request, renderer, ur5):
    """A sphere at the camera target lands on the image centre; one 0.3 m above it (along the
    image's up) lands where the vertical field of view puts it."""
    cam = Camera(target=(0.5, -0.5, 0.5), eye=(2.3, -2.9, 1.5), fov=40.0)
    f = np.subtract(cam.target, cam.eye)
    dist = np.linalg.norm(f)
    f /= dist
    up = np.array([0.0, 0.0, 1.0]) - f[2] * f
    up /= np.linalg.norm(up)
    above = np.asarray(cam.target) + 0.3 * up
    img = renderer.render_html(configuration_html(FOLDED, *ur5, camera=cam, target=cam.target, goal_est=above))
    h, w = img.shape[:2]
    centre = np.argwhere(colour_mask(img, COLORS["target"], 60)).mean(axis=0)
    expected_row = (h - 1) / 2 - (h / 2) * 0.3 / (dist * np.tan(np.deg2rad(cam.fov) / 2))
    high = np.argwhere(colour_mask(img, COLORS["goal_estimate"], 60)).mean(axis=0)
    ok = np.allclose(centre, [(h - 1) / 2, (w - 1) / 2], atol=3.0) and np.allclose(
        high, [expected_row, (w - 1) / 2], atol=3.0
    )
    check(
        request,
        ok,
        f"target sphere at {centre} (want the centre {[(h - 1) / 2, (w - 1) / 2]}),"
        f" raised sphere at {high} (want row {expected_row:.1f})",
        image=img,
    )


def _count(img, colour) -> int:
    return pixel_count(colour_mask(img, colour, tol=60))


def test_replay_overlays_follow_the_animation(request, renderer, replay):
    rep, _ = replay
    first, last = renderer.render_frames(rep.path, [0.0, "end"])
    red, green = COLORS["target"], COLORS["goal_estimate"]
    blue, orange = COLORS["reference"], COLORS["tool"]
    counts = {
        k: (_count(first, c), _count(last, c))
        for k, c in (("target", red), ("goal", green), ("reference", blue), ("tool", orange))
    }
    ok = (
        min(counts["target"]) >= 40
        and min(counts["goal"]) >= 20  # spheres in both frames
        and counts["tool"][0] == 0
        and counts["reference"][0] == 0  # paths not yet drawn...
        and counts["tool"][1] >= 50
        and counts["reference"][1] >= 50
    )  # ...drawn at the end
    check(request, ok, f"overlay pixels (first frame, last frame): {counts}", first=first, last=last)
    # the target moved: its centroid differs between the two frames
    c0 = np.argwhere(colour_mask(first, red, 60)).mean(axis=0)
    c1 = np.argwhere(colour_mask(last, red, 60)).mean(axis=0)
    check(request, np.linalg.norm(c1 - c0) >= 3, f"target centroid {c0} -> {c1} did not move", first=first, last=last)


def test_live_view_page_shows_the_scene(request, renderer, ur5):
    import pinocchio as pin

    model = ur5[0]
    data = model.createData()
    tool_id = model.getFrameId("tool0")
    with LiveView(*ur5, plain=True, print_url=False) as view:
        for t in np.arange(0.0, 1.0, 0.002):
            q = RAISED + (FOLDED - RAISED) * t
            pin.framesForwardKinematics(model, data, q)
            p = data.oMf[tool_id].translation
            view.display(q, [0.45, -0.45, 0.55], [0.4, -0.45, 0.65], p + [0, 0.05, 0.05], p, t=t)
        view.display(q, [0.45, -0.45, 0.55], [0.4, -0.45, 0.65], p + [0, 0.05, 0.05], p, force=True)
        html = view.static_html()
        live = renderer.render_url(view.url, count_commands(html))
        assert all(
            u.startswith("http://127.0.0.1:") or u.startswith(("data:", "ws://127.0.0.1:")) for u in renderer.requests
        ), renderer.requests
    static = renderer.render_html(html)
    assert_same(request, live, static, "live page vs its static_html()")
    mask = foreground_mask(live)
    check(request, pixel_count(mask) >= MIN_FOREGROUND, "live page: robot not visible", live=live)
    counts = {k: _count(live, COLORS[k]) for k in ("target", "goal_estimate", "reference", "tool")}
    check(request, min(counts.values()) >= 10, f"live page overlay pixels {counts}", live=live)
