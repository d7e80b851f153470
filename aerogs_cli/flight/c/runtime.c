/* aerogs runtime library: the flight law (aerogs_law.c, unchanged) plus what the Python
 * package needs around it -- batched steps, computed torque, and the closed loop
 * (plant RK4 on the generated M and N, law at the control rate).  Not flight code:
 * it uses clock_gettime for the per-step compute time. */
#define _POSIX_C_SOURCE 199309L
#define AEROGS_WITH_MASS_BIAS
#include <time.h>

#include "aerogs_law.c"

size_t ag_state_size(void) { return sizeof(aerogs_state); }
size_t ag_real_size(void) { return sizeof(aerogs_real); }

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
        const long r6 = 6L * b;
        if (law_only) { /* no filter: one working state serves every row */
            aerogs_law(d, &states[0], q + r6, qd + r6, q_des + r6, qd_des + r6, qdd_des + r6,
                       payload + 4L * b, &out);
        } else {
            aerogs_step_design(d, &states[b], q + r6, qd + r6, q_des + r6, qd_des + r6,
                               qdd_des + r6, payload + 4L * b, &out);
            for (i = 0; i < 4; ++i) {
                thrust[4L * b + i] = out.thrust[i];
            }
            for (i = 0; i < 6; ++i) {
                u[r6 + i] = out.u[i];
            }
            saturated[b] = (unsigned char)out.saturated;
        }
        for (i = 0; i < 6; ++i) {
            Q[r6 + i] = out.Q[i];
        }
        for (i = 0; i < d->k; ++i) {
            cluster[(long)d->k * b + i] = out.cluster[i];
            weight[(long)d->k * b + i] = out.weight[i];
        }
    }
}

