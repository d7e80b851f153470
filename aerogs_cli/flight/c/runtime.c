/* aerogs runtime library: the flight law (aerogs_law.c, unchanged) plus what the Python
 * package needs around it -- batched steps, computed torque, and the closed loop
 * (plant RK4 on the generated M and N, or ABA over the design's model tables; law at the
 * control rate).  Not flight code:
 * it uses clock_gettime for the per-step compute time.
 *
 * Built once per precision and size AEROGS_N (-DAEROGS_N=n; 6 by default): arrays of
 * states are rows of n values.  The paper airframe's generated dynamics (dynamics.inc)
 * exist for n = 6 only; every other airframe flies its model tables. */
#define _POSIX_C_SOURCE 199309L
#define AEROGS_WITH_MASS_BIAS
#define AEROGS_WITH_RBD
#define AEROGS_WITH_COMPUTED_TORQUE
#define AEROGS_ROTORS_MAX 8
#include <time.h>

#include "aerogs_law.c"

#define AG_ROTORS(d) ((d)->n_rotors > 0 ? (d)->n_rotors : 4)

size_t ag_state_size(void) { return sizeof(aerogs_state); }
size_t ag_real_size(void) { return sizeof(aerogs_real); }
int ag_dof(void) { return AEROGS_N; }

/* samples visited by the last lookup, the largest so far, exhaustive scans */
void ag_state_diagnostics(const aerogs_state *st, long out[3])
{
    out[0] = st->visited;
    out[1] = st->visited_max;
    out[2] = st->exhaustive;
}

/* n vehicles, one step each; row b uses states[b] (contiguous; law_only: states[0]),
 * arrays row-major */
void ag_step_rows(const aerogs_design *d, aerogs_state *states, int n, const aerogs_real *q,
                  const aerogs_real *qd, const aerogs_real *q_des, const aerogs_real *qd_des,
                  const aerogs_real *qdd_des, const aerogs_real *payload, int law_only,
                  aerogs_real *thrust, aerogs_real *u, aerogs_real *Q, long long *cluster,
                  aerogs_real *weight, unsigned char *saturated)
{
    int b, i;
    for (b = 0; b < n; ++b) {
        aerogs_output out;
        const long r6 = (long)AEROGS_N * b;
        if (law_only && d->law == AEROGS_LAW_COMPUTED_TORQUE) {
            ag_computed_torque_law(d, q + r6, qd + r6, q_des + r6, qd_des + r6, qdd_des + r6, payload + 4L * b,
                                   out.Q);
        } else if (law_only) { /* no filter: one working state serves every row */
            aerogs_law(d, &states[0], q + r6, qd + r6, q_des + r6, qd_des + r6, qdd_des + r6,
                       payload + 4L * b, &out);
        } else {
            aerogs_step_design(d, &states[b], q + r6, qd + r6, q_des + r6, qd_des + r6,
                               qdd_des + r6, payload + 4L * b, &out);
            for (i = 0; i < AG_ROTORS(d); ++i) {
                thrust[(long)AG_ROTORS(d) * b + i] = out.thrust[i];
            }
            for (i = 0; i < AEROGS_N; ++i) {
                u[r6 + i] = out.u[i];
            }
            saturated[b] = (unsigned char)out.saturated;
        }
        for (i = 0; i < AEROGS_N; ++i) {
            Q[r6 + i] = out.Q[i];
        }
        for (i = 0; i < d->k; ++i) {
            cluster[(long)d->k * b + i] = out.cluster[i];
            weight[(long)d->k * b + i] = out.weight[i];
        }
    }
}

#if AEROGS_N == 6
/* exact computed torque: Q = M(q) (qdd_des + kd e_dot + kp e) + N(q, qd), declared payload
 * (the paper airframe's generated dynamics) */
void ag_computed_torque(const aerogs_real params[12], aerogs_real kp, aerogs_real kd,
                        const aerogs_real q[6], const aerogs_real qd[6], const aerogs_real q_des[6],
                        const aerogs_real qd_des[6], const aerogs_real qdd_des[6],
                        const aerogs_real payload[4], aerogs_real Q[6])
{
    aerogs_real p[16], M[36], N[6], y[6];
    int i, j;
    ag_pack_params(params, payload, p);
    ag_mass_matrix(q, p, M);
    ag_bias_forces(q, qd, p, N);
    for (i = 0; i < 6; ++i) {
        y[i] = qdd_des[i] + kd * (qd_des[i] - qd[i]) + kp * (q_des[i] - q[i]);
    }
    for (i = 0; i < 6; ++i) {
        aerogs_real s = AG_LIT(0.0);
        for (j = 0; j < 6; ++j) {
            s += M[6 * i + j] * y[j];
        }
        Q[i] = s + N[i];
    }
}

