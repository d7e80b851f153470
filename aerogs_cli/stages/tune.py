"""``tune``: robust PD gains for every cluster and for the one global model -> gains.h5, beta.png."""

from __future__ import annotations

import hashlib

import numpy as np

from ..artifacts import Dataset
from ..core.config import config_to_json
from ..design.formulations import formulation as get_formulation
from ..pipeline import Context, StageOutput, StageSpec, register


def build(ctx: Context) -> StageOutput:
    # heavy imports here, so that `aerogs --help` and `status` start fast
    from ..plots.figures import beta_figure
    from ..design.tuning import GLOBAL_SEED_OFFSET, certified_mu, effort_weight, make_problem, nominal_inertia, tune
    from ..design.tuning.checkpoint import Checkpoints
    t = ctx.cfg.tune
    c, b = ctx.input("cluster"), ctx.input("bound")
    formulation = str(b.attrs["formulation"])
    gm, ga = b["gamma_m"], b["gamma_a"]
    K = len(gm)
    M_hat = nominal_inertia(c["M_hat"], b["nominal_scale"])
    problem = make_problem(t, gm, ga, effort_weight(M_hat, formulation))
    key = hashlib.sha256(
        (config_to_json(t) + b.content_sha256 + c.content_sha256).encode()
    ).hexdigest()
    ckpt_root = ctx.artifacts_dir / ".checkpoints"
    res = tune(t, problem, checkpoint_root=ckpt_root, key=key, progress=ctx.report, executor=ctx.executor)
    f = res.final
    # the reported mu is a proven bound over every frequency (the search's is a grid value)
    cert = certified_mu(problem, res.Kp, res.Kd)
    mu = cert.upper
    beta = np.where(mu > 0, 1.0 / mu, np.inf)
    # one global model (K = 1, bounds.h5 global/*) for the comparison controller: same GA, own seed
    M_glob = nominal_inertia(b["global/M_hat"], b["global/nominal_scale"])
    t1 = t.model_copy(update={"seed": t.seed + GLOBAL_SEED_OFFSET, "n_jobs": 1})
    p1 = make_problem(t1, b["global/gamma_m"], b["global/gamma_a"], effort_weight(M_glob, formulation))
    res1 = tune(t1, p1)
    cert1 = certified_mu(p1, res1.Kp, res1.Kd)
    mu1 = cert1.upper
    beta1 = np.where(mu1 > 0, 1.0 / mu1, np.inf)
    caps = _blend_caps(M_hat, c, b, res.Kp, res.Kd, formulation, t)
    uncertifiable = np.flatnonzero(gm >= 1.0)
    failing = np.flatnonzero(beta < t.beta_min)
    datasets = {
        "Kp": Dataset(res.Kp, "1/s^2", f"proportional gains, diagonal in the {formulation} coordinates"),
        "Kd": Dataset(res.Kd, "1/s", f"derivative gains, diagonal in the {formulation} coordinates"),
        "mu": Dataset(mu, "1", "proven upper bound of sup over all frequencies of the structured singular value"),
        "mu_attained": Dataset(cert.lower, "1", "largest mu attained at a frequency (mu_attained <= sup <= mu)"),
        "beta": Dataset(beta, "1", "robustness margin 1/mu"),
        "beta_stability": Dataset(f.beta_stability, "1", "stability-only margin 1/(gamma_m sup max|a_i|)"),
        "rmse": Dataset(f.rmse, "x units (unit step)", f"unit-step RMSE of the nominal loop over {t.horizon} s"),
        "effort": Dataset(f.effort, "1", f"mean ||tau||^2 divided by the reference design's (wn = {t.reference_wn} rad/s)"),
        "effort_raw": Dataset(f.effort_raw, "N^2 | N^2 m^2", "mean ||tau||^2 over the step response"),
        "J": Dataset(f.J, "1", "scalar fitness a1 rmse/rmse_ref + a2 effort + a3 max(0, mu - 1/beta_min)"),
        "M_nominal": Dataset(M_hat, "kg | kg m | kg m^2", "nominal inertia used by the controller (M_hat * nominal_scale)"),
        "history": Dataset(res.history, "1", "best J per generation and cluster"),
        "blend_cap": Dataset(caps.cap, "1", "largest weight the other blended clusters may carry when this cluster is the nearest (proven, robust.blend)"),
        "blend_ratio": Dataset(caps.ratio, "1", "proven bound of the blend's residual effect on the error over e_tol at blend_cap (< 1 where the cap is > 0)"),
        "blend_ratio_alone": Dataset(caps.ratio_alone, "1", "the same bound for the cluster alone"),
        "global/Kp": Dataset(res1.Kp, "1/s^2", f"one global model (K = 1): proportional gains ({formulation} coordinates)"),
        "global/Kd": Dataset(res1.Kd, "1/s", f"one global model (K = 1): derivative gains ({formulation} coordinates)"),
        "global/mu": Dataset(mu1, "1", "one global model: proven upper bound of sup over all frequencies of mu"),
        "global/beta": Dataset(beta1, "1", "one global model: robustness margin 1/mu"),
    }
    for name, (values, units, text) in get_formulation(formulation).gain_datasets(M_hat, t.e_tol).items():
        datasets[name] = Dataset(values, units, text)
    attrs = {
        "T": t.T,
        "e_tol": t.e_tol,
        "beta_min": t.beta_min,
        "method": t.method,
        "formulation": formulation,
        "n_certified": int((beta >= t.beta_min).sum()),
        "n_uncertifiable": int(len(uncertifiable)),
        "blend_certificate": "passivity and box bound over every weight vector" if caps.applicable
        else "not applicable (q-space gains not symmetric positive definite): every cluster flies alone",
        "resumed_chunks": int(res.resumed_chunks),  # volatile: not part of the content
    }
    q = lambda x: f"{np.min(x):.3g} / {np.median(x):.3g} / {np.max(x):.3g}"  # noqa: E731
    summary = [
        ("clusters / method / formulation", f"{K} / {t.method} / {formulation}"),
        (f"certified (beta >= {t.beta_min:g})", f"{int((beta >= t.beta_min).sum())} of {K}"),
        ("cannot be certified (gamma_m >= 1)", f"{len(uncertifiable)}" + (f": {_list(uncertifiable)}" if len(uncertifiable) else "")),
        ("beta min / median / max", q(beta)),
        ("stability-only margin min / median / max", q(f.beta_stability)),
        ("median step RMSE / effort (vs reference)", f"{np.median(f.rmse):.3g} / {np.median(f.effort):.3g}"),
        ("one global model (K = 1): beta", f"{beta1[0]:.3g}"),
        ("blend cap (others' weight, proven) min / median / max", q(caps.cap) + f"; {int((caps.cap >= 1).sum())} blend freely, "
         f"{int((caps.cap == 0).sum())} fly alone"),
        ("Kp range / Kd range", f"{res.Kp.min():.3g}..{res.Kp.max():.3g} / {res.Kd.min():.3g}..{res.Kd.max():.3g}"),
    ]  # fmt: skip
    if res.resumed_chunks:
        summary.append(("resumed from checkpoint", f"{res.resumed_chunks} chunks"))
    failures = []
    if len(failing):
        failures.append(f"{len(failing)} of {K} clusters have beta < {t.beta_min:g}: {_list(failing)}")
    figures = {"beta.png": lambda p: beta_figure(p, beta, t.beta_min, gm < 1.0)}
    return StageOutput(
        datasets=datasets, attrs=attrs, seed=t.seed, summary=summary, failures=failures, figures=figures,
        after_write=Checkpoints(ckpt_root, key).clear,  # checkpoints are needed until the artifact exists
        volatile_attrs=("resumed_chunks",),
    )  # fmt: skip


