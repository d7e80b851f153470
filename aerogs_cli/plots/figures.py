"""Figures, drawn from artifact data only (matplotlib, Agg backend, PNG).

Every function returns its (closed) :class:`~matplotlib.figure.Figure`, so that tests
can read back what was drawn.  Log axes carry plain tick labels (``0.5``, ``2``, ``20``;
never ``2x10^0``).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["elbow_figure", "uncertainty_figure", "beta_figure", "tracking_figure", "clusters_figure", "rmse_figure",
           "rmse_floor", "validation_figure"]


def _plain(value, _pos=None) -> str:
    return f"{value:g}"


def _plain_log_ticks(ax) -> None:
    """Plain numbers on the log axes of ``ax``; minor ticks labelled only within a decade."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    for axis, scale, lim in ((ax.xaxis, ax.get_xscale(), ax.get_xlim()), (ax.yaxis, ax.get_yscale(), ax.get_ylim())):
        if scale != "log":
            continue
        axis.set_major_formatter(FuncFormatter(_plain))
        lo, hi = sorted(lim)
        narrow = lo > 0 and hi / lo < 10
        axis.set_minor_formatter(FuncFormatter(_plain) if narrow else NullFormatter())


def _legend_right(ax, handles=None, labels=None, **kw):
    """A legend right of ``ax`` (outside it, top aligned), so that it never covers the data."""
    args = (handles, labels) if handles is not None else ()
    return ax.legend(*args, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                     frameon=False, **kw)  # fmt: skip


def _legend_below(ax, handles=None, labels=None, ncol: int = 2, drop: float = 30.0):
    """A legend centred below ``ax``, ``drop`` points under its bottom edge (below the tick
    labels and the x label), outside the data whatever the axes' size."""
    from matplotlib.transforms import offset_copy

    args = (handles, labels) if handles is not None else ()
    anchor = offset_copy(ax.transAxes, fig=ax.figure, y=-drop, units="points")
    return ax.legend(*args, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, 0.0), bbox_transform=anchor,
                     ncol=ncol, frameon=False, borderaxespad=0.0)  # fmt: skip


def _save(fig, path: Path, *, tight: bool = True):
    for ax in fig.axes:
        _plain_log_ticks(ax)
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return fig