#endif /* AEROGS_N == 6 */

/* Q = B(q) u */
static void ag_generalized_force(const aerogs_real q[AEROGS_N], const aerogs_real u[AEROGS_N], aerogs_real Q[AEROGS_N])
{
    const aerogs_real sp = AG_SIN(q[1]), cp = AG_COS(q[1]), st = AG_SIN(q[2]), ct = AG_COS(q[2]);
    int i;
    Q[0] = cp * ct * u[0];
    Q[1] = u[1];
    Q[2] = cp * u[2] - sp * u[3];
    Q[3] = -st * u[1] + sp * ct * u[2] + cp * ct * u[3];
    for (i = 4; i < AEROGS_N; ++i) {
        Q[i] = u[i];
    }
}

#if AEROGS_N == 6
/* forward dynamics: M(q) qdd = Q - N(q, qd) by Cholesky; returns 0 if M is not SPD */
static int ag_forward_dynamics(const aerogs_real p[16], const aerogs_real q[6],
                               const aerogs_real qd[6], const aerogs_real Q[6], aerogs_real qdd[6])
{
    aerogs_real M[36], N[6], L[36], y[6];
    int i, j, m;
    ag_mass_matrix(q, p, M);
    ag_bias_forces(q, qd, p, N);
    for (i = 0; i < 6; ++i) {
        for (j = 0; j <= i; ++j) {
            aerogs_real s = M[6 * i + j];
            for (m = 0; m < j; ++m) {
                s -= L[6 * i + m] * L[6 * j + m];
            }
            if (i == j) {
                if (!(s > AG_LIT(0.0))) {
                    return 0;
                }
                L[6 * i + i] = AG_SQRT(s);
            } else {
                L[6 * i + j] = s / L[6 * j + j];
            }
        }
    }
    for (i = 0; i < 6; ++i) {
        aerogs_real s = Q[i] - N[i];
        for (m = 0; m < i; ++m) {
            s -= L[6 * i + m] * y[m];
        }
        y[i] = s / L[6 * i + i];
    }
    for (i = 5; i >= 0; --i) {
        aerogs_real s = y[i];
        for (m = i + 1; m < 6; ++m) {
            s -= L[6 * m + i] * qdd[m];
        }
        qdd[i] = s / L[6 * i + i];
    }
    return 1;
}
#endif /* AEROGS_N == 6 */

/* the plant's accelerations: ABA over the model tables if `model` is given (p[12..15]
 * the payload), else the generated M, N and a Cholesky solve */
static void ag_acc(const aerogs_model *model, const aerogs_real p[16], const aerogs_real x[AEROGS_N],
                   const aerogs_real v[AEROGS_N], const aerogs_real u[AEROGS_N], const aerogs_real dist[AEROGS_N],
                   aerogs_real a[AEROGS_N])
{
    aerogs_real Q[AEROGS_N];
    int i;
    ag_generalized_force(x, u, Q);
    for (i = 0; i < AEROGS_N; ++i) {
        Q[i] += dist[i];
    }
    if (model) {
        aerogs_aba(model, p + 12, x, v, Q, a);
        return;
    }
#if AEROGS_N == 6
    if (ag_forward_dynamics(p, x, v, Q, a)) {
        return;
    }
#endif
    for (i = 0; i < AEROGS_N; ++i) { /* M not SPD, or no model (not a design this build flies) */
        a[i] = AG_LIT(0.0) / AG_LIT(0.0);
    }
}

