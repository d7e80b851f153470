"""Figures, drawn from artifact data only (matplotlib, Agg backend, PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["elbow_figure", "uncertainty_figure", "beta_figure", "tracking_figure", "clusters_figure", "rmse_figure", "validation_figure"]


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def elbow_figure(path: Path, k, sse, chosen_k: int, certifiable_k: int, gamma_m_max=None, target=None,
                 rule: str = "max chord distance") -> None:  # fmt: skip
    """Paper Fig. 4: SSE against K with the elbow and the certifiable K marked."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(k, sse, "o-", ms=3, color="C0", label="within-cluster SSE")
    ax.axvline(chosen_k, color="C1", ls="--", label=f"elbow ({rule}): K = {chosen_k}")
    if certifiable_k > 0:
        ax.axvline(certifiable_k, color="C2", ls=":", lw=2, label=f"certifiable K = {certifiable_k}")
    ax.set_xlabel("number of clusters K")
    ax.set_ylabel("SSE (standardised features)")
    ax.set_title("Elbow method")
    if gamma_m_max is not None:
        ax2 = ax.twinx()
        ax2.plot(k, gamma_m_max, "s-", ms=2, color="C3", alpha=0.7, label=r"max cluster $\gamma_m$")
        if target is not None:
            ax2.axhline(target, color="C3", lw=0.8, ls="-.", label=rf"$\gamma_m$ target {target}")
        ax2.set_ylabel(r"largest $\gamma_m$ over clusters")
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="upper right")
    else:
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, path)


def uncertainty_figure(path: Path, gamma_m, gamma_a, formulation: str, a_units: str, percentile: float = 99.0) -> None:
    """Paper Fig. 6: both bounds per cluster, log scale, with the line gamma_m = 1."""
    k = np.arange(len(gamma_m))
    fig, ax = plt.subplots(figsize=(8, 4.2))
    ax.semilogy(k, gamma_m, ".", ms=4, label=r"multiplicative $\gamma_m$ (1)")
    ax.semilogy(k, gamma_a, ".", ms=4, label=rf"additive $\gamma_a$ ({a_units})")
    ax.axhline(1.0, color="k", lw=1, ls="--", label=r"$\gamma_m = 1$ (certifiable below)")
    ax.set_xlabel("cluster index")
    ax.set_ylabel(f"{percentile:g}th-percentile uncertainty norm")
    ax.set_title(f"Local uncertainty per cluster ({formulation} formulation)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    _save(fig, path)


def beta_figure(path: Path, beta, beta_min: float, certifiable) -> None:
    """Paper Fig. 7: robustness margin per cluster on a log scale with the beta = 1 line."""
    beta = np.asarray(beta, float)
    k = np.arange(len(beta))
    ok = np.asarray(certifiable, bool)
    fig, ax = plt.subplots(figsize=(8, 4.2))
    ax.semilogy(k[ok], beta[ok], ".", ms=5, label=r"cluster $\beta_k$ ($\gamma_m < 1$)")
    if (~ok).any():
        ax.semilogy(k[~ok], np.maximum(beta[~ok], 1e-3), "x", ms=5, color="C3",
                    label=r"cluster $\beta_k$ ($\gamma_m \geq 1$: cannot be certified)")  # fmt: skip
    ax.axhline(1.0, color="k", ls="--", lw=1, label=r"$\beta = 1$")
    if beta_min != 1.0:
        ax.axhline(beta_min, color="C2", ls=":", lw=1, label=rf"$\beta_{{min}} = {beta_min:g}$")
    ax.set_xlabel("cluster index")
    ax.set_ylabel(r"robustness margin $\beta_k = 1/\sup_\omega \mu$")
    ax.set_title("Robust stability and performance margin per cluster")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    _save(fig, path)


_COORD_LABELS = ("z [m]", r"$\phi$ [rad]", r"$\theta$ [rad]", r"$\psi$ [rad]", r"$\varepsilon_1$ [rad]", r"$\varepsilon_2$ [rad]")
_COORD_NAMES = ("z", "phi", "theta", "psi", "eps1", "eps2")


def _mark_switches(ax, switch_times) -> None:
    for i, ts in enumerate(switch_times):
        ax.axvline(ts, color="0.5", ls=":", lw=1, label="payload switch" if i == 0 else None)


def tracking_figure(path: Path, t, q, q_des, switch_times, controller: str) -> None:
    """Paper Fig. 8: actual and desired trajectories of all six coordinates."""
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True)
    for j, ax in enumerate(axes.T.ravel()):
        ax.plot(t, q_des[:, j], color="k", lw=1.2, ls="--", label="desired")
        ax.plot(t, q[:, j], color="C0", lw=1.0, label="actual")
        _mark_switches(ax, [s for s in switch_times if s > 0])
        ax.set_ylabel(_COORD_LABELS[j])
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=8, loc="upper right")
    fig.suptitle(f"Trajectory tracking ({controller} controller)")
    _save(fig, path)