def elbow_figure(path: Path, k, sse, chosen_k: int, certifiable_k: int, gamma_m_max=None, target=None,
                 rule: str = "max chord distance", k_used: int | None = None):  # fmt: skip
    """Paper Fig. 4: SSE against K with the elbow, the certifiable K and the K used marked.

    The right axis (largest gamma_m) starts at 0, so that its changes are not magnified.
    """
    fig, ax = plt.subplots(figsize=(7, 5.0))
    ax.plot(k, sse, "o-", ms=3, color="C0", label="within-cluster SSE")
    ax.axvline(chosen_k, color="C1", ls="--", label=f"elbow ({rule}): K = {chosen_k}")
    if certifiable_k > 0:
        ax.axvline(certifiable_k, color="C2", ls=":", lw=2, label=f"certifiable K = {certifiable_k} (and every K above)")
    if k_used is not None:
        ax.axvline(k_used, color="k", ls="-", lw=1.2, label=f"K used by cluster = {k_used}")
    ax.set_xlabel("number of clusters K")
    ax.set_ylabel("SSE (standardised features)")
    ax.set_title("Elbow method: clustering error and largest training bound against K")
    if gamma_m_max is not None:
        ax2 = ax.twinx()
        ax2.plot(k, gamma_m_max, "s-", ms=2, color="C3", alpha=0.7, label=r"max cluster $\gamma_m$")
        if target is not None:
            ax2.axhline(target, color="C3", lw=0.8, ls="-.", label=rf"$\gamma_m$ target {target}")
        ax2.set_ylabel(r"largest $\gamma_m$ over clusters")
        top = max(float(np.max(gamma_m_max)), target or 0.0)
        ax2.set_ylim(0.0, 1.08 * top)
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        _legend_below(ax, h1 + h2, l1 + l2, drop=34)
    else:
        _legend_below(ax, drop=34)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def uncertainty_figure(path: Path, gamma_m, gamma_a, formulation: str, a_units: str, percentile: float, *,
                       alpha: float | None = None, delta: float | None = None, gamma_m_train=None,
                       gamma_a_train=None):  # fmt: skip
    """Paper Fig. 6: both bounds per cluster, each on its own axis (gamma_m is unitless,
    gamma_a has units), log scale, with the line gamma_m = 1.

    ``gamma_m``, ``gamma_a`` (K,) are the bounds the design uses (``bounds.h5``: the
    calibrated ones); ``alpha``, ``delta`` their guarantee (at least ``1 - alpha`` of each
    cluster's envelope states inside, with confidence ``1 - delta``), named in the title.
    ``gamma_m_train``, ``gamma_a_train`` (the training ``percentile``-th percentiles the
    calibration inflated) are drawn as open markers when given.
    """
    k = np.arange(len(gamma_m))
    fig, (am, aa) = plt.subplots(2, 1, figsize=(8, 5.6), sharex=True)
    calibrated = alpha is not None and delta is not None
    what = "calibrated" if calibrated else "design"
    am.semilogy(k, gamma_m, ".", ms=5, color="C0", label=rf"{what} $\gamma_m$ (used)")
    if gamma_m_train is not None:
        am.semilogy(k, gamma_m_train, "o", ms=4, mfc="none", color="0.55", label=f"training {percentile:g}th percentile")
    am.axhline(1.0, color="k", lw=1, ls="--", label=r"$\gamma_m = 1$ (certifiable below)")
    am.set_ylabel(r"multiplicative $\gamma_m$ [1]")
    if calibrated:
        title = (f"Calibrated model-error bounds per cluster ({formulation} formulation)\n"
                 f">= {100 * (1 - alpha):g} % of each cluster's envelope states inside, confidence {1 - delta:g}")  # fmt: skip
    else:
        title = f"Model-error bounds per cluster ({formulation} formulation)"
    am.set_title(title, fontsize=11)
    _legend_right(am)
    aa.semilogy(k, gamma_a, ".", ms=5, color="C1", label=rf"{what} $\gamma_a$ (used)")
    if gamma_a_train is not None:
        aa.semilogy(k, gamma_a_train, "o", ms=4, mfc="none", color="0.55", label=f"training {percentile:g}th percentile")
    aa.set_ylabel(rf"additive $\gamma_a$ [{a_units}]")
    aa.set_xlabel("cluster index")
    _legend_right(aa)
    for ax in (am, aa):
        ax.grid(alpha=0.3, which="both")
    return _save(fig, path)


def beta_figure(path: Path, beta, beta_min: float, certifiable) -> None:
    """Paper Fig. 7: robustness margin per cluster on a log scale with the beta = 1 line."""
    beta = np.asarray(beta, float)
    k = np.arange(len(beta))
    ok = np.asarray(certifiable, bool)
    fig, ax = plt.subplots(figsize=(9, 4.2))
    ax.semilogy(k[ok], beta[ok], ".", ms=5, label=r"cluster $\beta_k$ ($\gamma_m < 1$)")
    if (~ok).any():
        ax.semilogy(k[~ok], np.maximum(beta[~ok], 1e-3), "x", ms=5, color="C3",
                    label=r"cluster $\beta_k$ ($\gamma_m \geq 1$: cannot be certified)")  # fmt: skip
    ax.axhline(1.0, color="k", ls="--", lw=1, label=r"$\beta = 1$")
    if beta_min != 1.0:
        ax.axhline(beta_min, color="C2", ls=":", lw=1, label=rf"$\beta_{{min}} = {beta_min:g}$")
    ax.set_xlabel("cluster index")
    ax.set_ylabel(r"robustness margin $\beta_k = 1/\sup_\omega \mu$ [1]")
    ax.set_title("Robust stability and performance margin per cluster (certified where >= 1)")
    _legend_right(ax)
    ax.grid(alpha=0.3, which="both")
    return _save(fig, path)