/* fixed-step RK4 over `steps` steps of h with u held (the Pinocchio plant's scheme) */
static void ag_rk4(const aerogs_model *model, const aerogs_real p[16], aerogs_real x[AEROGS_N], aerogs_real v[AEROGS_N],
                   const aerogs_real u[AEROGS_N], const aerogs_real dist[AEROGS_N], aerogs_real h, int steps)
{
    aerogs_real k1v[AEROGS_N], k2q[AEROGS_N], k2v[AEROGS_N], k3q[AEROGS_N], k3v[AEROGS_N], k4q[AEROGS_N],
        k4v[AEROGS_N], xt[AEROGS_N];
    int s, i;
    for (s = 0; s < steps; ++s) {
        ag_acc(model, p, x, v, u, dist, k1v);
        for (i = 0; i < AEROGS_N; ++i) {
            k2q[i] = v[i] + AG_LIT(0.5) * h * k1v[i];
            xt[i] = x[i] + AG_LIT(0.5) * h * v[i];
        }
        ag_acc(model, p, xt, k2q, u, dist, k2v);
        for (i = 0; i < AEROGS_N; ++i) {
            k3q[i] = v[i] + AG_LIT(0.5) * h * k2v[i];
            xt[i] = x[i] + AG_LIT(0.5) * h * k2q[i];
        }
        ag_acc(model, p, xt, k3q, u, dist, k3v);
        for (i = 0; i < AEROGS_N; ++i) {
            k4q[i] = v[i] + h * k3v[i];
            xt[i] = x[i] + h * k3q[i];
        }
        ag_acc(model, p, xt, k4q, u, dist, k4v);
        for (i = 0; i < AEROGS_N; ++i) {
            x[i] = x[i] + (h / AG_LIT(6.0)) * (v[i] + AG_LIT(2.0) * k2q[i] + AG_LIT(2.0) * k3q[i] + k4q[i]);
            v[i] = v[i] + (h / AG_LIT(6.0)) * (k1v[i] + AG_LIT(2.0) * k2v[i] + AG_LIT(2.0) * k3v[i] + k4v[i]);
        }
    }
}

#if AEROGS_N == 6
/* the generated paper plant (kept for callers of the original interface) */
void ag_integrate(const aerogs_real p[16], aerogs_real x[6], aerogs_real v[6], const aerogs_real u[6],
                  const aerogs_real dist[6], aerogs_real h, int steps)
{
    ag_rk4(0, p, x, v, u, dist, h, steps);
}
#endif

/* the plant of one design: its model tables, or the generated dynamics */
void ag_integrate_design(const aerogs_design *d, const aerogs_real payload[4], aerogs_real x[AEROGS_N],
                         aerogs_real v[AEROGS_N], const aerogs_real u[AEROGS_N], const aerogs_real dist[AEROGS_N],
                         aerogs_real h, int steps)
{
    aerogs_real p[16];
    ag_pack_params(d->params, payload, p);
    ag_rk4(d->model, p, x, v, u, dist, h, steps);
}

static double ag_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Benchmark: mean seconds per call over `reps` passes of n states (row-major arrays).
 * what: 0 full step (filter, lookup, law, actuation), 1 lookup alone, 2 law and
 * actuation with the clusters fixed (no lookup), 3 computed torque with filter and
 * actuation, 4 one RK4 step of the plant (true payload = payload rows, u = q_des rows
 * as inputs).  The sum of outputs is returned in *checksum so nothing is optimised out. */
double ag_bench(const aerogs_design *d, aerogs_state *st, int what, int n, int reps, const aerogs_real *q,
                const aerogs_real *qd, const aerogs_real *q_des, const aerogs_real *qd_des,
                const aerogs_real *qdd_des, const aerogs_real *payload, aerogs_real ct_kp, aerogs_real ct_kd,
                aerogs_real h, double *checksum)
{
    double t0, sum = 0.0;
    int r, b, i;
    aerogs_output out;
    aerogs_real sched[AEROGS_SCHEDULE];
    aerogs_reset(st);
    for (i = 0; i < AEROGS_ROTORS_MAX; ++i) {
        out.thrust[i] = AG_LIT(0.0);
    }
    if (what == 2) { /* clusters of the first state, fixed */
        aerogs_law(d, st, q, qd, q_des, qd_des, qdd_des, payload, &out);
    }
    t0 = ag_now();
    for (r = 0; r < reps; ++r) {
        for (b = 0; b < n; ++b) {
            const long r6 = (long)AEROGS_N * b;
            const aerogs_real *pay = payload + 4L * b;
            if (what == 0) {
                aerogs_step_design(d, st, q + r6, qd + r6, q_des + r6, qd_des + r6, qdd_des + r6, pay, &out);
                sum += out.thrust[0];
            } else if (what == 1) {
                for (i = 0; i < AEROGS_JOINTS; ++i) {
                    sched[i] = q[r6 + 4 + i];
                }
                for (i = 0; i < AEROGS_N; ++i) {
                    sched[AEROGS_JOINTS + i] = qd[r6 + i];
                }
                for (i = 0; i < 4; ++i) {
                    sched[AEROGS_JOINTS + AEROGS_N + i] = pay[i];
                }
                aerogs_lookup(d, st, sched, out.cluster, out.distance, out.weight);
                sum += out.weight[0];
            } else if (what == 2) {
                for (i = 0; i < AEROGS_N; ++i) {
                    st->qd_filtered[i] += d->alpha * (qd[r6 + i] - st->qd_filtered[i]);
                }
                ag_blend_law(d, q + r6, st->qd_filtered, q_des + r6, qd_des + r6, qdd_des + r6, pay, 0, &out);
                aerogs_actuate(d, q + r6, &out);
                sum += out.thrust[0];
            } else if (what == 3) {
                aerogs_design dc = *d;
                dc.ct_kp = ct_kp;
                dc.ct_kd = ct_kd;
                for (i = 0; i < AEROGS_N; ++i) {
                    st->qd_filtered[i] += d->alpha * (qd[r6 + i] - st->qd_filtered[i]);
                }
                ag_computed_torque_law(&dc, q + r6, st->qd_filtered, q_des + r6, qd_des + r6, qdd_des + r6, pay,
                                       out.Q);
                aerogs_actuate(d, q + r6, &out);
                sum += out.thrust[0];
            } else {
                aerogs_real x[AEROGS_N], v[AEROGS_N];
                for (i = 0; i < AEROGS_N; ++i) {
                    x[i] = q[r6 + i];
                    v[i] = qd[r6 + i];
                }
                ag_integrate_design(d, pay, x, v, q_des + r6, qd_des + r6, h, 1);
                sum += x[0];
            }
        }
    }
    *checksum = sum;
    return (ag_now() - t0) / ((double)reps * (double)n);
}