/* exact computed torque: Q = M(q) (qdd_des + kd e_dot + kp e) + N(q, qd), declared payload */
void ag_computed_torque(const aerogs_real params[12], aerogs_real kp, aerogs_real kd,
                        const aerogs_real q[6], const aerogs_real qd[6], const aerogs_real q_des[6],
                        const aerogs_real qd_des[6], const aerogs_real qdd_des[6],
                        const aerogs_real payload[4], aerogs_real Q[6])
{
    aerogs_real p[16], M[36], N[6], y[6];
    int i, j;
    for (i = 0; i < 12; ++i) {
        p[i] = params[i];
    }
    for (i = 0; i < 4; ++i) {
        p[12 + i] = payload[i];
    }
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

/* Q = B(q) u */
static void ag_generalized_force(const aerogs_real q[6], const aerogs_real u[6], aerogs_real Q[6])
{
    const aerogs_real sp = AG_SIN(q[1]), cp = AG_COS(q[1]), st = AG_SIN(q[2]), ct = AG_COS(q[2]);
    Q[0] = cp * ct * u[0];
    Q[1] = u[1];
    Q[2] = cp * u[2] - sp * u[3];
    Q[3] = -st * u[1] + sp * ct * u[2] + cp * ct * u[3];
    Q[4] = u[4];
    Q[5] = u[5];
}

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

static void ag_acc(const aerogs_real p[16], const aerogs_real x[6], const aerogs_real v[6],
                   const aerogs_real u[6], const aerogs_real dist[6], aerogs_real a[6])
{
    aerogs_real Q[6];
    int i;
    ag_generalized_force(x, u, Q);
    for (i = 0; i < 6; ++i) {
        Q[i] += dist[i];
    }
    if (!ag_forward_dynamics(p, x, v, Q, a)) {
        for (i = 0; i < 6; ++i) {
            a[i] = AG_LIT(0.0) / AG_LIT(0.0);
        }
    }
}

/* fixed-step RK4 over `steps` steps of h with u held (the Pinocchio plant's scheme) */
void ag_integrate(const aerogs_real p[16], aerogs_real x[6], aerogs_real v[6], const aerogs_real u[6],
                  const aerogs_real dist[6], aerogs_real h, int steps)
{
    aerogs_real k1v[6], k2q[6], k2v[6], k3q[6], k3v[6], k4q[6], k4v[6], xt[6];
    int s, i;
    for (s = 0; s < steps; ++s) {
        ag_acc(p, x, v, u, dist, k1v);
        for (i = 0; i < 6; ++i) {
            k2q[i] = v[i] + AG_LIT(0.5) * h * k1v[i];
            xt[i] = x[i] + AG_LIT(0.5) * h * v[i];
        }
        ag_acc(p, xt, k2q, u, dist, k2v);
        for (i = 0; i < 6; ++i) {
            k3q[i] = v[i] + AG_LIT(0.5) * h * k2v[i];
            xt[i] = x[i] + AG_LIT(0.5) * h * k2q[i];
        }
        ag_acc(p, xt, k3q, u, dist, k3v);
        for (i = 0; i < 6; ++i) {
            k4q[i] = v[i] + h * k3v[i];
            xt[i] = x[i] + h * k3q[i];
        }
        ag_acc(p, xt, k4q, u, dist, k4v);
        for (i = 0; i < 6; ++i) {
            x[i] = x[i] + (h / AG_LIT(6.0)) * (v[i] + AG_LIT(2.0) * k2q[i] + AG_LIT(2.0) * k3q[i] + k4q[i]);
            v[i] = v[i] + (h / AG_LIT(6.0)) * (k1v[i] + AG_LIT(2.0) * k2v[i] + AG_LIT(2.0) * k3v[i] + k4v[i]);
        }
    }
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
    aerogs_real sched[12];
    aerogs_reset(st);
    for (i = 0; i < 4; ++i) {
        out.thrust[i] = AG_LIT(0.0);
    }
    if (what == 2) { /* clusters of the first state, fixed */
        aerogs_law(d, st, q, qd, q_des, qd_des, qdd_des, payload, &out);
    }
    t0 = ag_now();
    for (r = 0; r < reps; ++r) {
        for (b = 0; b < n; ++b) {
            const long r6 = 6L * b;
            const aerogs_real *pay = payload + 4L * b;
            if (what == 0) {
                aerogs_step_design(d, st, q + r6, qd + r6, q_des + r6, qd_des + r6, qdd_des + r6, pay, &out);
                sum += out.thrust[0];
            } else if (what == 1) {
                for (i = 0; i < 2; ++i) {
                    sched[i] = q[r6 + 4 + i];
                }
                for (i = 0; i < 6; ++i) {
                    sched[2 + i] = qd[r6 + i];
                }
                for (i = 0; i < 4; ++i) {
                    sched[8 + i] = pay[i];
                }
                aerogs_lookup(d, st, sched, out.cluster, out.distance, out.weight);
                sum += out.weight[0];
            } else if (what == 2) {
                for (i = 0; i < 6; ++i) {
                    st->qd_filtered[i] += d->alpha * (qd[r6 + i] - st->qd_filtered[i]);
                }
                ag_blend(d, q + r6, st->qd_filtered, q_des + r6, qd_des + r6, qdd_des + r6, pay, &out);
                aerogs_actuate(d, q + r6, &out);
                sum += out.thrust[0];
            } else if (what == 3) {
                for (i = 0; i < 6; ++i) {
                    st->qd_filtered[i] += d->alpha * (qd[r6 + i] - st->qd_filtered[i]);
                }
                ag_computed_torque(d->params, ct_kp, ct_kd, q + r6, st->qd_filtered, q_des + r6, qd_des + r6,
                                   qdd_des + r6, pay, out.Q);
                aerogs_actuate(d, q + r6, &out);
                sum += out.thrust[0];
            } else {
                aerogs_real p[16], x[6], v[6];
                for (i = 0; i < 12; ++i) {
                    p[i] = d->params[i];
                }
                for (i = 0; i < 4; ++i) {
                    p[12 + i] = pay[i];
                }
                for (i = 0; i < 6; ++i) {
                    x[i] = q[r6 + i];
                    v[i] = qd[r6 + i];
                }
                ag_integrate(p, x, v, q_des + r6, qd_des + r6, h, 1);
                sum += x[0];
            }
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
    double x[6], v[6], p[16];
    int i, j;
    const double alpha = d->alpha;
    aerogs_reset(st);
    *failed = 0;
    for (j = 0; j < 6; ++j) {
        x[j] = q0[j];
        v[j] = qd0[j];
    }
    for (j = 0; j < 12; ++j) {
        p[j] = d->params[j];
    }
    for (i = 0; i < c->n_steps; ++i) {
        aerogs_output out;
        double mq[6], mqd[6], t0, worst = 0.0;
        int m = i - c->delay_steps, finite = 1;
        const long r6 = 6L * i;
        if (m < 0) {
            m = 0;
        }
        for (j = 0; j < 6; ++j) {
            log_q[r6 + j] = x[j];
            log_qd[r6 + j] = v[j];
        }
        for (j = 0; j < 6; ++j) {
            mq[j] = log_q[6L * m + j] + noise_q[6L * m + j];
            mqd[j] = log_qd[6L * m + j] + noise_qd[6L * m + j];
        }
        t0 = ag_now();
        if (c->law == 0) {
            aerogs_step_design(d, st, mq, mqd, q_des + r6, qd_des + r6, qdd_des + r6, pay_decl + 4L * i, &out);
        } else {
            if (!st->started) {
                for (j = 0; j < 6; ++j) {
                    st->qd_filtered[j] = mqd[j];
                }
                st->started = 1;
            } else {
                for (j = 0; j < 6; ++j) {
                    st->qd_filtered[j] += alpha * (mqd[j] - st->qd_filtered[j]);
                }
            }
            ag_computed_torque(d->params, c->ct_kp, c->ct_kd, mq, st->qd_filtered, q_des + r6, qd_des + r6,
                               qdd_des + r6, pay_decl + 4L * i, out.Q);
            aerogs_actuate(d, mq, &out);
        }
        log_ct[i] = ag_now() - t0;
        for (j = 0; j < 6; ++j) {
            log_u[r6 + j] = out.u[j];
        }
        for (j = 0; j < 4; ++j) {
            log_thrust[4L * i + j] = out.thrust[j];
        }
        log_sat[i] = (unsigned char)out.saturated;
        ag_generalized_force(x, out.u, log_Q + r6);
        if (c->law == 0) {
            for (j = 0; j < c->k_log && j < d->k; ++j) {
                log_nb[(long)c->k_log * i + j] = out.cluster[j];
                log_w[(long)c->k_log * i + j] = out.weight[j];
            }
        }
        for (j = 0; j < 4; ++j) {
            p[12 + j] = pay_true[4L * i + j];
        }
        ag_integrate(p, x, v, out.u, dist + r6, c->h, c->substeps);
        for (j = 0; j < 6; ++j) {
            const double e = fabs(x[j] - q_des[r6 + 6 + j]);
            if (!(x[j] - x[j] == 0.0) || !(v[j] - v[j] == 0.0)) {
                finite = 0;
            }
            if (e > worst) {
                worst = e;
            }
        }
        for (j = 0; j < 6; ++j) {
            x_end[j] = x[j];
            x_end[6 + j] = v[j];
        }
        if (!finite || worst > c->divergence_error) {
            *failed = 1;
            return i + 1;
        }
    }
    return c->n_steps;
}
#endif /* AEROGS_FLOAT */