_COORD_LABELS = ("z [m]", r"$\phi$ [rad]", r"$\theta$ [rad]", r"$\psi$ [rad]", r"$\varepsilon_1$ [rad]", r"$\varepsilon_2$ [rad]")
_COORD_NAMES = ("z", "phi", "theta", "psi", "eps1", "eps2")


def _mark_switches(ax, switch_times, payloads=None, label: bool = False) -> None:
    """Dotted lines at the payload switches; with ``label``, the new payload's mass above."""
    for i, ts in enumerate(switch_times):
        ax.axvline(ts, color="0.5", ls=":", lw=1)
        if label and payloads is not None:
            ax.annotate(f"{payloads[i][0]:g} kg", (ts, 1.0), xycoords=("data", "axes fraction"), xytext=(2, 2),
                        textcoords="offset points", fontsize=7, color="0.3", va="bottom")  # fmt: skip


#: Smallest vertical span of a tracking panel, m or rad: a coordinate held at zero whose
#: error is round-off (1e-17 rad) is drawn as the flat line it is, not magnified to fill
#: the panel.
ERROR_SPAN_MIN = 1e-4


def _at_least(ax, span: float) -> None:
    """Widen the y-range of ``ax`` about its centre to at least ``span``."""
    lo, hi = ax.get_ylim()
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - span / 2, mid + span / 2)


