/* aerogs rigid-body algorithms over model tables: RNEA, CRBA, ABA.  See aerogs_rbd.h.
 *
 * Notation (Featherstone, "Rigid Body Dynamics Algorithms", ch. 5-7): joint i's transform
 * X_i = (R, t) maps its frame to its parent's (p_parent = R p + t) and is the placement
 * times the joint motion; motions (v, w) and forces (f, n) have their linear part first.
 * A rigid-body inertia is kept about the frame origin as (m, h = m c, I_O). */
#include "aerogs_rbd.h"
#include "aerogs_math.h"

#define RB_NV AEROGS_NV_MAX

/* a small helper inlined into its callers (a call costs more than its few products) */
#if defined(__GNUC__)
#define AG_RB_INLINE inline __attribute__((always_inline))
#else
#define AG_RB_INLINE inline
#endif

static void rb_cross(const aerogs_real a[3], const aerogs_real b[3], aerogs_real c[3])
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static aerogs_real rb_dot(const aerogs_real a[3], const aerogs_real b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* y = R x and y = R^T x, R row-major 3 x 3 */
static void rb_rot(const aerogs_real R[9], const aerogs_real x[3], aerogs_real y[3])
{
    int r;
    for (r = 0; r < 3; ++r) {
        y[r] = R[3 * r] * x[0] + R[3 * r + 1] * x[1] + R[3 * r + 2] * x[2];
    }
}

static void rb_rot_t(const aerogs_real R[9], const aerogs_real x[3], aerogs_real y[3])
{
    int c;
    for (c = 0; c < 3; ++c) {
        y[c] = R[c] * x[0] + R[3 + c] * x[1] + R[6 + c] * x[2];
    }
}

static void rb_mul3(const aerogs_real A[9], const aerogs_real B[9], aerogs_real C[9])
{
    int r, c;
    for (r = 0; r < 3; ++r) {
        for (c = 0; c < 3; ++c) {
            C[3 * r + c] = A[3 * r] * B[c] + A[3 * r + 1] * B[3 + c] + A[3 * r + 2] * B[6 + c];
        }
    }
}

/* B = R A R^T */
static void rb_conj3(const aerogs_real R[9], const aerogs_real A[9], aerogs_real B[9])
{
    int r, c;
    rb_mul3(R, A, B); /* B = R A (B is not A), then B = B R^T a row at a time, in place */
    for (r = 0; r < 3; ++r) {
        const aerogs_real t0 = B[3 * r], t1 = B[3 * r + 1], t2 = B[3 * r + 2];
        for (c = 0; c < 3; ++c) {
            B[3 * r + c] = t0 * R[3 * c] + t1 * R[3 * c + 1] + t2 * R[3 * c + 2];
        }
    }
}

static void rb_skew(const aerogs_real t[3], aerogs_real S[9])
{
    S[0] = AG_LIT(0.0);
    S[1] = -t[2];
    S[2] = t[1];
    S[3] = t[2];
    S[4] = AG_LIT(0.0);
    S[5] = -t[0];
    S[6] = -t[1];
    S[7] = t[0];
    S[8] = AG_LIT(0.0);
}

#define RB_R_IDENTITY 1 /* shape bits of a joint transform: R is exactly 1 */
#define RB_T_ZERO 2     /* t is exactly 0 */
#define RB_AXIS 4       /* with (shape >> 3) = k: R is a rotation about e_k */
#define RB_NEXT(k) ((k) == 2 ? 0 : (k) + 1) /* (k + 1) mod 3, without a division */
#define RB_PREV(k) ((k) == 0 ? 2 : (k) - 1) /* (k + 2) mod 3 */

/* B = R A R^T for R a rotation about e_k (R[k][k] = 1, zeros elsewhere in row and column k) */
static void rb_conj_axis(int k, const aerogs_real R[9], const aerogs_real A[9], aerogs_real B[9])
{
    const int i = RB_NEXT(k), j = RB_PREV(k);
    const aerogs_real ii = R[3 * i + i], ij = R[3 * i + j], ji = R[3 * j + i], jj = R[3 * j + j];
    int c;
    for (c = 0; c < 3; ++c) { /* B = R A (B is not A), then B = B R^T a row at a time, in place */
        B[3 * k + c] = A[3 * k + c];
        B[3 * i + c] = ii * A[3 * i + c] + ij * A[3 * j + c];
        B[3 * j + c] = ji * A[3 * i + c] + jj * A[3 * j + c];
    }
    for (c = 0; c < 3; ++c) {
        const aerogs_real ti = B[3 * c + i], tj = B[3 * c + j];
        B[3 * c + i] = ti * ii + tj * ij;
        B[3 * c + j] = ti * ji + tj * jj;
    }
}

/* B = R A R^T for a joint transform of the given shape */
static void rb_conj(int shape, const aerogs_real R[9], const aerogs_real A[9], aerogs_real B[9])
{
    int k;
    if (shape & RB_R_IDENTITY) {
        for (k = 0; k < 9; ++k) {
            B[k] = A[k];
        }
    } else if (shape & RB_AXIS) {
        rb_conj_axis(shape >> 3, R, A, B);
    } else {
        rb_conj3(R, A, B);
    }
}

/* the transform of joint i at coordinate x, whose sine and cosine (a revolute joint's; unused
 * for a prismatic one) are sx and cx: placement times joint motion; returns its shape bits
 * (RB_R_IDENTITY, RB_T_ZERO) so that the algorithms skip what is trivial */
static int rb_joint_build(const aerogs_model *m, int i, aerogs_real x, aerogs_real sx, aerogs_real cx, aerogs_real R[9],
                          aerogs_real t[3])
{
    const aerogs_real *Rm = m->rotation + 9 * i, *tm = m->translation + 3 * i, *a = m->axis + 3 * i;
    const int identity = m->flags[i] & AEROGS_PLACEMENT_IDENTITY;
    int k;
    if (m->kind[i] == AEROGS_JOINT_REVOLUTE) {
        /* Rodrigues: Rj = I + s [a]x + (1 - c) [a]x^2 */
        const aerogs_real s = sx, c = cx, v = AG_LIT(1.0) - c;
        aerogs_real *out = R;
        out[0] = c + v * a[0] * a[0];
        out[1] = v * a[0] * a[1] - s * a[2];
        out[2] = v * a[0] * a[2] + s * a[1];
        out[3] = v * a[0] * a[1] + s * a[2];
        out[4] = c + v * a[1] * a[1];
        out[5] = v * a[1] * a[2] - s * a[0];
        out[6] = v * a[0] * a[2] - s * a[1];
        out[7] = v * a[1] * a[2] + s * a[0];
        out[8] = c + v * a[2] * a[2];
        if (!identity) { /* R = Rm Rj in place, a column at a time (rb_mul3's sums) */
            for (k = 0; k < 3; ++k) {
                const aerogs_real b0 = R[k], b1 = R[3 + k], b2 = R[6 + k];
                R[k] = Rm[0] * b0 + Rm[1] * b1 + Rm[2] * b2;
                R[3 + k] = Rm[3] * b0 + Rm[4] * b1 + Rm[5] * b2;
                R[6 + k] = Rm[6] * b0 + Rm[7] * b1 + Rm[8] * b2;
            }
        }
        for (k = 0; k < 3; ++k) {
            t[k] = tm[k];
        }
        {
            int shape = (t[0] == AG_LIT(0.0) && t[1] == AG_LIT(0.0) && t[2] == AG_LIT(0.0)) ? RB_T_ZERO : 0;
            /* the tables' flags carry RB_AXIS | k << 3 for an identity placement about +-e_k */
            return shape | (m->flags[i] & ~AEROGS_PLACEMENT_IDENTITY);
        }
    } else {
        aerogs_real d[3], Rd[3];
        for (k = 0; k < 9; ++k) {
            R[k] = Rm[k];
        }
        for (k = 0; k < 3; ++k) {
            d[k] = a[k] * x;
        }
        if (identity) {
            for (k = 0; k < 3; ++k) {
                t[k] = tm[k] + d[k];
            }
        } else {
            rb_rot(Rm, d, Rd);
            for (k = 0; k < 3; ++k) {
                t[k] = tm[k] + Rd[k];
            }
        }
        return identity ? RB_R_IDENTITY : 0;
    }
}

/* the transform of joint i at coordinate x (rb_joint_build with its sine and cosine) */
static int rb_joint_transform(const aerogs_model *m, int i, aerogs_real x, aerogs_real R[9], aerogs_real t[3])
{
    if (m->kind[i] == AEROGS_JOINT_REVOLUTE) {
        return rb_joint_build(m, i, x, AG_SIN(x), AG_COS(x), R, t);
    }
    return rb_joint_build(m, i, x, AG_LIT(0.0), AG_LIT(0.0), R, t);
}

/* I_O += m_p (|p|^2 1 - p p^T) for a point mass m_p at p */
static void rb_parallel_axis(aerogs_real mp, const aerogs_real p[3], aerogs_real I[9])
{
    const aerogs_real pp = rb_dot(p, p);
    int r, c;
    for (r = 0; r < 3; ++r) {
        for (c = 0; c < 3; ++c) {
            I[3 * r + c] += mp * ((r == c ? pp : AG_LIT(0.0)) - p[r] * p[c]);
        }
    }
}

/* body i's inertia about its joint origin (the tables hold it so), the payload included
 * on its body */
static void rb_body(const aerogs_model *m, const aerogs_real payload[4], int i, aerogs_real *mass,
                    aerogs_real h[3], aerogs_real I[9])
{
    const aerogs_real mi = m->mass[i], *c = m->com + 3 * i, *s = m->inertia + 6 * i;
    int k;
    I[0] = s[0];
    I[4] = s[1];
    I[8] = s[2];
    I[1] = I[3] = s[3];
    I[2] = I[6] = s[4];
    I[5] = I[7] = s[5];
    *mass = mi;
    for (k = 0; k < 3; ++k) {
        h[k] = mi * c[k];
    }
    if (payload != 0 && i == m->payload_joint && payload[0] != AG_LIT(0.0)) {
        const aerogs_real mp = payload[0], a = payload[1], b = payload[2], cc = payload[3];
        const aerogs_real *p = m->payload_translation, *Rp = m->payload_rotation;
        aerogs_real D[3];
        int r, c2;
        D[0] = mp * (b * b + cc * cc) / AG_LIT(12.0);
        D[1] = mp * (a * a + cc * cc) / AG_LIT(12.0);
        D[2] = mp * (a * a + b * b) / AG_LIT(12.0);
        /* I += Rp diag(D) Rp^T, the products of rb_conj3 without its zero terms */
        for (r = 0; r < 3; ++r) {
            const aerogs_real t0 = Rp[3 * r] * D[0], t1 = Rp[3 * r + 1] * D[1], t2 = Rp[3 * r + 2] * D[2];
            for (c2 = 0; c2 < 3; ++c2) {
                I[3 * r + c2] += t0 * Rp[3 * c2] + t1 * Rp[3 * c2 + 1] + t2 * Rp[3 * c2 + 2];
            }
        }
        rb_parallel_axis(mp, p, I);
        *mass += mp;
        for (k = 0; k < 3; ++k) {
            h[k] += mp * p[k];
        }
    }
}

/* motion of the parent (vp) seen in the child frame: v = X^-1 vp */
static void rb_motion_in(const aerogs_real R[9], const aerogs_real t[3], const aerogs_real vp[6], aerogs_real v[6])
{
    aerogs_real wt[3], s[3];
    int k;
    rb_cross(vp + 3, t, wt);
    for (k = 0; k < 3; ++k) {
        s[k] = vp[k] + wt[k];
    }
    rb_rot_t(R, s, v);
    rb_rot_t(R, vp + 3, v + 3);
}

/* force of the child (f) seen in the parent frame, added to fp */
static void rb_force_out(const aerogs_real R[9], const aerogs_real t[3], const aerogs_real f[6], aerogs_real fp[6])
{
    aerogs_real lin[3], ang[3], tf[3];
    int k;
    rb_rot(R, f, lin);
    rb_rot(R, f + 3, ang);
    rb_cross(t, lin, tf);
    for (k = 0; k < 3; ++k) {
        fp[k] += lin[k];
        fp[3 + k] += ang[k] + tf[k];
    }
}

/* f = the force of the child seen in the parent frame, in place: rb_force_out into a zero
 * force (the same sums, 0 + ... included) */
static void rb_force_up(const aerogs_real R[9], const aerogs_real t[3], aerogs_real f[6])
{
    aerogs_real lin[3], ang[3], tf[3];
    int k;
    rb_rot(R, f, lin);
    rb_rot(R, f + 3, ang);
    rb_cross(t, lin, tf);
    for (k = 0; k < 3; ++k) {
        f[k] = AG_LIT(0.0) + lin[k];
        f[3 + k] = AG_LIT(0.0) + (ang[k] + tf[k]);
    }
}

/* f = I v for the inertia (m, h, I_O): f = m v + w x h, n = I_O w + h x v */
static void rb_inertia_mul(aerogs_real mass, const aerogs_real h[3], const aerogs_real I[9], const aerogs_real v[6],
                           aerogs_real f[6])
{
    aerogs_real wh[3], hv[3], Iw[3];
    int k;
    rb_cross(v + 3, h, wh);
    rb_cross(h, v, hv);
    rb_rot(I, v + 3, Iw);
    for (k = 0; k < 3; ++k) {
        f[k] = mass * v[k] + wh[k];
        f[3 + k] = Iw[k] + hv[k];
    }
}

/* v x* f, the force cross product, added to out */
static void rb_cross_force_add(const aerogs_real v[6], const aerogs_real f[6], aerogs_real out[6])
{
    aerogs_real a[3], b[3], c[3];
    int k;
    rb_cross(v + 3, f, a);
    rb_cross(v + 3, f + 3, b);
    rb_cross(v, f, c);
    for (k = 0; k < 3; ++k) {
        out[k] += a[k];
        out[3 + k] += b[k] + c[k];
    }
}

/* v x (S x): the motion cross product of v with joint i's motion for rate x, into out */
static void rb_cross_joint(const aerogs_model *m, int i, const aerogs_real v[6], aerogs_real x, aerogs_real out[6])
{
    aerogs_real s[3];
    const aerogs_real *a = m->axis + 3 * i;
    int k;
    for (k = 0; k < 3; ++k) {
        s[k] = a[k] * x;
    }
    if (m->kind[i] == AEROGS_JOINT_REVOLUTE) { /* S x = (0, s) */
        rb_cross(v + 3, s, out + 3);
        rb_cross(v, s, out);
    } else { /* S x = (s, 0) */
        rb_cross(v + 3, s, out);
        out[3] = out[4] = out[5] = AG_LIT(0.0);
    }
}

/* S^T f and S x added to a motion */
static aerogs_real rb_project(const aerogs_model *m, int i, const aerogs_real f[6])
{
    const int off = m->kind[i] == AEROGS_JOINT_REVOLUTE ? 3 : 0;
    return rb_dot(m->axis + 3 * i, f + off);
}

static void rb_add_joint(const aerogs_model *m, int i, aerogs_real x, aerogs_real v[6])
{
    const int off = m->kind[i] == AEROGS_JOINT_REVOLUTE ? 3 : 0;
    int k;
    for (k = 0; k < 3; ++k) {
        v[off + k] += m->axis[3 * i + k] * x;
    }
}

/* joint i's translation t at coordinate x, as rb_joint_build makes it (the placement's, plus
 * the motion along the axis for a prismatic joint) */
static void rb_joint_t(const aerogs_model *m, int i, aerogs_real x, aerogs_real t[3])
{
    const aerogs_real *tm = m->translation + 3 * i, *a = m->axis + 3 * i;
    int k;
    if (m->kind[i] == AEROGS_JOINT_REVOLUTE) {
        for (k = 0; k < 3; ++k) {
            t[k] = tm[k];
        }
    } else if (m->flags[i] & AEROGS_PLACEMENT_IDENTITY) {
        for (k = 0; k < 3; ++k) {
            t[k] = tm[k] + a[k] * x;
        }
    } else {
        aerogs_real d[3], Rd[3];
        for (k = 0; k < 3; ++k) {
            d[k] = a[k] * x;
        }
        rb_rot(m->rotation + 9 * i, d, Rd);
        for (k = 0; k < 3; ++k) {
            t[k] = tm[k] + Rd[k];
        }
    }
}

/* Working memory: per joint its rotation (the translation is remade from the tables where it
 * is used, rb_joint_t) and three spatial vectors, v, a and f (a tree's children read their
 * parent's v and a). */
int aerogs_rnea(const aerogs_model *m, const aerogs_real payload[4], const aerogs_real q[],
                const aerogs_real qd[], const aerogs_real qdd[], aerogs_real tau[])
{
    aerogs_real R[RB_NV][9], v[RB_NV][6], a[RB_NV][6], f[RB_NV][6];
    const int n = m->n;
    int i, k;
    if (n > RB_NV) {
        return -1;
    }
    for (i = 0; i < n; ++i) {
        const int p = m->parent[i], c = m->q_index[i];
        const aerogs_real rate = qd ? qd[c] : AG_LIT(0.0);
        aerogs_real t[3], vp[6] = {0}, ap[6], mass, h[3], I[9], Iv[6];
        rb_joint_transform(m, i, q[c], R[i], t);
        if (p < 0) {
            for (k = 0; k < 3; ++k) {
                ap[k] = -m->gravity[k];
                ap[3 + k] = AG_LIT(0.0);
            }
        } else {
            for (k = 0; k < 6; ++k) {
                vp[k] = qd ? v[p][k] : AG_LIT(0.0);
                ap[k] = a[p][k];
            }
        }
        if (qd) {
            rb_motion_in(R[i], t, vp, v[i]);
            rb_add_joint(m, i, rate, v[i]);
        }
        rb_motion_in(R[i], t, ap, a[i]);
        if (qdd) {
            rb_add_joint(m, i, qdd[c], a[i]);
        }
        rb_body(m, payload, i, &mass, h, I);
        if (qd) {
            aerogs_real cj[6];
            rb_cross_joint(m, i, v[i], rate, cj);
            for (k = 0; k < 6; ++k) {
                a[i][k] += cj[k];
            }
        }
        rb_inertia_mul(mass, h, I, a[i], f[i]);
        if (qd) {
            rb_inertia_mul(mass, h, I, v[i], Iv);
            rb_cross_force_add(v[i], Iv, f[i]);
        }
    }
    for (i = n - 1; i >= 0; --i) {
        const int c = m->q_index[i];
        tau[c] = rb_project(m, i, f[i]);
        if (m->parent[i] >= 0) {
            aerogs_real t[3];
            rb_joint_t(m, i, q[c], t);
            rb_force_out(R[i], t, f[i], f[m->parent[i]]);
        }
    }
    return 0;
}

int aerogs_bias(const aerogs_model *m, const aerogs_real payload[4], const aerogs_real q[],
                const aerogs_real qd[], aerogs_real N[])
{
    return aerogs_rnea(m, payload, q, qd, 0, N);
}

/* k if the unit axis a is +-e_k exactly, else -1 (the tables' RB_AXIS flag says so only
 * under an identity placement) */
static int rb_unit_axis(const aerogs_real a[3])
{
    const aerogs_real z = AG_LIT(0.0), one = AG_LIT(1.0);
    if (a[0] == z && a[1] == z) {
        return a[2] == one || a[2] == -one ? 2 : -1;
    }
    if (a[2] == z) {
        if (a[0] == z) {
            return a[1] == one || a[1] == -one ? 1 : -1;
        }
        if (a[1] == z) {
            return a[0] == one || a[0] == -one ? 0 : -1;
        }
    }
    return -1;
}

/* y = Rj x for a revolute joint's motion about its axis a (angle with cosine c, sine s, or
 * -s for Rj^T): about +-e_k (k >= 0) four products (Rj_ii = Rj_jj = c, Rj_ji = -Rj_ij =
 * s a_k for i = k + 1, j = k + 2 mod 3), else Rodrigues, c x + s (a x x) + (1 - c)(a . x) a */
static AG_RB_INLINE void rb_axis_rotate(int k, const aerogs_real a[3], aerogs_real c, aerogs_real s, const aerogs_real x[3],
                           aerogs_real y[3])
{
    if (k >= 0) {
        const int i = RB_NEXT(k), j = RB_PREV(k);
        const aerogs_real sa = a[k] * s;
        y[k] = x[k];
        y[i] = c * x[i] - sa * x[j];
        y[j] = sa * x[i] + c * x[j];
    } else {
        aerogs_real ax[3];
        const aerogs_real va = (AG_LIT(1.0) - c) * rb_dot(a, x);
        rb_cross(a, x, ax);
        y[0] = c * x[0] + s * ax[0] + va * a[0];
        y[1] = c * x[1] + s * ax[1] + va * a[1];
        y[2] = c * x[2] + s * ax[2] + va * a[2];
    }
}

/* G by the gradient of the potential energy, O(n), every vector in the joint's own frame:
 * a forward pass carries gravity down the tree (g_i = X_i^T g_parent), a backward pass sums
 * each subtree's mass m_s and first moment h_s about the joint origin (h_parent += R_i h_s +
 * m_s t_i); then G_i = -a_i . (h_s x g_i) for a revolute joint of axis a_i and
 * G_i = -m_s (a_i . g_i) for a prismatic one.  No spatial vectors, no world placements, no
 * rotation matrix formed: R_i = placement rotation times the joint's motion, applied to a
 * vector one factor after the other.  The same G as aerogs_rnea(q, 0, 0) (to rounding) at a
 * fraction of its cost. */
/* aerogs_gravity, the sine and cosine of coordinates 1 and 2 (roll and pitch, which the
 * actuation needs too) given as trig = {sin q1, cos q1, sin q2, cos q2}, or NULL */
static int rb_gravity(const aerogs_model *m, const aerogs_real payload[4], const aerogs_real q[],
                      const aerogs_real *trig, aerogs_real G[])
{
    aerogs_real cs[RB_NV][2], t[RB_NV][3], gl[RB_NV][3], ms[RB_NV], hs[RB_NV][3], Gl[RB_NV];
    int ax[RB_NV];
    /* the tables' pointers in locals: the stores below cannot change them */
    const int n = m->n, *parent = m->parent, *kind = m->kind, *qi = m->q_index, *flags = m->flags;
    const aerogs_real *axis = m->axis, *rotation = m->rotation, *translation = m->translation;
    int i;
    if (n > RB_NV) {
        return -1;
    }
    /* (the three-vector loops written out: a loop of three costs more than its body here) */
    for (i = 0; i < n; ++i) {
        const int p = parent[i], identity = flags[i] & AEROGS_PLACEMENT_IDENTITY, ci = qi[i];
        const aerogs_real x = q[ci], mi = m->mass[i], *c = m->com + 3 * i;
        const aerogs_real *a = axis + 3 * i, *Rm = rotation + 9 * i;
        const aerogs_real *gp = p < 0 ? m->gravity : gl[p];
        aerogs_real u[3], *g = gl[i], *h = hs[i];
        if (identity) {
            u[0] = gp[0];
            u[1] = gp[1];
            u[2] = gp[2];
        } else {
            rb_rot_t(Rm, gp, u);
        }
        if (kind[i] == AEROGS_JOINT_REVOLUTE) { /* (t: the placement's, read from the tables) */
            if (trig && (ci == 1 || ci == 2)) { /* AG_SIN, AG_COS of the same angle: the same bits */
                cs[i][0] = trig[2 * ci - 1];
                cs[i][1] = trig[2 * ci - 2];
            } else {
                cs[i][0] = AG_COS(x);
                cs[i][1] = AG_SIN(x);
            }
            ax[i] = rb_unit_axis(a);
            rb_axis_rotate(ax[i], a, cs[i][0], -cs[i][1], u, g);
        } else {
            const aerogs_real *tm = translation + 3 * i;
            aerogs_real d[3], *ti = t[i];
            g[0] = u[0];
            g[1] = u[1];
            g[2] = u[2];
            d[0] = a[0] * x;
            d[1] = a[1] * x;
            d[2] = a[2] * x;
            if (identity) {
                ti[0] = tm[0] + d[0];
                ti[1] = tm[1] + d[1];
                ti[2] = tm[2] + d[2];
            } else {
                aerogs_real Rd[3];
                rb_rot(Rm, d, Rd);
                ti[0] = tm[0] + Rd[0];
                ti[1] = tm[1] + Rd[1];
                ti[2] = tm[2] + Rd[2];
            }
        }
        ms[i] = mi;
        h[0] = mi * c[0];
        h[1] = mi * c[1];
        h[2] = mi * c[2];
        if (payload != 0 && i == m->payload_joint && payload[0] != AG_LIT(0.0)) {
            const aerogs_real mp = payload[0], *pp = m->payload_translation;
            ms[i] += mp;
            h[0] += mp * pp[0];
            h[1] += mp * pp[1];
            h[2] += mp * pp[2];
        }
    }
    for (i = n - 1; i >= 0; --i) {
        const int p = parent[i], revolute = kind[i] == AEROGS_JOINT_REVOLUTE;
        const aerogs_real *a = axis + 3 * i, *h = hs[i];
        if (revolute) {
            aerogs_real hg[3];
            rb_cross(h, gl[i], hg);
            Gl[i] = -rb_dot(a, hg);
        } else {
            Gl[i] = -ms[i] * rb_dot(a, gl[i]);
        }
        if (p >= 0) {
            aerogs_real w[3], hr[3];
            const aerogs_real mi = ms[i], *ti = revolute ? translation + 3 * i : t[i];
            aerogs_real *hp = hs[p];
            if (revolute) {
                rb_axis_rotate(ax[i], a, cs[i][0], cs[i][1], h, w);
            } else {
                w[0] = h[0];
                w[1] = h[1];
                w[2] = h[2];
            }
            if (flags[i] & AEROGS_PLACEMENT_IDENTITY) {
                hr[0] = w[0];
                hr[1] = w[1];
                hr[2] = w[2];
            } else {
                rb_rot(rotation + 9 * i, w, hr);
            }
            ms[p] += mi;
            hp[0] += hr[0] + mi * ti[0];
            hp[1] += hr[1] + mi * ti[1];
            hp[2] += hr[2] + mi * ti[2];
        }
    }
    for (i = 0; i < n; ++i) {
        G[qi[i]] = Gl[i];
    }
    return 0;
}

int aerogs_gravity(const aerogs_model *m, const aerogs_real payload[4], const aerogs_real q[], aerogs_real G[])
{
    return rb_gravity(m, payload, q, 0, G);
}

/* the inertia (mass, h, I) of a child frame, seen in the parent frame (R, t), added to
 * (pm, ph, pI): h' = R h + m t, I' = R I R^T + 2 (h'.t) 1 - t h'^T - h' t^T + m (|t|^2 1 - t t^T) */
static void rb_inertia_out(const aerogs_real R[9], const aerogs_real t[3], int shape, aerogs_real mass,
                           const aerogs_real h[3], const aerogs_real I[9], aerogs_real *pm, aerogs_real ph[3],
                           aerogs_real pI[9])
{
    aerogs_real hr[3], Ir[9], ht;
    int r, c;
    rb_rot(R, h, hr);
    rb_conj(shape, R, I, Ir);
    ht = rb_dot(hr, t);
    for (r = 0; r < 3; ++r) {
        for (c = 0; c < 3; ++c) {
            pI[3 * r + c] += Ir[3 * r + c] - t[r] * hr[c] - hr[r] * t[c] + (r == c ? AG_LIT(2.0) * ht : AG_LIT(0.0));
        }
    }
    rb_parallel_axis(mass, t, pI);
    for (r = 0; r < 3; ++r) {
        ph[r] += hr[r] + mass * t[r];
    }
    *pm += mass;
}

/* Working memory: per joint its rotation and shape (the translation is remade from the
 * tables where it is used, rb_joint_t) and the composite inertia. */
int aerogs_crba(const aerogs_model *m, const aerogs_real payload[4], const aerogs_real q[], aerogs_real M[])
{
    aerogs_real R[RB_NV][9], cm[RB_NV], ch[RB_NV][3], cI[RB_NV][9];
    int shape[RB_NV];
    const int n = m->n;
    int i;
    if (n > RB_NV) {
        return -1;
    }
    for (i = 0; i < n; ++i) {
        aerogs_real t[3];
        shape[i] = rb_joint_transform(m, i, q[m->q_index[i]], R[i], t);
        rb_body(m, payload, i, &cm[i], ch[i], cI[i]);
    }
    for (i = n - 1; i >= 0; --i) {
        const int ci = m->q_index[i];
        aerogs_real F[6], t[3];
        int j = i;
        {
            aerogs_real S[6] = {0};
            rb_add_joint(m, i, AG_LIT(1.0), S);
            rb_inertia_mul(cm[i], ch[i], cI[i], S, F);
        }
        M[n * ci + ci] = rb_project(m, i, F);
        while (m->parent[j] >= 0) {
            rb_joint_t(m, j, q[m->q_index[j]], t);
            rb_force_up(R[j], t, F);
            j = m->parent[j];
            M[n * ci + m->q_index[j]] = M[n * m->q_index[j] + ci] = rb_project(m, j, F);
        }
        if (m->parent[i] >= 0) {
            const int p = m->parent[i];
            rb_joint_t(m, i, q[ci], t);
            rb_inertia_out(R[i], t, shape[i], cm[i], ch[i], cI[i], &cm[p], ch[p], cI[p]);
        }
    }
    return 0;
}

/* a symmetric 6 x 6 matrix (blocks A B / B^T D, linear first) of the child frame in the
 * parent frame (R, t), added to P: with S = [t]x and A' = R A R^T etc.,
 * [A', B' - A' S; (B' - A' S)^T, D' + S B' + (S B')^T - S A' S] */
static void rb_matrix_out(const aerogs_real R[9], const aerogs_real t[3], int shape, const aerogs_real X[36],
                          aerogs_real P[36])
{
    aerogs_real A[9], B[9], D[9], Ar[9], Br[9], Dr[9], S[9], AS[9] = {0}, SB[9] = {0}, SAS[9] = {0}, T[9];
    int r, c;
    for (r = 0; r < 3; ++r) {
        for (c = 0; c < 3; ++c) {
            A[3 * r + c] = X[6 * r + c];
            B[3 * r + c] = X[6 * r + 3 + c];
            D[3 * r + c] = X[6 * (3 + r) + 3 + c];
        }
    }
    rb_conj(shape, R, A, Ar);
    rb_conj(shape, R, B, Br);
    rb_conj(shape, R, D, Dr);
    if (!(shape & RB_T_ZERO)) {
        rb_skew(t, S);
        rb_mul3(Ar, S, AS);
        rb_mul3(S, Br, SB);
        rb_mul3(S, AS, SAS);
    }
    for (r = 0; r < 3; ++r) {
        for (c = 0; c < 3; ++c) {
            T[3 * r + c] = Br[3 * r + c] - AS[3 * r + c];
        }
    }
    for (r = 0; r < 3; ++r) {
        for (c = 0; c < 3; ++c) {
            const int e = 3 * r + c;
            P[6 * r + c] += Ar[e];
            P[6 * r + 3 + c] += T[e];
            P[6 * (3 + r) + c] += T[3 * c + r];
            P[6 * (3 + r) + 3 + c] += Dr[e] + SB[e] + SB[3 * c + r] - SAS[e];
        }
    }
}

int aerogs_aba(const aerogs_model *m, const aerogs_real payload[4], const aerogs_real q[],
               const aerogs_real qd[], const aerogs_real tau[], aerogs_real qdd[])
{
    aerogs_real R[RB_NV][9], t[RB_NV][3], v[RB_NV][6], c[RB_NV][6], IA[RB_NV][36], pA[RB_NV][6];
    aerogs_real U[RB_NV][6], D[RB_NV], u[RB_NV], a[RB_NV][6];
    int shape[RB_NV];
    const int n = m->n;
    int i, k, r;
    if (n > RB_NV) {
        return -1;
    }
    for (i = 0; i < n; ++i) {
        const int p = m->parent[i], ci = m->q_index[i];
        aerogs_real vp[6] = {0}, mass, h[3], I[9], Iv[6];
        shape[i] = rb_joint_transform(m, i, q[ci], R[i], t[i]);
        if (p >= 0) {
            for (k = 0; k < 6; ++k) {
                vp[k] = v[p][k];
            }
        }
        rb_motion_in(R[i], t[i], vp, v[i]);
        rb_add_joint(m, i, qd[ci], v[i]);
        rb_cross_joint(m, i, v[i], qd[ci], c[i]);
        rb_body(m, payload, i, &mass, h, I);
        /* the 6 x 6 rigid-body inertia [m 1, -[h]x; [h]x, I_O] */
        {
            aerogs_real H[9];
            rb_skew(h, H);
            for (r = 0; r < 3; ++r) {
                for (k = 0; k < 3; ++k) {
                    IA[i][6 * r + k] = r == k ? mass : AG_LIT(0.0);
                    IA[i][6 * r + 3 + k] = -H[3 * r + k];
                    IA[i][6 * (3 + r) + k] = H[3 * r + k];
                    IA[i][6 * (3 + r) + 3 + k] = I[3 * r + k];
                }
            }
        }
        rb_inertia_mul(mass, h, I, v[i], Iv);
        for (k = 0; k < 6; ++k) {
            pA[i][k] = AG_LIT(0.0);
        }
        rb_cross_force_add(v[i], Iv, pA[i]);
    }
    for (i = n - 1; i >= 0; --i) {
        const int p = m->parent[i], off = m->kind[i] == AEROGS_JOINT_REVOLUTE ? 3 : 0;
        const aerogs_real *ax = m->axis + 3 * i;
        for (r = 0; r < 6; ++r) {
            U[i][r] = IA[i][6 * r + off] * ax[0] + IA[i][6 * r + off + 1] * ax[1] + IA[i][6 * r + off + 2] * ax[2];
        }
        D[i] = rb_project(m, i, U[i]);
        u[i] = tau[m->q_index[i]] - rb_project(m, i, pA[i]);
        if (p >= 0) {
            aerogs_real Ia[36], pa[6], Ud[6];
            for (r = 0; r < 6; ++r) {
                Ud[r] = U[i][r] / D[i];
            }
            for (r = 0; r < 6; ++r) {
                for (k = 0; k < 6; ++k) {
                    Ia[6 * r + k] = IA[i][6 * r + k] - U[i][r] * Ud[k];
                }
            }
            for (r = 0; r < 6; ++r) {
                aerogs_real s = pA[i][r] + Ud[r] * u[i];
                for (k = 0; k < 6; ++k) {
                    s += Ia[6 * r + k] * c[i][k];
                }
                pa[r] = s;
            }
            rb_matrix_out(R[i], t[i], shape[i], Ia, IA[p]);
            rb_force_out(R[i], t[i], pa, pA[p]);
        }
    }
    for (i = 0; i < n; ++i) {
        const int p = m->parent[i];
        aerogs_real ap[6];
        if (p < 0) {
            for (k = 0; k < 3; ++k) {
                ap[k] = -m->gravity[k];
                ap[3 + k] = AG_LIT(0.0);
            }
        } else {
            for (k = 0; k < 6; ++k) {
                ap[k] = a[p][k];
            }
        }
        rb_motion_in(R[i], t[i], ap, a[i]);
        for (k = 0; k < 6; ++k) {
            a[i][k] += c[i][k];
        }
        {
            aerogs_real s = u[i];
            for (k = 0; k < 6; ++k) {
                s -= U[i][k] * a[i][k];
            }
            qdd[m->q_index[i]] = s / D[i];
            rb_add_joint(m, i, s / D[i], a[i]);
        }
    }
    return 0;
}