def clusters_figure(path: Path, t, active, switch_times, n_switches: int, n_unique: int) -> None:
    """Paper Fig. 9: active (nearest) cluster index over time."""
    fig, ax = plt.subplots(figsize=(9, 3.8))
    ax.step(t, active, where="post", lw=0.8, color="C0", label="top-1 cluster")
    _mark_switches(ax, [s for s in switch_times if s > 0])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("active cluster index")
    ax.set_title(f"Active cluster over time: {n_switches} switches, {n_unique} unique clusters")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    _save(fig, path)


def rmse_figure(path: Path, names, rmse) -> None:
    """Paper Fig. 10: RMSE by state for every controller run, side by side (log scale)."""
    rmse = np.atleast_2d(np.asarray(rmse, float))
    x = np.arange(6)
    width = 0.8 / max(1, len(names))
    fig, ax = plt.subplots(figsize=(9, 4.2))
    floor = max(np.max(rmse) * 1e-6, 1e-300)  # log axis: tinier values get a label instead of a bar
    for i, name in enumerate(names):
        xi = x + (i - (len(names) - 1) / 2) * width
        ax.bar(xi, np.maximum(rmse[i], floor), width, label=name)
        for xx, v in zip(xi, rmse[i]):
            if v < floor:
                ax.text(xx, floor * 1.5, f"<{floor:.0e}", rotation=90, ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, [f"{n}\n[{'m' if n == 'z' else 'rad'}]" for n in _COORD_NAMES])
    ax.set_yscale("log")
    ax.set_ylim(bottom=floor)
    ax.set_ylabel("RMSE (log scale)")
    ax.set_title("Tracking RMSE by state")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y", which="both")
    _save(fig, path)


def validation_figure(path: Path, beta_tune, beta_dense, mc_rmse, mc_max) -> None:
    """Dense-grid beta against tune's beta, and the Monte Carlo error distribution."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    a1.loglog(beta_tune, beta_dense, ".", ms=4, label="clusters")
    lim = [min(np.min(beta_tune), np.min(beta_dense)) * 0.9, max(np.max(beta_tune), np.max(beta_dense)) * 1.1]
    a1.loglog(lim, lim, "k--", lw=1, label="equal")
    a1.axhline(1.0, color="C3", lw=0.8, ls=":", label=r"$\beta = 1$")
    a1.set_xlabel(r"$\beta$ from tune (search + dense final grid)")
    a1.set_ylabel(r"$\beta$ recomputed (10x grid, general $\mu$ routine)")
    a1.set_title("Robustness margin recheck")
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3, which="both")
    ok = np.isfinite(mc_rmse).all(axis=1)
    if ok.any():
        a2.boxplot([mc_rmse[ok, j] for j in range(6)], tick_labels=list(_COORD_NAMES))
        a2.plot(np.arange(1, 7), np.nanmax(mc_max[ok], axis=0), "v", color="C3", label="max |error| over runs")
        a2.set_yscale("log")
        a2.legend(fontsize=8)
    a2.set_ylabel("per-run RMSE [m or rad] (log)")
    a2.set_title(f"Closed-loop Monte Carlo ({int(ok.sum())} of {len(mc_rmse)} runs finished)")
    a2.grid(alpha=0.3, which="both", axis="y")
    _save(fig, path)