/* Benchmark of the rigid-body algorithms: mean seconds per call over `reps` passes of n
 * states (rows of `nv` values; payload rows of 4).  what: 0 N by RNEA, 1 G by RNEA, 2 M by
 * CRBA, 3 qdd by ABA, 4 qdd by CRBA + RNEA + Cholesky (all over the tables m); 10-13 the
 * same quantities from the generated paper dynamics (params p[12]; 13: M, N, Cholesky). */
double ag_bench_rbd(const aerogs_model *m, const aerogs_real p12[12], int what, int n, int reps, int nv,
                    const aerogs_real *q, const aerogs_real *qd, const aerogs_real *tau, const aerogs_real *payload,
                    double *checksum)
{
    aerogs_real out[AEROGS_NV_MAX * AEROGS_NV_MAX], p[16];
    double t0, sum = 0.0;
    int r, b, i;
    for (i = 0; i < 12; ++i) {
        p[i] = p12[i];
    }
    t0 = ag_now();
    for (r = 0; r < reps; ++r) {
        for (b = 0; b < n; ++b) {
            const aerogs_real *x = q + (long)nv * b, *v = qd + (long)nv * b, *f = tau + (long)nv * b;
            const aerogs_real *pay = payload + 4L * b;
            switch (what) {
            case 0: aerogs_bias(m, pay, x, v, out); break;
            case 1: aerogs_gravity(m, pay, x, out); break;
            case 2: aerogs_crba(m, pay, x, out); break;
            case 3: aerogs_aba(m, pay, x, v, f, out); break;
            case 4: {
                aerogs_real M[AEROGS_NV_MAX * AEROGS_NV_MAX], N[AEROGS_NV_MAX], L[AEROGS_NV_MAX * AEROGS_NV_MAX];
                int j, k, c;
                aerogs_crba(m, pay, x, M);
                aerogs_bias(m, pay, x, v, N);
                for (j = 0; j < nv; ++j) {
                    for (k = 0; k <= j; ++k) {
                        aerogs_real s = M[nv * j + k];
                        for (c = 0; c < k; ++c) {
                            s -= L[nv * j + c] * L[nv * k + c];
                        }
                        L[nv * j + k] = j == k ? AG_SQRT(s) : s / L[nv * k + k];
                    }
                }
                for (j = 0; j < nv; ++j) {
                    aerogs_real s = f[j] - N[j];
                    for (c = 0; c < j; ++c) {
                        s -= L[nv * j + c] * out[c];
                    }
                    out[j] = s / L[nv * j + j];
                }
                for (j = nv - 1; j >= 0; --j) {
                    aerogs_real s = out[j];
                    for (c = j + 1; c < nv; ++c) {
                        s -= L[nv * c + j] * out[c];
                    }
                    out[j] = s / L[nv * j + j];
                }
                break;
            }
            default:
#if AEROGS_N == 6
                for (i = 0; i < 4; ++i) {
                    p[12 + i] = pay[i];
                }
                if (what == 10) {
                    ag_bias_forces(x, v, p, out);
                } else if (what == 11) {
                    ag_gravity(x, p, out);
                } else if (what == 12) {
                    ag_mass_matrix(x, p, out);
                } else {
                    ag_forward_dynamics(p, x, v, f, out);
                }
#else
                out[0] = AG_LIT(0.0); /* no generated dynamics at this n */
#endif
            }
            sum += out[0];
        }
    }
    *checksum = sum;
    return (ag_now() - t0) / ((double)reps * (double)n);
}

