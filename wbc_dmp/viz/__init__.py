"""Visualisation of the UR5 runs: live meshcat view, offline HTML replay, headless screenshots.

Public API
----------
MeshcatServer
    A meshcat server process bound to 127.0.0.1 only, ended by PID (context manager; atexit
    and SIGTERM/SIGHUP clean-up). ``stop_all_servers``, ``running_servers``.
LiveView, RateLimiter
    Live view: robot, target, goal estimate, DMP reference path, executed tool path.
write_replay_html, Replay, subsample_indices
    Self-contained offline HTML replay (``meshcat.animation`` + ``static_html``).
Renderer, render_configuration, render_replay_frames, configuration_html, count_commands
    Deterministic screenshots in headless Chromium (Playwright, ``/usr/bin/chromium``).
foreground_mask, colour_mask, pixel_count, bounding_box, image_difference, save_png, load_png
    Pixel helpers on (H, W, 3) uint8 images.
Camera, DEFAULT_CAMERA, COLORS, load_ur5_models
    The fixed camera, overlay colours, and the UR5 geometry loader used when no model is given
    (pinocchio model, collision and visual models; :func:`wbc_dmp.robot.load_ur5` is the controlled Robot).
replay_from_log, live_run_callback
    A closed-loop RunLog to an offline replay, or streamed live (``wbc-dmp run --view``).

The robot is given as pinocchio ``model``, ``collision_model``, ``visual_model``; with none of
them, the UR5 of ``example_robot_data`` is loaded (once per process).
"""

from ._scene import COLORS, DEFAULT_CAMERA, Camera, load_ur5_models
from .render import (
    BBox,
    ImageDiff,
    Renderer,
    bounding_box,
    chromium_available,
    colour_mask,
    configuration_html,
    count_commands,
    foreground_mask,
    image_difference,
    load_png,
    pixel_count,
    render_configuration,
    render_replay_frames,
    save_png,
)
from .replay import Replay, subsample_indices, write_replay_html
from .runlog import live_run_callback, replay_from_log
from .server import MeshcatServer, running_servers, stop_all_servers
from .viewer import LiveView, RateLimiter

__all__ = [
    "MeshcatServer",
    "running_servers",
    "stop_all_servers",
    "LiveView",
    "RateLimiter",
    "write_replay_html",
    "Replay",
    "subsample_indices",
    "Renderer",
    "render_configuration",
    "render_replay_frames",
    "configuration_html",
    "count_commands",
    "chromium_available",
    "foreground_mask",
    "colour_mask",
    "pixel_count",
    "bounding_box",
    "image_difference",
    "BBox",
    "ImageDiff",
    "save_png",
    "load_png",
    "Camera",
    "DEFAULT_CAMERA",
    "COLORS",
    "load_ur5_models",
    "replay_from_log",
    "live_run_callback",
]
