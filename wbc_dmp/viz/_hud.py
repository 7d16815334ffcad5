"""The replay page's heads-up display: a title, a legend of the spheres and paths, a time readout.

Plain HTML over meshcat's canvas (class ``wbc-hud``, ``pointer-events: none`` so the view stays
draggable). The readout is ``t0`` plus the animation's time, read each animation frame from meshcat's
own animator (``viewer.animator.actions[i].time``: the longest clip, the robot's, carries the run's
time; see ``Animator`` in ``meshcat/viewer/dist/main.js``), so it follows play, pause and the scrubber.
The screenshot helpers hide the HUD on ``plain`` pages (they count pixels against white).
"""

from __future__ import annotations

import html
import json

from ._scene import COLORS

__all__ = ["HUD_CLASS", "LEGEND", "hud_html", "inject_hud"]

HUD_CLASS = "wbc-hud"

#: legend entry per series: (what is drawn, its text)
LEGEND = {
    "target": ("sphere", COLORS["target"], "target (its true position)"),
    "goal_est": ("sphere", COLORS["goal_estimate"], "goal the DMP uses (estimate, eq. 22)"),
    "reference": ("line", COLORS["reference"], "DMP reference path x_r"),
    "tool": ("line", COLORS["tool"], "executed tool path (tool0)"),
    "frames": ("triad", None, "tool frame (x red, y green, z blue); small: DMP orientation"),
}

_STYLE = """
<style>
.wbc-hud { position: absolute; z-index: 10; pointer-events: none; font: 14px/1.35 system-ui, sans-serif;
  color: #111; background: rgba(255, 255, 255, 0.82); border-radius: 4px; padding: 6px 10px; }
#wbc-title { top: 8px; left: 8px; font-size: 17px; font-weight: 600; }
#wbc-time { top: 44px; left: 8px; font-variant-numeric: tabular-nums; }
#wbc-legend { bottom: 8px; left: 8px; }
#wbc-legend .row { display: flex; align-items: center; gap: 8px; }
#wbc-legend .sphere { width: 12px; height: 12px; border-radius: 50%; display: inline-block; }
#wbc-legend .line { width: 22px; height: 3px; display: inline-block; }
#wbc-legend .triad { width: 22px; height: 12px; display: inline-block;
  background: linear-gradient(90deg, #e00 0 33%, #0b0 33% 66%, #00e 66%); }
</style>
"""

_SCRIPT = """
<script>
(() => {
  const cfg = %s;
  const el = document.getElementById('wbc-time');
  const fmt = (x) => x.toFixed(2).padStart(6, '\\u2007');
  function update() {
    let t = 0;
    if (typeof viewer !== 'undefined' && viewer.animator) {
      for (const a of viewer.animator.actions) { t = Math.max(t, a.time); }
    }
    let text = 't = ' + fmt(cfg.t0 + t) + ' s of ' + cfg.t_end.toFixed(2) + ' s';
    if (cfg.deadline) {
      const k = Math.min(cfg.deadline.length - 1, Math.max(0, Math.round(t * cfg.fps)));
      const d = cfg.deadline[k];
      text += (d === null) ? '' : '   \\u00a0deadline T\\u0302 = ' + d.toFixed(2) + ' s';
    }
    if (el.textContent !== text) { el.textContent = text; }
    requestAnimationFrame(update);
  }
  requestAnimationFrame(update);
})();
</script>
"""


def _hex(colour: int) -> str:
    return f"#{colour:06x}"


def hud_html(
    title: str, shown: list[str], t0: float, t_end: float, fps: float, deadline: list[float | None] | None = None
) -> str:
    """The HUD's HTML: ``title``, a legend of the ``shown`` series (keys of :data:`LEGEND`), a readout of
    the run's time from ``t0`` to ``t_end`` (s) and, given one value per frame, the deadline (s)."""
    rows = []
    for key in shown:
        kind, colour, text = LEGEND[key]
        style = "" if colour is None else f' style="background: {_hex(colour)}"'
        rows.append(f'<div class="row"><span class="{kind}"{style}></span>{html.escape(text)}</div>')
    cfg = dict(t0=float(t0), t_end=float(t_end), fps=float(fps), deadline=deadline)
    return (
        _STYLE
        + f'<div id="wbc-title" class="{HUD_CLASS}">{html.escape(title)}</div>\n'
        + f'<div id="wbc-time" class="{HUD_CLASS}">t = {t0:.2f} s of {t_end:.2f} s</div>\n'
        + f'<div id="wbc-legend" class="{HUD_CLASS}">{"".join(rows)}</div>\n'
        + _SCRIPT % json.dumps(cfg, allow_nan=False)
    )


def inject_hud(page: str, hud: str, title: str) -> str:
    """``page`` (meshcat's ``static_html()``) with ``hud`` before its last ``</body>`` and ``title`` as its
    document title."""
    i = page.rfind("</body>")
    if i < 0:
        raise ValueError("the meshcat page has no </body>")
    page = page[:i] + hud + page[i:]
    return page.replace("<title>MeshCat</title>", f"<title>{html.escape(title)}</title>", 1)
