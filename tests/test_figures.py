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


def assert_no_overlapping_text(fig, min_texts: int = 20):
    texts = visible_texts(fig)
    assert len(texts) > min_texts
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
    az, aq = fig.axes
    for ax, cols in ((az, [0]), (aq, [1, 2, 3, 4, 5])):
        assert ax.get_axisbelow() is True
        floor = plots.rmse_floor(rmse[:, cols], rmse.max())
        assert ax.get_ylim()[0] == floor
        drawn = [p.get_y() + p.get_height() for p in ax.patches if p.get_height() > 0]
        want = rmse[:, cols].ravel()
        assert np.allclose(sorted(drawn), sorted(want[want > 0]))
    assert plots.rmse_floor(rmse[:, [0]], rmse.max()) == plots.rmse_floor(rmse[:, 1:], rmse.max()) == 1e-5
    assert [t.get_text() for t in aq.texts] == ["0"] and not az.texts
    assert_plain_log_labels(fig)


def test_rmse_separates_metres_from_radians_and_shows_round_off_as_near_zero(sim, tmp_path):
    """Before: one log axis from 1e-18 (phi, psi RMSE ~1e-17 rad, round-off) to 1e-2, with
    z in m beside the angles in rad.  Now z has its own axis in m, the angles one in rad;
    each axis starts just below its smallest error that is not round-off, and a round-off
    RMSE is written as such ("~0") instead of a 14-decade bar."""
    err = sim["q_des"] - sim["q"]
    rmse = np.sqrt(np.mean(err**2, axis=0))[None, :]
    rmse[0, 1] = rmse[0, 3] = 1e-17  # phi, psi held at zero: round-off
    fig = plots.rmse_figure(tmp_path / "r.png", ["scheduled"], rmse)
    az, aq = fig.axes
    assert "[m]" in az.get_ylabel() and "[rad]" in aq.get_ylabel()
    assert [t.get_text() for t in az.get_xticklabels()] == ["z"]
    assert [t.get_text() for t in aq.get_xticklabels()] == ["phi", "theta", "psi", "eps1", "eps2"]
    for ax in (az, aq):
        lo, hi = ax.get_ylim()
        assert lo >= rmse.max() * plots.NEGLIGIBLE / 10 and hi / lo < 1e6  # a few decades, not 16
    notes = [t.get_text() for t in aq.texts]
    assert len(notes) == 2 and all(n.startswith("~0") and "1e-17" in n for n in notes)
    assert sum(p.get_height() > 0 for p in aq.patches) == 3  # theta, eps1, eps2
    assert_legends_off_the_data(fig)


def test_uncertainty_has_one_panel_per_bound_with_plain_log_labels(pipeline, tmp_path):
    b = read_artifact(pipeline / "bounds.h5", "bound")
    fig = plots.uncertainty_figure(tmp_path / "u.png", b["gamma_m"], b["gamma_a"], "normalized", "sqrt(kg) m/s^2",
                                   float(b.attrs["percentile"]))  # fmt: skip
    am, aa = fig.axes
    assert np.allclose(am.get_lines()[0].get_ydata(), b["gamma_m"])
    assert np.allclose(aa.get_lines()[0].get_ydata(), b["gamma_a"])
    assert "[1]" in am.get_ylabel() and "sqrt(kg)" in aa.get_ylabel()
    assert_plain_log_labels(fig)
    assert any(t for t in tick_texts(fig))  # labelled at all


