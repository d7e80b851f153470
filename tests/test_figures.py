"""Figures a control engineer reads at a glance (issue 11, section 5), and the reports.

Each figure function returns its Figure; these tests read back what was drawn (line and
bar data, panels, tick labels, legend placement), on the quick pipeline's artifacts.

Before: tracking errors of 0.01 rad were invisible on +-1.57 rad panels and the legend
sat on the data; the cluster index drawn as a line was a tangle; rmse.png had log bars
from an arbitrary floor with the grid over them; gamma_m and gamma_a shared one axis;
log axes were labelled "2x10^0"; the elbow's right axis began at 0.64 and the K used was
not marked; "certifiable K = 60" although K = 70 failed; validation.md's "max |error|"
broke its table; comparison.md's effort was ~3299 for every controller.
"""

from __future__ import annotations

import numpy as np
import pytest

from aerogs_cli.plots import figures as plots
from aerogs_cli.artifacts import read_artifact
from aerogs_cli.design.ksweep import certifiable_k
from aerogs_cli.simulation.scenario import payload_switch_times

from .conftest import CERTIFIED


def tick_texts(fig) -> list[str]:
    out = []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            out += [t.get_text() for t in axis.get_ticklabels(which="both")]
    return out


def assert_plain_log_labels(fig):
    texts = tick_texts(fig)
    assert not any("times" in t or "10^" in t for t in texts), texts


@pytest.fixture(scope="module")
def sim(pipeline):
    return read_artifact(pipeline / "simulation.h5", "simulate")


def test_tracking_has_error_panels_legend_off_the_data_and_labelled_switches(sim, quick_cfg, tmp_path):
    sc = quick_cfg.scenario
    payloads = [[e.mass, *e.dims] for e in sc.payload]
    fig = plots.tracking_figure(tmp_path / "t.png", sim["t"], sim["q"], sim["q_des"], payload_switch_times(sc),
                                "scheduled", payloads=payloads)  # fmt: skip
    assert len(fig.axes) == 12
    for j in range(6):
        err = fig.axes[2 * j + 1].get_lines()[0]
        assert np.allclose(err.get_ydata(), sim["q_des"][:, j] - sim["q"][:, j])
        lo, hi = fig.axes[2 * j + 1].get_ylim()
        span = np.ptp(sim["q_des"][:, j] - sim["q"][:, j])
        assert hi - lo < max(3 * span, plots.ERROR_SPAN_MIN) + 1e-12  # scaled to the error, not to the trajectory
        assert hi - lo >= plots.ERROR_SPAN_MIN * (1 - 1e-9)  # round-off is not magnified to fill a panel
    assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1
    labels = [t.get_text() for t in fig.axes[0].texts]
    assert labels == [f"{e.mass:g} kg" for e in sc.payload[1:]]
    assert_no_overlapping_text(fig)