#ifndef AEROGS_FLOAT
typedef struct {
    int n_steps;              /* control steps */
    int substeps;             /* RK4 steps per control step */
    double h;                 /* RK4 step, s */
    int delay_steps;          /* measurement delay, control steps */
    double divergence_error;  /* m or rad */
    int law;                  /* 0: the design's law, 1: computed torque */
    double ct_kp, ct_kd;      /* computed-torque gains */
    int k_log;                /* columns of the cluster log */
} ag_sim_config;

/* One scenario in closed loop (the Python loop of aerogs_cli.simulation.simulator, step
 * for step).  Returns the number of control steps logged; *failed = 1 if the state after
 * the last logged step (x_end = [q, qd]) is non-finite or off the reference by more
 * than divergence_error. */
int ag_simulate(const aerogs_design *d, aerogs_state *st, const ag_sim_config *c,
                const double *q0, const double *qd0, const double *q_des, const double *qd_des,
                const double *qdd_des, const double *pay_true, const double *pay_decl,
                const double *dist, const double *noise_q, const double *noise_qd,
                double *log_q, double *log_qd, double *log_u, double *log_Q, double *log_thrust,
                long long *log_nb, double *log_w, unsigned char *log_sat, double *log_ct,
                double *x_end, int *failed)
{
    enum { n = AEROGS_N };
    double x[AEROGS_N], v[AEROGS_N];
    int i, j;
    aerogs_design dl = *d; /* the law this run flies */
    if (c->law) {
        dl.law = AEROGS_LAW_COMPUTED_TORQUE;
        dl.ct_kp = c->ct_kp;
        dl.ct_kd = c->ct_kd;
    }
    aerogs_reset(st);
    *failed = 0;
    for (j = 0; j < n; ++j) {
        x[j] = q0[j];
        v[j] = qd0[j];
    }
    for (i = 0; i < c->n_steps; ++i) {
        aerogs_output out;
        double mq[AEROGS_N], mqd[AEROGS_N], t0, worst = 0.0;
        int m = i - c->delay_steps, finite = 1;
        const long r6 = (long)n * i;
        if (m < 0) {
            m = 0;
        }
        for (j = 0; j < n; ++j) {
            log_q[r6 + j] = x[j];
            log_qd[r6 + j] = v[j];
        }
        for (j = 0; j < n; ++j) {
            mq[j] = log_q[(long)n * m + j] + noise_q[(long)n * m + j];
            mqd[j] = log_qd[(long)n * m + j] + noise_qd[(long)n * m + j];
        }
        t0 = ag_now();
        aerogs_step_design(&dl, st, mq, mqd, q_des + r6, qd_des + r6, qdd_des + r6, pay_decl + 4L * i, &out);
        log_ct[i] = ag_now() - t0;
        for (j = 0; j < n; ++j) {
            log_u[r6 + j] = out.u[j];
        }
        for (j = 0; j < AG_ROTORS(d); ++j) {
            log_thrust[(long)AG_ROTORS(d) * i + j] = out.thrust[j];
        }
        log_sat[i] = (unsigned char)out.saturated;
        ag_generalized_force(x, out.u, log_Q + r6);
        if (c->law == 0) {
            for (j = 0; j < c->k_log && j < d->k; ++j) {
                log_nb[(long)c->k_log * i + j] = out.cluster[j];
                log_w[(long)c->k_log * i + j] = out.weight[j];
            }
        }
        ag_integrate_design(d, pay_true + 4L * i, x, v, out.u, dist + r6, c->h, c->substeps);
        for (j = 0; j < n; ++j) {
            const double e = fabs(x[j] - q_des[r6 + n + j]);
            if (!(x[j] - x[j] == 0.0) || !(v[j] - v[j] == 0.0)) {
                finite = 0;
            }
            if (e > worst) {
                worst = e;
            }
        }
        for (j = 0; j < n; ++j) {
            x_end[j] = x[j];
            x_end[n + j] = v[j];
        }
        if (!finite || worst > c->divergence_error) {
            *failed = 1;
            return i + 1;
        }
    }
    return c->n_steps;
}
#endif /* AEROGS_FLOAT */