def tracking_figure(path: Path, t, q, q_des, switch_times, controller: str, payloads=None):
    """Paper Fig. 8: actual and desired trajectories (left) and tracking errors (right).

    Errors of 0.01 rad are invisible next to a +-1.57 rad trajectory, so each coordinate
    has its own error panel.  ``payloads`` (one ``[m, a, b, c]`` per entry of
    ``switch_times``) labels each payload switch with the new mass.
    """
    t = np.asarray(t)
    st = np.asarray(switch_times, float)
    inner = st > 0
    labels = [p for p, keep in zip(payloads, inner) if keep] if payloads is not None else None
    fig, axes = plt.subplots(6, 2, figsize=(11, 11), sharex=True)
    for j in range(6):
        av, ae = axes[j]
        av.plot(t, q_des[:, j], color="k", lw=1.2, ls="--", label="desired")
        av.plot(t, q[:, j], color="C0", lw=1.0, label="actual")
        ae.plot(t, q_des[:, j] - q[:, j], color="C3", lw=0.9, label="error (desired - actual)")
        av.set_ylabel(_COORD_LABELS[j])
        av.ticklabel_format(axis="y", useOffset=False)  # z about 1 m: "1.0002", not "+1" and "0.0002"
        ae.set_ylabel("error " + _COORD_LABELS[j].split(" ")[-1])
        for ax in (av, ae):
            _mark_switches(ax, st[inner], labels, label=(j == 0))
            ax.grid(alpha=0.3)
        _at_least(ae, ERROR_SPAN_MIN)
        _at_least(av, ERROR_SPAN_MIN)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].set_title("trajectory", pad=14)  # above the payload switches' labels
    axes[0, 1].set_title("tracking error", pad=14)
    handles = axes[0, 0].get_legend_handles_labels()[0] + axes[0, 1].get_legend_handles_labels()[0]
    fig.legend(handles, [h.get_label() for h in handles] + [], loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.suptitle(f"Trajectory tracking ({controller} controller); dotted: payload switches")
    # fixed margins for this fixed 11 x 11 in grid: tight_layout would render the twelve
    # panels once more only to measure them (half the figure's cost)
    fig.subplots_adjust(left=0.085, right=0.985, bottom=0.07, top=0.93, wspace=0.22, hspace=0.3)
    return _save(fig, path, tight=False)


def clusters_figure(path: Path, t, active, switch_times, n_switches: int, n_unique: int, weights=None,
                    cluster_mass=None, payloads=None):  # fmt: skip
    """Paper Fig. 9, readable: where the scheduler is, when it switches, how it blends.

    Top: the payload mass the active (top-1) cluster was built around (its members'
    mean), against the true payload; each switch of the top-1 cluster is a tick.
    Bottom: the blending weights of the nearest clusters, stacked (nearest first).
    """
    t = np.asarray(t)
    active = np.asarray(active)
    panels = 2 if weights is not None else 1
    fig, axes = plt.subplots(panels, 1, figsize=(9, 2.6 + 2.2 * panels), sharex=True, squeeze=False)
    ax = axes[0, 0]
    sw = np.flatnonzero(np.diff(active) != 0) + 1
    if cluster_mass is not None:
        ax.step(t, np.asarray(cluster_mass)[active], where="post", lw=1.0, color="C0", label="active cluster's payload mass")
    if payloads is not None:
        ax.step(t, np.asarray(payloads)[:, 0], where="post", lw=1.0, ls="--", color="k", label="true payload mass")
    ax.plot(t[sw], np.zeros(len(sw)), "|", ms=10, color="C3", transform=ax.get_xaxis_transform(),
            label=f"top-1 switch ({n_switches})")  # fmt: skip
    _mark_switches(ax, [s for s in switch_times if s > 0])
    ax.set_ylabel("payload mass [kg]")
    ax.set_title(f"Scheduling: {n_switches} switches, {n_unique} unique clusters")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.grid(alpha=0.3)
    if weights is not None:
        aw = axes[1, 0]
        w = np.asarray(weights)
        aw.stackplot(t, w.T, step="post", labels=[f"neighbour {i + 1}" for i in range(w.shape[1])], alpha=0.85)
        _mark_switches(aw, [s for s in switch_times if s > 0])
        aw.set_ylim(0, 1)
        aw.set_ylabel("blend weight")
        aw.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        aw.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    return _save(fig, path)


#: An RMSE below this fraction of the figure's largest is drawn as "near zero" (its value
#: written at the axis floor), not as a bar: a coordinate held at zero tracks to round-off
#: (1e-17 rad), which a log axis would otherwise stretch over 14 decades.
NEGLIGIBLE = 1e-6


def rmse_floor(rmse, largest: float | None = None) -> float:
    """The bottom of a log axis of :func:`rmse_figure`: the largest power of ten strictly
    below the smallest RMSE that is not negligible (at least :data:`NEGLIGIBLE` times
    ``largest``, default the largest of ``rmse``), so that every bar has a visible length."""
    r = np.asarray(rmse, float)
    top = float(np.max(r)) if largest is None else float(largest)
    shown = r[r >= NEGLIGIBLE * top] if top > 0 else r[:0]
    shown = shown[shown > 0]
    return float(10.0 ** np.floor(np.log10(shown.min()) - 1e-9)) if len(shown) else 1.0


def _unit_split_axes(fig_size, ncoords_left: int = 1):
    """A figure with two axes: ``z`` (m) on a narrow left one, the five angles (rad) right."""
    fig, (az, aq) = plt.subplots(1, 2, figsize=fig_size, gridspec_kw={"width_ratios": [ncoords_left + 0.6, 5]})
    return fig, az, aq


def rmse_figure(path: Path, names, rmse):
    """Paper Fig. 10: RMSE by state for every controller run, side by side (log scale).

    ``z`` (m) and the angles (rad) are on separate axes.  Each axis starts at the power of
    ten below its smallest error that is not negligible (:data:`NEGLIGIBLE` times the
    figure's largest); an exact zero is labelled "0" and a negligible value "~0" with
    its value, instead of a bar.  The grid is drawn behind the bars.
    """
    rmse = np.atleast_2d(np.asarray(rmse, float))
    width = 0.8 / max(1, len(names))
    fig, az, aq = _unit_split_axes((10, 4.4))
    largest = float(rmse.max()) if rmse.size else 0.0
    for ax, cols, unit in ((az, [0], "m"), (aq, [1, 2, 3, 4, 5], "rad")):
        ax.set_axisbelow(True)
        data = rmse[:, cols]
        floor = rmse_floor(data, largest)
        x = np.arange(len(cols))
        for i, name in enumerate(names):
            xi = x + (i - (len(names) - 1) / 2) * width
            v = data[i]
            bar = v >= max(NEGLIGIBLE * largest, np.finfo(float).tiny) if largest > 0 else np.zeros(len(v), bool)
            bar &= v > floor
            ax.bar(xi, np.where(bar, v - floor, 0.0), width, bottom=floor, label=name, color=f"C{i}")
            for xx, vv, drawn in zip(xi, v, bar):
                if not drawn:
                    text = "0" if vv <= 0 else f"~0\n({vv:.0e})"
                    ax.text(xx, floor * 1.15, text, ha="center", va="bottom", fontsize=7)
        ax.set_xticks(x, [_COORD_NAMES[c] for c in cols])
        ax.set_yscale("log")
        ax.set_ylim(bottom=floor, top=max(float(data.max()), floor) * 3)
        ax.set_ylabel(f"RMSE [{unit}] (log scale)")
        ax.grid(alpha=0.3, axis="y", which="both")
    az.set_title("height")
    aq.set_title("attitude and joints")
    fig.suptitle("Tracking RMSE by state" + (f" ({names[0]} controller)" if len(names) == 1 else ""))
    _legend_right(aq)
    return _save(fig, path)


def validation_figure(path: Path, beta_tune, beta_dense, mc_rmse, mc_max) -> None:
    """Dense-grid beta against tune's beta, and the Monte Carlo error distribution.

    ``beta_tune``, ``beta_dense`` (K,); ``mc_rmse``, ``mc_max`` (N, 6) per run (NaN rows:
    diverged), z in m and the angles in rad, on separate axes.  The beta axes are linear
    unless beta spans more than a decade.
    """
    fig = plt.figure(figsize=(12, 4.8))
    gs = fig.add_gridspec(1, 3, width_ratios=[5, 1.6, 5])
    a1, az, aq = fig.add_subplot(gs[0]), fig.add_subplot(gs[1]), fig.add_subplot(gs[2])
    beta_tune, beta_dense = np.asarray(beta_tune, float), np.asarray(beta_dense, float)
    lo = min(np.min(beta_tune), np.min(beta_dense), 1.0)
    hi = max(np.max(beta_tune), np.max(beta_dense), 1.0)
    log = hi / lo > 10
    lim = [lo * 0.95, hi * 1.05]
    a1.plot(beta_tune, beta_dense, ".", ms=5, label="clusters")
    a1.plot(lim, lim, "k--", lw=1, label="equal")
    a1.axhline(1.0, color="C3", lw=0.8, ls=":", label=r"$\beta = 1$")
    if log:
        a1.set_xscale("log")
        a1.set_yscale("log")
    a1.set_xlim(lim)
    a1.set_ylim(lim)
    a1.set_xlabel(r"$\beta$ from tune (search + dense final grid) [1]")
    a1.set_ylabel(r"$\beta$ recomputed (10x grid, general $\mu$ routine) [1]")
    a1.set_title("Robustness margin recheck")
    _legend_below(a1, ncol=3, drop=32)
    a1.grid(alpha=0.3, which="both")
    mc_rmse, mc_max = np.asarray(mc_rmse, float), np.asarray(mc_max, float)
    ok = np.isfinite(mc_rmse).all(axis=1)
    for ax, cols, unit in ((az, [0], "m"), (aq, [1, 2, 3, 4, 5], "rad")):
        if ok.any():
            ax.boxplot([mc_rmse[ok, j] for j in cols], tick_labels=[_COORD_NAMES[j] for j in cols])
            ax.plot(np.arange(1, len(cols) + 1), np.nanmax(mc_max[ok][:, cols], axis=0), "v", color="C3",
                    label="largest |error| over the runs")  # fmt: skip
            ax.set_yscale("log")
        ax.set_ylabel(f"per-run RMSE [{unit}] (log)")
        ax.grid(alpha=0.3, which="both", axis="y")
    if ok.any():
        _legend_below(aq, drop=22)
    az.set_title("Monte Carlo: z")
    aq.set_title(f"Monte Carlo: angles ({int(ok.sum())} of {len(mc_rmse)} runs finished)")
    return _save(fig, path)