def visible_texts(fig):
    """Every text drawn on ``fig`` (titles, axis and tick labels in view, offsets, notes,
    legends) with its extent in pixels, as saved."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)  # the figure was saved and closed: lay it out again as saved
    canvas.draw()
    renderer = canvas.get_renderer()
    texts = [fig._suptitle] if fig._suptitle is not None else []
    for ax in fig.axes:
        texts += [ax.title, ax.xaxis.label, ax.yaxis.label, *ax.texts]
        for axis in (ax.xaxis, ax.yaxis):
            texts.append(axis.get_offset_text())
            lo, hi = sorted(axis.get_view_interval())
            tol = 1e-9 * max(1.0, abs(hi - lo))
            for tick, loc in zip(axis.get_major_ticks(), axis.get_majorticklocs()):
                if lo - tol <= loc <= hi + tol and tick.label1.get_visible():
                    texts.append(tick.label1)
    for leg in fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]:
        texts += leg.get_texts()
    out = []
    for t in dict.fromkeys(texts):  # once each
        if t.get_visible() and t.get_text().strip():
            out.append((t.get_text(), t.get_window_extent(renderer)))
    return out


def assert_no_overlapping_text(fig):
    texts = visible_texts(fig)
    assert len(texts) > 20
    for i, (a, ba) in enumerate(texts):
        for b, bb in texts[i + 1 :]:
            w = min(ba.x1, bb.x1) - max(ba.x0, bb.x0)
            h = min(ba.y1, bb.y1) - max(ba.y0, bb.y0)
            assert not (w > 1 and h > 1), (a, b)


def test_round_off_errors_are_drawn_flat_not_magnified(tmp_path):
    t = np.linspace(0, 3, 300)
    q_des = np.zeros((300, 6))
    q_des[:, 4] = np.sin(t)
    q = q_des + np.random.default_rng(0).normal(size=q_des.shape) * 1e-17
    q[:, 5] += 0.01 * np.sin(3 * t)  # a real error stays scaled to itself
    fig = plots.tracking_figure(tmp_path / "t.png", t, q, q_des, [0.0, 1.5], "scheduled", payloads=[[0.1] * 4, [0.5] * 4])
    for j in range(5):
        lo, hi = fig.axes[2 * j + 1].get_ylim()
        assert hi - lo >= plots.ERROR_SPAN_MIN * (1 - 1e-9)
    lo, hi = fig.axes[11].get_ylim()
    assert 0.02 <= hi - lo < 0.03
    assert_no_overlapping_text(fig)


def test_clusters_shows_payload_switches_and_weights_not_the_index(sim, pipeline, tmp_path, quick_cfg):
    s = read_artifact(pipeline / "samples.h5", "sample")
    c = read_artifact(pipeline / "clusters.h5", "cluster")
    lo, hi = s.attrs["schedule_low"][8], s.attrs["schedule_high"][8]
    mass = lo + c["schedule_centroids"][:, 8] * (hi - lo)
    active = sim["active_cluster"]
    fig = plots.clusters_figure(tmp_path / "c.png", sim["t"], active, payload_switch_times(quick_cfg.scenario),
                                int(sim.attrs["switches"]), int(sim.attrs["unique_clusters"]),
                                weights=sim["weights"], cluster_mass=mass, payloads=sim["payload"])  # fmt: skip
    top, bottom = fig.axes
    ydata = [ln.get_ydata() for ln in top.get_lines()]
    assert not any(np.array_equal(y, active) for y in ydata)  # no cluster-index line
    assert any(np.allclose(y, mass[active]) for y in ydata if len(y) == len(active))
    ticks = [ln for ln in top.get_lines() if ln.get_marker() == "|"][0]
    assert len(ticks.get_xdata()) == int(sim.attrs["switches"])
    stacked = bottom.collections
    assert len(stacked) == sim["weights"].shape[1]
    assert np.allclose(sim["weights"].sum(axis=1), 1.0)
    assert top.get_legend() is not None and top.get_legend().get_bbox_to_anchor().x0 > top.get_window_extent().x1 - 1


def test_rmse_bars_start_below_the_data_behind_the_grid(tmp_path):
    rmse = np.array([[1e-3, 2e-3, 5e-3, 1e-3, 1e-2, 2e-2], [1e-4, 1e-4, 1e-4, 0.0, 3e-3, 3e-3]])
    fig = plots.rmse_figure(tmp_path / "r.png", ["a", "b"], rmse)
    ax = fig.axes[0]
    assert ax.get_axisbelow() is True
    assert ax.get_ylim()[0] == plots.rmse_floor(rmse) == 1e-5
    tops = sorted(p.get_y() + p.get_height() for p in ax.patches)
    assert np.allclose(sorted(tops), sorted(np.where(rmse > 0, rmse, 1e-5).ravel()))
    assert [t.get_text() for t in ax.texts] == ["0"]
    assert_plain_log_labels(fig)


def test_uncertainty_has_one_panel_per_bound_with_plain_log_labels(pipeline, tmp_path):
    b = read_artifact(pipeline / "bounds.h5", "bound")
    fig = plots.uncertainty_figure(tmp_path / "u.png", b["gamma_m"], b["gamma_a"], "normalized", "sqrt(kg) m/s^2")
    am, aa = fig.axes
    assert np.allclose(am.get_lines()[0].get_ydata(), b["gamma_m"])
    assert np.allclose(aa.get_lines()[0].get_ydata(), b["gamma_a"])
    assert "[1]" in am.get_ylabel() and "sqrt(kg)" in aa.get_ylabel()
    assert_plain_log_labels(fig)
    assert any(t for t in tick_texts(fig))  # labelled at all


def test_beta_and_validation_figures_have_plain_log_labels(pipeline, tmp_path):
    g = read_artifact(pipeline / "gains.h5", "tune")
    v = read_artifact(pipeline / "validation.h5", "validate")
    assert_plain_log_labels(plots.beta_figure(tmp_path / "b.png", g["beta"], 1.0, np.ones(len(g["beta"]), bool)))
    assert_plain_log_labels(plots.validation_figure(tmp_path / "v.png", g["beta"], v["beta_dense"], v["mc/rmse"],
                                                    v["mc/max_error"]))  # fmt: skip


def test_elbow_right_axis_starts_at_zero_and_marks_the_k_used(pipeline, tmp_path):
    e = read_artifact(pipeline / "elbow.h5", "elbow")
    fig = plots.elbow_figure(tmp_path / "e.png", e["k"], e["sse"], e.attrs["chosen_k"], e.attrs["certifiable_k"],
                             e["gamma_m_max"], 0.8, "max-chord-smooth", k_used=12)  # fmt: skip
    ax, ax2 = fig.axes
    assert ax2.get_ylim()[0] == 0.0
    assert np.allclose(ax2.get_lines()[0].get_ydata(), e["gamma_m_max"])
    used = [ln for ln in ax.get_lines() if ln.get_label().startswith("K used")]
    assert len(used) == 1 and np.allclose(used[0].get_xdata(), 12)


def test_certifiable_k_means_every_larger_k_too():
    k = np.array([10, 20, 30, 40, 50, 60, 70, 80])
    g = np.array([0.9, 0.85, 0.82, 0.79, 0.78, 0.795, 0.805, 0.77])  # K = 70 fails after 60 passed
    assert certifiable_k(k, g, 0.8) == 80
    assert certifiable_k(k, np.full(8, 0.5), 0.8) == 10
    assert certifiable_k(k, np.r_[np.full(7, 0.5), 0.9], 0.8) == -1


def test_recorded_certifiable_k_follows_the_rule(pipeline, quick_cfg):
    e = read_artifact(pipeline / "elbow.h5", "elbow")
    assert e.attrs["certifiable_k"] == certifiable_k(e["k"], e["gamma_m_max"], quick_cfg.bound.gamma_m_target)


def test_cluster_says_when_it_ignores_the_elbow(copy):
    from .helpers import invoke

    res = invoke("cluster", "-c", CERTIFIED, "--artifacts", copy)
    assert res.exit_code == 0, res.output
    assert "elbow stage (ignored: cluster.k is explicit)" in res.stdout


# --------------------------------------------------------------------------------------
# reports
# --------------------------------------------------------------------------------------


def _table_rows(text: str) -> list[list[str]]:
    import re

    rows = []
    for ln in text.splitlines():
        if ln.startswith("|"):
            cells = re.split(r"(?<!\\)\|", ln.strip())[1:-1]
            rows.append([c.strip() for c in cells])
    return rows


def test_validation_report_tables_are_well_formed_with_units(pipeline):
    text = (pipeline / "validation.md").read_text()
    tables, current = [], []
    for ln in text.splitlines() + [""]:
        if ln.startswith("|"):
            current.append(ln)
        elif current:
            tables.append(_table_rows("\n".join(current)))
            current = []
    assert len(tables) == 2
    for rows in tables:
        assert len({len(r) for r in rows}) == 1, rows  # every row as wide as the header
    head = tables[1][0]
    assert head == ["coordinate", "unit", "RMSE p50", "RMSE p95", "largest abs. error"]
    assert [r[1] for r in tables[1][2:]] == ["m"] + ["rad"] * 5


def test_comparison_effort_separates_controllers_and_switches_say_dash(copy):
    from .helpers import invoke

    res = invoke("simulate", "-c", CERTIFIED, "--artifacts", copy, "--compare")
    assert res.exit_code == 0, res.output
    rows = _table_rows((copy / "comparison.md").read_text())
    head, body = rows[0], rows[2:]
    assert all(len(r) == len(head) for r in body)
    col = head.index("thrust deviation from hover, RMS [N]")
    dev = {r[0]: float(r[col]) for r in body}
    assert len(dev) == 4 and len(set(dev.values())) == 4  # separates the controllers
    assert max(dev.values()) < 10  # not the ~60 N hover thrust
    sw = head.index("top-1 switches")
    by = {r[0]: r for r in body}
    assert by["computed-torque"][sw] == "-" and by["global"][sw] == "-"
    assert by["scheduled"][sw].isdigit() and by["hard-switch"][sw].isdigit()