def _blend_caps(M_hat, c, b, Kp, Kd, formulation: str, t):
    """The certified cap on the blend's other weights per cluster (:mod:`aerogs_cli.robust.blend`)."""
    from ..design.constants import ControllerDesign
    from ..design.formulations import bias_model
    from ..robust.blend import blend_caps, pair_spectra, symmetric_gains

    N_hat = bias_model(str(b.attrs["bias"])).nominal_bias(c["N_hat"], c["N_hat_velocity"])
    d = ControllerDesign.from_gains(M_hat, N_hat, Kp, Kd, formulation=formulation, gravity_online=True)
    sp = pair_spectra(d.M_hat, d.Kp_q, d.Kd_q, d.N_hat) if symmetric_gains(d.Kp_q, d.Kd_q) else None
    return blend_caps(sp, b["gamma_m"], b["gamma_a"], t.T, t.e_tol)


def _list(idx, n: int = 12) -> str:
    s = ", ".join(str(int(i)) for i in idx[:n])
    return s + (f", ... ({len(idx)} in all)" if len(idx) > n else "")


SPEC = register(
    StageSpec(
        name="tune",
        filename="gains.h5",
        sections=("tune",),
        ignore=("tune.n_jobs", "tune.chunk"),
        inputs=("cluster", "bound"),
        build=build,
        required_datasets=("Kp", "Kd", "mu", "beta", "beta_stability", "rmse", "effort", "J", "blend_cap",
                           "global/Kp", "global/Kd", "global/beta", "global/mu"),
        required_attrs=("T", "e_tol", "beta_min", "method", "formulation"),
        outputs=("beta.png",),
        description="tune a certified robust PD controller per cluster (exit 1 if any beta < beta_min)",
    )
)