def test_uncertainty_title_says_calibrated_bounds_not_the_percentile(pipeline, tmp_path):
    """Before: titled "99th percentile" over the calibrated bounds (the training 99th
    percentile inflated by calibration).  Now the title names the calibrated bounds and
    their guarantee; the training percentiles are drawn beside them, labelled as such."""
    b = read_artifact(pipeline / "bounds.h5", "bound")
    fig = plots.uncertainty_figure(tmp_path / "u.png", b["gamma_m"], b["gamma_a"], "normalized", "sqrt(kg) m/s^2",
                                   float(b.attrs["percentile"]), alpha=float(b.attrs["alpha"]),
                                   delta=float(b.attrs["delta"]), gamma_m_train=b["gamma_m_train"],
                                   gamma_a_train=b["gamma_a_train"])  # fmt: skip
    am, aa = fig.axes
    title = am.get_title()
    assert "Calibrated" in title and "percentile" not in title
    guarantee = f">= {100 * (1 - float(b.attrs['alpha'])):g} %"  # 99.8 % at the default alpha 0.002
    assert guarantee in title and "confidence 0.95" in title
    for ax, used, train in ((am, b["gamma_m"], b["gamma_m_train"]), (aa, b["gamma_a"], b["gamma_a_train"])):
        by = {ln.get_label(): ln for ln in ax.get_lines()}
        (cal,) = [ln for lbl, ln in by.items() if lbl.startswith("calibrated")]
        np.testing.assert_allclose(cal.get_ydata(), used)
        np.testing.assert_allclose(by["training 99th percentile"].get_ydata(), train)
    assert np.all(b["gamma_m"] >= b["gamma_m_train"])  # what the two markers show: the inflation
    assert_legends_off_the_data(fig)
    assert_no_overlapping_text(fig, min_texts=8)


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


def test_elbow_legend_leaves_the_target_line_and_the_curves_visible(pipeline, tmp_path):
    """Before: the legend (upper right) sat on the gamma_m target line and the first SSE point."""
    e = read_artifact(pipeline / "elbow.h5", "elbow")
    fig = plots.elbow_figure(tmp_path / "e.png", e["k"], e["sse"], e.attrs["chosen_k"], e.attrs["certifiable_k"],
                             e["gamma_m_max"], 0.8, "max-chord-smooth")  # fmt: skip
    target = [ln for ln in fig.axes[1].get_lines() if "target" in ln.get_label()]
    assert len(target) == 1
    assert_legends_off_the_data(fig)
    assert_no_overlapping_text(fig, min_texts=8)


def _legends(fig):
    return list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]


def _drawn_points(fig, renderer):
    """Display coordinates (n, 2) of what the axes draw: every line densified along its
    segments, marker positions, bar and box rectangles' corners and centres, scatter
    offsets; only what lies inside its axes (the rest is clipped, not drawn)."""
    out = []
    for ax in fig.axes:
        box = ax.bbox
        pts = []
        for ln in ax.get_lines():
            xy = ln.get_transform().transform(np.asarray(ln.get_xydata(), float))
            xy = xy[np.isfinite(xy).all(axis=1)]
            if len(xy) > 1 and ln.get_linestyle() not in ("None", "none", ""):
                s = np.linspace(0, 1, 40)[:, None, None]
                xy = np.concatenate([xy, (xy[:-1] + s * (xy[1:] - xy[:-1])).reshape(-1, 2)])
            pts.append(xy)
        for patch in ax.patches:
            ext = patch.get_window_extent(renderer)
            if ext.width > 0 and ext.height > 0:
                xs, ys = np.linspace(ext.x0, ext.x1, 5), np.linspace(ext.y0, ext.y1, 5)
                pts.append(np.array([(x, y) for x in xs for y in ys]))
        for col in ax.collections:
            offs = col.get_offsets()
            if len(offs):
                pts.append(col.get_offset_transform().transform(np.asarray(offs, float)))
            for path in col.get_paths():
                v = col.get_transform().transform(path.vertices)
                pts.append(v[np.isfinite(v).all(axis=1)])
        if pts:
            xy = np.concatenate(pts)
            inside = (xy[:, 0] >= box.x0) & (xy[:, 0] <= box.x1) & (xy[:, 1] >= box.y0) & (xy[:, 1] <= box.y1)
            out.append(xy[inside])
    return np.concatenate(out) if out else np.zeros((0, 2))


