/* The closed-form mu of the two-full-block PD interconnection at many frequency points.
 *
 * A line-by-line C transcription of aerogs_cli/robust/closed_form.py's numpy evaluator
 * (_Evaluator.grid / _Evaluator.points, block_gains_sq_aligned and _mu2_pairs_T): the same
 * IEEE operations in the same order on every element (no FMA contraction, no fast-math;
 * max reductions propagate nan as numpy's do), so the results are bit for bit those of the
 * numpy path, which stays the reference (tests compare the two).  It exists because numpy
 * evaluates these short per-point formulas as dozens of passes over large temporaries.
 *
 * Layout as the numpy evaluator's: gains axis-first, Kp[i * rows + r] for axis i of row r.
 */

#include <math.h>
#include <stddef.h>

#define MU_MAX_AXES 16

/* |a|^2 and |b|^2 of one axis at one frequency (block_gains_sq_aligned). */
static inline void block_sq(double kp, double kd_, double t, double w, double *a2, double *b2)
{
    double w2 = w * w;
    double inv = 1.0 / (1.0 + w2 * (t * t));
    double kd = kd_ * inv;
    double re_k = kp + kd * t * w2;
    double im_k = kd * w;
    double re_d = re_k - w2;
    double im2 = im_k * im_k;
    double b = 1.0 / (re_d * re_d + im2);
    double a = re_k * re_k;
    a += im2;
    a *= b;
    *a2 = a;
    *b2 = b;
}

/* numpy's max with nan propagation, accumulated: *nan records any nan seen */
static inline double nmax(double m, double x, int *nan)
{
    if (x != x) {
        *nan = 1;
        return m;
    }
    return x > m ? x : m;
}

/* mu^2 by the pairwise (Helly) reduction of n axes (_mu2_pairs_T without want_t). */
static double mu2_pairs(int n, const double *A, const double *B)
{
    double sa[MU_MAX_AXES], sb[MU_MAX_AXES], ti[MU_MAX_AXES];
    int nan = 0;
    double best = -INFINITY;
    for (int i = 0; i < n; i++) {
        sa[i] = sqrt(A[i]);
        sb[i] = sqrt(B[i]);
        ti[i] = sa[i] / sb[i];
        double m = sa[i] + sb[i];
        m *= m;
        best = nmax(best, m, &nan);
    }
    if (nan)
        best = NAN;
    if (n == 1)
        return best;
    int vnan = 0;
    double vmax = -INFINITY;
    for (int i = 0; i < n; i++) {
        for (int j = i + 1; j < n; j++) {
            double Ai = A[i], Bi = B[i];
            double dA = A[j];
            dA -= Ai;
            double dB = B[j];
            dB -= Bi;
            double si = dB * ti[i];
            si += dA;
            double sj = dB * ti[j];
            sj += dA;
            int mask = (si > 0) && (sj < 0);
            double tx = dA / dB;
            tx = -tx;
            double v = Bi * tx;
            v += Ai;
            double inv = 1.0 / tx;
            inv += 1.0;
            v *= inv;
            if (!mask)
                v = 0.0;
            vmax = nmax(vmax, v, &vnan);
        }
    }
    if (vnan)
        vmax = NAN;
    /* np.maximum(best, vmax): nan if either is nan */
    if (best != best)
        return best;
    if (vmax != vmax)
        return vmax;
    return vmax > best ? vmax : best;
}

