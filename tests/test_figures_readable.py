"""Issue 26.7: figures a reader can read. Axis names with units, legends that explain every line and
marker, titles inside the figure, phase curves through their own crossover markers, headroom above bars.
Each check reads the drawn matplotlib objects (after a draw, so extents are the rendered ones)."""

from __future__ import annotations

import numpy as np
import pytest

from wbc_dmp.sim.experiments import experiments


def _traces(names):
    t = np.linspace(0.0, 40.0, 400)
    p = np.c_[0.3 + 0.3 * t / 40, 0.1 * np.sin(t / 5), 0.3 - 0.2 * t / 40]
    tr = dict(t=t, ref_x=p, tool=p + 0.002, target=p[::-1] + 0.01, goal_used=p, s=1 - t / 40, deadline=0 * t + 30)
    return {n: tr for n in names}


def _legend_texts(fig) -> set[str]:
    legends = list(fig.legends) + [a.get_legend() for a in fig.axes if a.get_legend() is not None]
    return {t.get_text() for lg in legends for t in lg.get_texts()}


def _inside(fig, artist) -> bool:
    fig.canvas.draw()
    box, frame = artist.get_window_extent(), fig.bbox
    return (
        box.x0 >= frame.x0 - 0.5 and box.x1 <= frame.x1 + 0.5 and box.y0 >= frame.y0 - 0.5 and box.y1 <= frame.y1 + 0.5
    )


def test_fig9_paths_has_axis_names_with_units_and_one_legend_for_every_line_and_marker():
    from wbc_dmp.studies._experiments_figures import STAR_LABEL, paths_figure

    names = list(experiments())
    fig = paths_figure(_traces(names), names)
    axes = fig.axes
    assert len(axes) == len(names)
    for a in axes:
        assert (a.get_xlabel(), a.get_ylabel(), a.get_zlabel()) == ("x (m)", "y (m)", "z (m)")
    legend = _legend_texts(fig)
    assert STAR_LABEL in legend and len(fig.legends) == 1  # one shared legend
    drawn = {ln.get_label() for a in axes for ln in a.get_lines() if not ln.get_label().startswith("_")}
    assert drawn <= legend, drawn - legend  # every labelled line and marker of every panel is explained
    assert any(ln.get_marker() == "*" and ln.get_label() == STAR_LABEL for a in axes for ln in a.get_lines())
    fig.canvas.draw()
    for a in axes:  # the z label is drawn inside the figure
        assert _inside(fig, a.zaxis.label), a.get_title()


def test_fig8_titles_are_inside_the_figure():
    from wbc_dmp.studies._experiments_figures import deadlines_figure

    exps = experiments()
    names = list(exps)
    fig = deadlines_figure(_traces(names), names, exps)
    for a, n in zip(fig.axes, names, strict=True):
        title = a.title
        assert title.get_text().replace("\n", " ") == f"{n}: {exps[n].description}"
        assert _inside(fig, title), (n, title.get_window_extent(), fig.bbox)
        assert a.get_xlabel() == "t (s)" and a.get_ylabel() == "T_hat (s)"


def test_fig4_trajectories_has_axis_labels_and_explains_its_lines():
    from wbc_dmp.sim.scenarios import paper_scenarios
    from wbc_dmp.studies.scenarios import FIG4_AXES, phase_and_path_figures

    fig3, fig4 = phase_and_path_figures(paper_scenarios())
    assert len(fig4.axes) == 4
    for a in fig4.axes:
        assert (a.get_xlabel(), a.get_ylabel()) == FIG4_AXES
        texts = {t.get_text() for t in a.get_legend().get_texts()}
        assert {"ideal profile (dashed)", "moving target", "target at the desired time"} <= texts
        assert sum(t.startswith(("exponential", "polynomial")) for t in texts) == 2
    assert all(a.get_xlabel() == "t (s)" for a in fig3.axes) and fig3.axes[0].get_ylabel() == "phase s"


def test_bode_phase_curves_pass_through_their_crossover_markers():
    from wbc_dmp.analysis.figures import plot_bode_nyquist, unwrapped_phase_deg
    from wbc_dmp.analysis.loop import analyse_loop
    from wbc_dmp.studies.loop import RATES, gains_for

    loops = {f"{r:g} Hz": analyse_loop(gains_for(r), dt=1.0 / r, delay_steps=1) for r in RATES}
    fig = plot_bode_nyquist(loops)
    ax_p = fig.axes[1]
    assert ax_p.get_ylabel().startswith("phase")
    curves = [ln for ln in ax_p.get_lines() if len(ln.get_xdata()) > 10]
    markers = [ln for ln in ax_p.get_lines() if len(ln.get_xdata()) == 1 and ln.get_marker() == "o"]
    assert len(curves) == len(markers) == len(RATES)
    for m in markers:
        (c,) = [ln for ln in curves if ln.get_color() == m.get_color()]
        x, y = np.asarray(c.get_xdata()), np.asarray(c.get_ydata())
        wm, pm = float(m.get_xdata()[0]), float(m.get_ydata()[0])
        at = float(np.interp(np.log(wm), np.log(x), y))
        assert abs(at - pm) < 1.0, (m.get_color(), wm, pm, at)  # on the curve, not 360 deg off
    # the branch rule without a marker: a lagging loop starts in (-360, 0]
    w = np.logspace(-1, 1, 50)
    assert -360 < unwrapped_phase_deg(w, 1.0 / (1j * w) ** 3)[0] <= 0


@pytest.mark.parametrize("n", [1, 12, 300])
def test_robustness_bars_have_headroom(n):
    from wbc_dmp.sim.faults import FAULT_KINDS
    from wbc_dmp.studies.robustness import HEADROOM, robustness_figure

    rng = np.random.default_rng(n)
    kinds = list(FAULT_KINDS)
    rows = [
        dict(
            outcome=str(rng.choice(["converged", "deadline_missed", "target_unreachable"])),
            faults=";".join(f"{k}@1.0" for k in kinds if rng.random() < 0.2),
            max_velocity_ratio=float(rng.uniform(0.2, 0.9)),
            max_torque_ratio=float(rng.uniform(0.2, 0.9)),
            wall_s=float(rng.uniform(0.5, 3.0)),
            t_end=4.0,
            rate_hz=float(rng.choice([60.0, 125.0, 500.0])),
        )
        for _ in range(n)
    ]
    s = dict(episodes=n, n_workers=2, limit_violations=0, nonfinite=0, exceptions=0)
    fig = robustness_figure(rows, s)
    fig.canvas.draw()
    for a in fig.axes:
        tallest = max(p.get_y() + p.get_height() for p in a.patches)
        assert a.get_ylim()[1] >= HEADROOM * tallest, (a.get_title(), a.get_ylim(), tallest)
        lg = a.get_legend()
        assert lg is not None
        # the legend does not sit on the tallest bar: its box is above every bar it overlaps horizontally
        box = lg.get_window_extent()
        for p in a.patches:
            pb = p.get_window_extent()
            if p.get_height() > 0 and pb.x1 > box.x0 and pb.x0 < box.x1:
                assert pb.y1 <= box.y0 + 1.0, (a.get_title(), pb, box)