def assert_legends_off_the_data(fig):
    """No legend's box (as saved) covers a point of a drawn line, marker, bar or area."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    legends = _legends(fig)
    assert legends
    xy = _drawn_points(fig, renderer)
    assert len(xy) > 10
    for leg in legends:
        bb = leg.get_window_extent(renderer)
        hit = (xy[:, 0] > bb.x0) & (xy[:, 0] < bb.x1) & (xy[:, 1] > bb.y0) & (xy[:, 1] < bb.y1)
        assert not hit.any(), ([t.get_text() for t in leg.get_texts()], xy[hit][:3], bb)
        w, h = fig.bbox.width, fig.bbox.height
        assert bb.x0 >= -1 and bb.y0 >= -1 and bb.x1 <= w + 1 and bb.y1 <= h + 1  # inside the saved image


def test_no_figure_has_a_legend_on_its_data_or_overlapping_text(pipeline, sim, quick_cfg, tmp_path):
    """Every figure the pipeline draws, from the session design's artifacts."""
    from aerogs_cli.core.config import load_config

    from .conftest import CERTIFIED

    cfg = load_config(CERTIFIED)
    b = read_artifact(pipeline / "bounds.h5", "bound")
    g = read_artifact(pipeline / "gains.h5", "tune")
    v = read_artifact(pipeline / "validation.h5", "validate")
    e = read_artifact(pipeline / "elbow.h5", "elbow")
    s = read_artifact(pipeline / "samples.h5", "sample")
    c = read_artifact(pipeline / "clusters.h5", "cluster")
    sc = cfg.scenario
    lo, hi = s.attrs["schedule_low"][8], s.attrs["schedule_high"][8]
    mass = lo + c["schedule_centroids"][:, 8] * (hi - lo)
    err = sim["q_des"] - sim["q"]
    figs = {
        "elbow": plots.elbow_figure(tmp_path / "e.png", e["k"], e["sse"], e.attrs["chosen_k"], e.attrs["certifiable_k"],
                                    e["gamma_m_max"], 0.8, "max-chord-smooth", k_used=12),
        "uncertainty": plots.uncertainty_figure(tmp_path / "u.png", b["gamma_m"], b["gamma_a"], "normalized", "sqrt(kg) m/s^2",
                                                99.0, alpha=0.01, delta=0.05, gamma_m_train=b["gamma_m_train"],
                                                gamma_a_train=b["gamma_a_train"]),
        "beta": plots.beta_figure(tmp_path / "b.png", g["beta"], 1.0, np.ones(len(g["beta"]), bool)),
        "validation": plots.validation_figure(tmp_path / "v.png", g["beta"], v["beta_dense"], v["mc/rmse"], v["mc/max_error"]),
        "rmse": plots.rmse_figure(tmp_path / "r.png", ["scheduled"], np.sqrt(np.mean(err**2, axis=0))[None, :]),
        "clusters": plots.clusters_figure(tmp_path / "c.png", sim["t"], sim["active_cluster"], payload_switch_times(sc),
                                          int(sim.attrs["switches"]), int(sim.attrs["unique_clusters"]),
                                          weights=sim["weights"], cluster_mass=mass, payloads=sim["payload"]),
        "tracking": plots.tracking_figure(tmp_path / "t.png", sim["t"], sim["q"], sim["q_des"], payload_switch_times(sc),
                                          "scheduled", payloads=[[ev.mass, *ev.dims] for ev in sc.payload]),
    }  # fmt: skip
    for name, fig in figs.items():
        assert_legends_off_the_data(fig)
        assert fig.axes[0].get_title() or fig._suptitle is not None, name
        for ax in fig.axes:
            assert ax.get_ylabel(), (name, "y label")
        assert_no_overlapping_text(fig, min_texts=8)


def test_every_y_axis_names_its_unit(pipeline, sim, tmp_path):
    """m, rad, kg or [1] (unitless) on every y axis of the tracking, rmse and validation figures."""
    g = read_artifact(pipeline / "gains.h5", "tune")
    v = read_artifact(pipeline / "validation.h5", "validate")
    err = sim["q_des"] - sim["q"]
    for fig in (plots.validation_figure(tmp_path / "v.png", g["beta"], v["beta_dense"], v["mc/rmse"], v["mc/max_error"]),
                plots.rmse_figure(tmp_path / "r.png", ["scheduled"], np.sqrt(np.mean(err**2, axis=0))[None, :]),
                plots.beta_figure(tmp_path / "b.png", g["beta"], 1.0, np.ones(len(g["beta"]), bool))):  # fmt: skip
        for ax in fig.axes:
            label = ax.get_ylabel()
            assert any(u in label for u in ("[m]", "[rad]", "[1]", "[kg]")), label
            assert "m or rad" not in label