/* mu (what == 0) or max_i |a_i| (what == 1) at scattered points (w[p], row[p]) (_Evaluator.points). */
int ag_mu_points(int n, int rows, const double *Kp, const double *Kd, const double *T, const double *gm2,
                 const double *ga2, long long n_pts, const double *w, const long long *row, int what, double *out)
{
    if (n < 1 || n > MU_MAX_AXES)
        return -1;
    double A[MU_MAX_AXES], B[MU_MAX_AXES];
    for (long long p = 0; p < n_pts; p++) {
        long long r = row[p];
        if (what == 1) {
            int nan = 0;
            double m = -INFINITY;
            for (int i = 0; i < n; i++) {
                double a2, b2;
                block_sq(Kp[i * (long long)rows + r], Kd[i * (long long)rows + r], T[i * (long long)rows + r], w[p], &a2,
                         &b2);
                m = nmax(m, a2, &nan);
            }
            out[p] = sqrt(nan ? NAN : m);
            continue;
        }
        int bad = 0;
        for (int i = 0; i < n; i++) {
            double a2, b2;
            block_sq(Kp[i * (long long)rows + r], Kd[i * (long long)rows + r], T[i * (long long)rows + r], w[p], &a2,
                     &b2);
            A[i] = a2 * gm2[r];
            B[i] = b2 * ga2[r];
            if (!(isfinite(A[i]) && isfinite(B[i])))
                bad = 1;
        }
        out[p] = bad ? INFINITY : sqrt(mu2_pairs(n, A, B));
    }
    return 0;
}

/* mu and max_i |a_i| on per-row grids w (rows x m) (_Evaluator.grid): the exact mu where a
 * point can be its row's maximum, the lower bound max_i (sqrt A_i + sqrt B_i) elsewhere.
 * amax may be NULL (no stability margin).  work: 4 * n * m doubles. */
int ag_mu_grid(int n, int rows, int m, const double *Kp, const double *Kd, const double *T, const double *gm2,
               const double *ga2, const double *w, double *mu, double *amax, double *work)
{
    if (n < 1 || n > MU_MAX_AXES)
        return -1;
    double *A = work, *B = work + (size_t)n * m, *SA = work + 2 * (size_t)n * m, *SB = work + 3 * (size_t)n * m;
    for (int r = 0; r < rows; r++) {
        const double *wr = w + (size_t)r * m;
        double *mur = mu + (size_t)r * m;
        double tau = -INFINITY;
        /* pass 1: blocks, bounds; mur holds the lower bound, A/B the scaled blocks */
        for (int j = 0; j < m; j++) {
            int anan = 0, lnan = 0;
            double am = -INFINITY, lower = -INFINITY;
            for (int i = 0; i < n; i++) {
                double a2, b2;
                block_sq(Kp[i * (size_t)rows + r], Kd[i * (size_t)rows + r], T[i * (size_t)rows + r], wr[j], &a2, &b2);
                am = nmax(am, a2, &anan);
                double Ai = a2 * gm2[r];
                double Bi = b2 * ga2[r];
                double sa = sqrt(Ai), sb = sqrt(Bi);
                A[(size_t)j * n + i] = Ai;
                B[(size_t)j * n + i] = Bi;
                SA[(size_t)j * n + i] = sa;
                SB[(size_t)j * n + i] = sb;
                lower = nmax(lower, sa + sb, &lnan);
            }
            if (amax)
                amax[(size_t)r * m + j] = sqrt(anan ? NAN : am);
            if (lnan || lower != lower)
                lower = INFINITY;
            mur[j] = lower;
            tau = lower > tau ? lower : tau; /* no nan left */
        }
        /* pass 2: the exact mu where it can be the row's maximum */
        for (int j = 0; j < m; j++) {
            const double *Aj = A + (size_t)j * n, *Bj = B + (size_t)j * n;
            const double *SAj = SA + (size_t)j * n, *SBj = SB + (size_t)j * n;
            int sanan = 0, sbnan = 0;
            double samax = -INFINITY, sbmax = -INFINITY;
            for (int i = 0; i < n; i++) {
                samax = nmax(samax, SAj[i], &sanan);
                sbmax = nmax(sbmax, SBj[i], &sbnan);
            }
            double upper = (sanan ? NAN : samax) + (sbnan ? NAN : sbmax);
            if (upper != upper)
                upper = INFINITY;
            double lower = mur[j];
            int keep = (upper > lower) && (upper >= tau * (1.0 - 1e-12)) && isfinite(upper);
            if (keep)
                mur[j] = sqrt(mu2_pairs(n, Aj, Bj));
        }
    }
    return 0;
}