def test_trajectory_panels_show_the_value_not_an_offset(sim, quick_cfg, tmp_path):
    """z flies at 1 m: its panel's ticks read 1.0002, not "+1" over 0.0002."""
    fig = plots.tracking_figure(tmp_path / "t.png", sim["t"], sim["q"], sim["q_des"], [0.0], "scheduled")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()
    assert fig.axes[0].yaxis.get_offset_text().get_text() == ""
    assert any(t.get_text().startswith("1.0") for t in fig.axes[0].get_yticklabels())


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


def _tables(text: str) -> list[list[list[str]]]:
    tables, current = [], []
    for ln in text.splitlines() + [""]:
        if ln.startswith("|"):
            current.append(ln)
        elif current:
            tables.append(_table_rows("\n".join(current)))
            current = []
    return tables


def test_validation_report_tables_are_well_formed_with_units(pipeline):
    text = (pipeline / "validation.md").read_text()
    tables = _tables(text)
    assert len(tables) == 4
    for rows in tables:
        assert len({len(r) for r in rows}) == 1, rows  # every row as wide as the header
    head = tables[3][0]
    assert head == ["coordinate", "unit", "RMSE p50", "RMSE p95", "largest abs. error"]
    assert [r[1] for r in tables[3][2:]] == ["m"] + ["rad"] * 5


def test_validation_report_names_the_config_the_design_and_every_threshold(pipeline, cert_cfg):
    """Before: validation.md named neither the config nor the design's identity nor the
    thresholds, and "body error" had no unit.  Now: the config file and its hash, each
    checked artifact's content hash, one row per rule with measured value, threshold,
    the config key it comes from and the result; units on every row."""
    from aerogs_cli.core.config import Config, section_hash

    from .conftest import CERTIFIED

    text = (pipeline / "validation.md").read_text()
    ident, rules, summary, _ = _tables(text)
    what = {r[0]: r[1] for r in ident[2:]}
    assert str(CERTIFIED) in what["config"]
    assert section_hash(cert_cfg, tuple(Config.model_fields))[:12] in what["config"]
    design = what["design checked (content sha256, first 12 hex digits)"]
    for name, stage in (("samples.h5", "sample"), ("clusters.h5", "cluster"), ("bounds.h5", "bound"), ("gains.h5", "tune")):
        assert f"{name} {read_artifact(pipeline / name, stage).content_sha256[:12]}" in design
    assert rules[0] == ["rule", "measured", "threshold", "from", "result"]
    by_source = {}
    for r in rules[2:]:
        by_source.setdefault(r[3], []).append(r)
        assert r[4] == "pass"
        assert "[" in r[0] or r[0].startswith(("clusters with", "Monte Carlo runs")), r  # a unit, or a count
    v = cert_cfg.validation
    pct = lambda x: f"{100 * x:g}"  # noqa: E731
    expected = {
        "validation.min_beta": f">= {v.min_beta:g}", "validation.beta_rel_tol": f"<= {pct(v.beta_rel_tol)}",
        "validation.min_envelope_coverage": f">= {pct(v.min_envelope_coverage)}",
        "validation.min_mu_coverage": f">= {pct(v.min_mu_coverage)}", "validation.max_diverged": f"<= {v.max_diverged}",
        "validation.max_joint_error": f"<= {v.max_joint_error:g}", "validation.max_body_error": f"<= {v.max_body_error:g}",
        "validation.max_saturated_fraction": f"<= {pct(v.max_saturated_fraction)}",
    }  # fmt: skip
    for source, threshold in expected.items():
        assert source in by_source, source
        assert all(r[2].startswith(threshold) for r in by_source[source]), (source, by_source[source])
    body = by_source["validation.max_body_error"][0]
    assert " m," in body[1] and body[1].endswith(" rad") and "m for z, rad for attitude" in body[2]
    rows = {r[0]: r[1] for r in summary[2:]}
    assert rows["MC max joint error / body error"].count(" rad") == 2 and " m," in rows["MC max joint error / body error"]
    assert "**PASSED**" in text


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
