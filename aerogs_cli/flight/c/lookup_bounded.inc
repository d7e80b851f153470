/* aerogs: the bounded samples lookup (AEROGS_LOOKUP_BOUNDED), included by aerogs_law.c.
 *
 * The training keys are a product of factors (aerogs.h): the leading n_joint_factors
 * factors are one key column each with sorted values (the joint angles), the others
 * ("slice" factors: velocity vectors, payloads) hold at most one factor with more than
 * one value.  A squared distance is then
 *     d = ((((0 + t_0^2) + t_1^2) + ...) + s_v) + s_p
 * (t_j = key_j - joint value, s_v and s_p the slice factors' terms), summed in factor
 * order exactly as the best-first lookup sums it, so both give the same distances to
 * the bit.  The k nearest distinct clusters (each at its nearest sample) are kept in a
 * sorted list; once it holds k, a candidate whose lower bound is not below the k-th
 * distance cannot change it:
 *   - a slice whose term alone is >= the k-th distance is skipped (a sum of
 *     non-negative terms, rounded upward-monotonically, is >= each term);
 *   - with the joints inside the box, nothing at or beyond cap = ds(nearest slice) +
 *     slice_radius2 of it can be among the k, whatever the payload (the k-th distance
 *     is below it, by construction over the joint box);
 *   - in a slice, the joint grid points are taken nearest first (two joint factors:
 *     rows, then the points of a row, alternately below and above the key's place;
 *     otherwise each factor walked outward, below then above), and the first whose
 *     partial sum plus the slice terms reaches the limit ends its row or direction.
 * Slices with the same labels at every joint point are one slice group (bounded.py):
 * a group's term is the smallest of its values' terms, its labels are stored once
 * (slice_labels, flat index sum_j i_j slice_stride[j] + group), and "slice" below
 * means a group.  When the slice key changes every group gets a lower bound of its term
 * (the distance to the box of its values, slice_box) and the nearest group its exact
 * term; another group's term is computed when a test first needs it.
 * The nearest slice (smallest term) is scanned first, then the slices whose bound is
 * below cap (listed when the slice key changes, valid for joints up to AG_OUT_MARGIN
 * outside the box); further out every slice, with a larger cap (still exact).  A slice
 * where only the nearest joint grid point can be below the limit visits that point
 * alone.  Nothing is allocated, no frontier, no fallback (the bounds:
 * docs/flight-code-target.md, bounded.visit_bound).  The working memory reuses the
 * best-first lookup's: value_dist, group_cached, group_key; for the slice factor
 * merge_lo holds its nearest group, merge_hi the offset of the groups' terms (or
 * bounds) in value_dist (after every factor's values), value_heap[s] whether group s's
 * is its term, value_order[0..order_n) the listed slices. */

/* the label of flat index `flat` of the slice-group table (-1: no sample there) */
#define ag_slice_label(d, flat) ((d)->slice_labels[flat])

#ifdef AEROGS_FLOAT
#define AG_FMAX fmaxf
#else
#define AG_FMAX fmax
#endif
#if defined(__GNUC__)
#define AG_INLINE static inline __attribute__((always_inline))
#else
#define AG_INLINE static inline
#endif

/* (cluster c at squared distance dd): keep the k nearest distinct clusters, each at
 * its nearest sample, sorted; ties keep the one met first */
AG_INLINE void ag_vote_in(int k, int *n, int cluster[], aerogs_real dist2[], int c, aerogs_real dd)
{
    int i;
    for (i = 0; i < *n && cluster[i] != c; ++i) {
    }
    if (i < *n) {
        if (!(dd < dist2[i])) {
            return;
        }
        while (AEROGS_K_MAX > 1 && i > 0 && dd < dist2[i - 1]) { /* (a one-cluster build has no shift) */
            cluster[i] = cluster[i - 1];
            dist2[i] = dist2[i - 1];
            --i;
        }
        cluster[i] = c;
        dist2[i] = dd;
        return;
    }
    ag_top_insert(k, n, cluster, dist2, c, dd);
}

static void ag_vote(int k, int *n, int cluster[], aerogs_real dist2[], int c, aerogs_real dd)
{
    ag_vote_in(k, n, cluster, dist2, c, dd);
}

/* the samples of one slice (flat label offset base, slice terms ts[0..S-1]) */
static void ag_scan_slice(const aerogs_design *d, aerogs_state *st, const aerogs_real xj[], const int pos[],
                          const aerogs_real ts[], int S, long base, aerogs_real cap, int *n, int cluster[],
                          aerogs_real dist2[])
{
    const int J = d->n_joint_factors, k = d->k;
    int cur[AEROGS_GROUPS_MAX], dir[AEROGS_GROUPS_MAX];
    aerogs_real pre[AEROGS_GROUPS_MAX];
    long off[AEROGS_GROUPS_MAX];
    int lvl = 0;
    pre[0] = AG_LIT(0.0);
    off[0] = base;
    cur[0] = pos[0] - 1;
    dir[0] = -1;
    for (;;) {
        const int i = cur[lvl];
        int open = 0;
        if (i >= 0 && i < d->group_size[lvl]) {
            const aerogs_real t = xj[lvl] - d->group_values[d->group_offset[lvl] + i];
            const aerogs_real part = pre[lvl] + (AG_LIT(0.0) + t * t);
            aerogs_real low = part;
            int s;
            for (s = 0; s < S; ++s) {
                low += ts[s];
            }
            if (low < cap && (*n < k || low < dist2[k - 1])) {
                const long o = off[lvl] + (long)i * d->slice_stride[lvl];
                open = 1;
                if (lvl == J - 1) {
                    const short lab = ag_slice_label(d, o);
                    ++st->visited;
                    if (lab >= 0) {
                        ag_vote(k, n, cluster, dist2, lab, low);
                    }
                    cur[lvl] += dir[lvl];
                } else {
                    ++lvl;
                    pre[lvl] = part;
                    off[lvl] = o;
                    cur[lvl] = pos[lvl] - 1;
                    dir[lvl] = -1;
                }
            }
        }
        if (!open) {
            if (dir[lvl] < 0) { /* downward done: upward from the key's place */
                dir[lvl] = 1;
                cur[lvl] = pos[lvl];
            } else if (lvl == 0) {
                return;
            } else {
                --lvl;
                cur[lvl] += dir[lvl];
            }
        }
    }
}

static aerogs_real ag_add_terms(aerogs_real x, const aerogs_real ts[], int S)
{
    int s;
    for (s = 0; s < S; ++s) {
        x += ts[s];
    }
    return x;
}

/* ag_scan_slice for two joint factors, nearest first: the rows (values of the first joint
 * factor) in increasing distance from the key, alternately below and above its place, and
 * in each row the points the same way.  The first row (point) whose lower bound reaches
 * the limit ends the slice (the row): every other one left is farther, and the limit
 * never grows.  The sums are ag_scan_slice's (0 + t * t is t * t to the bit, a square is
 * never -0), the limit is recomputed after a vote only, the slice terms are added
 * without a loop when there is one. */
AG_INLINE void ag_scan2_body(const aerogs_design *d, aerogs_state *st, const aerogs_real xj[], const int pos[],
                             const aerogs_real ts[], int S, long base, aerogs_real cap, int *n, int cluster[],
                             aerogs_real dist2[])
{
    const aerogs_real *v0 = d->group_values + d->group_offset[0], *v1 = d->group_values + d->group_offset[1];
    const int n0 = d->group_size[0], n1 = d->group_size[1], k = d->k;
    const long s0 = d->slice_stride[0], s1 = d->slice_stride[1];
    const aerogs_real x0 = xj[0], x1 = xj[1], ts0 = ts[0];
    const short *labels = d->slice_labels + base;
    aerogs_real lim = (*n == k && dist2[k - 1] < cap) ? dist2[k - 1] : cap;
    aerogs_real plo = AG_LIT(0.0), phi = AG_LIT(0.0);
    aerogs_real last_low = AG_LIT(0.0);
    long visited = 0;
    int ilo = pos[0] - 1, ihi = pos[0], last = -1;
#define AG_TERMS(x) (S == 1 ? (x) + ts0 : ag_add_terms((x), ts, S))
#define AG_SQ(x) ((x) * (x))
    if (ilo >= 0) {
        plo = AG_SQ(x0 - v0[ilo]);
    }
    if (ihi < n0) {
        phi = AG_SQ(x0 - v0[ihi]);
    }
    for (;;) { /* rows, nearest first */
        const short *row;
        aerogs_real part, qlo = AG_LIT(0.0), qhi = AG_LIT(0.0);
        int jlo = pos[1] - 1, jhi = pos[1];
        if (ilo >= 0 && (ihi >= n0 || plo <= phi)) {
            part = plo;
            row = labels + ilo * s0;
            if (--ilo >= 0) {
                plo = AG_SQ(x0 - v0[ilo]);
            }
        } else if (ihi < n0) {
            part = phi;
            row = labels + ihi * s0;
            if (++ihi < n0) {
                phi = AG_SQ(x0 - v0[ihi]);
            }
        } else {
            break;
        }
        if (!(AG_TERMS(part) < lim)) {
            break;
        }
        if (jlo >= 0) {
            qlo = AG_SQ(x1 - v1[jlo]);
        }
        if (jhi < n1) {
            qhi = AG_SQ(x1 - v1[jhi]);
        }
        for (;;) { /* the row's points, nearest first */
            aerogs_real low;
            short lab;
            int j;
            if (jlo >= 0 && (jhi >= n1 || qlo <= qhi)) {
                low = AG_TERMS(part + qlo);
                j = jlo;
                if (!(low < lim)) {
                    break;
                }
                if (--jlo >= 0) {
                    qlo = AG_SQ(x1 - v1[jlo]);
                }
            } else if (jhi < n1) {
                low = AG_TERMS(part + qhi);
                j = jhi;
                if (!(low < lim)) {
                    break;
                }
                if (++jhi < n1) {
                    qhi = AG_SQ(x1 - v1[jhi]);
                }
            } else {
                break;
            }
            lab = row[j * s1];
            ++visited;
            /* the cluster of the last vote, not nearer: the vote would change nothing (that
             * vote left the cluster in the list at most that far, or the list's k-th
             * distance at most that far, and this point passed the limit) */
            if (lab >= 0 && !(lab == last && !(low < last_low))) {
                ag_vote_in(k, n, cluster, dist2, lab, low);
                lim = (*n == k && dist2[k - 1] < cap) ? dist2[k - 1] : cap;
                last = lab;
                last_low = low;
            }
        }
    }
#undef AG_SQ
#undef AG_TERMS
    st->visited += visited;
}

/* two joint factors, any number of slice terms; and one slice term (the paper's key) */
static void ag_scan_slice2(const aerogs_design *d, aerogs_state *st, const aerogs_real xj[], const int pos[],
                           const aerogs_real ts[], int S, long base, aerogs_real cap, int *n, int cluster[],
                           aerogs_real dist2[])
{
    ag_scan2_body(d, st, xj, pos, ts, S, base, cap, n, cluster, dist2);
}

static void ag_scan_slice21(const aerogs_design *d, aerogs_state *st, const aerogs_real xj[], const int pos[],
                            const aerogs_real ts[], long base, aerogs_real cap, int *n, int cluster[],
                            aerogs_real dist2[])
{
    ag_scan2_body(d, st, xj, pos, ts, 1, base, cap, n, cluster, dist2);
}

/* the terms of every value of slice factor g (vd, in the order the best-first lookup
 * sums them: key dimensions in key order) */
static void ag_slice_terms(const aerogs_design *d, const aerogs_real key[], int g, aerogs_real vd[])
{
    const int ng = d->group_size[g], dg = d->group_dims[g];
    const aerogs_real *vals = d->group_values + d->group_offset[g];
    aerogs_real kv[AEROGS_KEY_MAX];
    int col[AEROGS_KEY_MAX];
    int i, j, c, nd = 0;
    for (j = 0; j < d->n_key; ++j) {
        if (d->key_group[j] == g) {
            kv[nd] = key[j];
            col[nd++] = d->key_column[j];
        }
    }
    if (nd == 4 && dg == 4 && col[0] == 0 && col[1] == 1 && col[2] == 2 && col[3] == 3) {
        const aerogs_real k0 = kv[0], k1 = kv[1], k2 = kv[2], k3 = kv[3];
        for (i = 0; i < ng; ++i) { /* the payload factor of the dynamics key, unrolled */
            const aerogs_real *r = vals + 4 * i;
            const aerogs_real t0 = k0 - r[0], t1 = k1 - r[1], t2 = k2 - r[2], t3 = k3 - r[3];
            vd[i] = (((AG_LIT(0.0) + t0 * t0) + t1 * t1) + t2 * t2) + t3 * t3;
        }
    } else {
        for (i = 0; i < ng; ++i) {
            const aerogs_real *r = vals + (long)i * dg;
            aerogs_real acc = AG_LIT(0.0);
            for (c = 0; c < nd; ++c) {
                const aerogs_real t = kv[c] - r[col[c]];
                acc += t * t;
            }
            vd[i] = acc;
        }
    }
}

/* the exact term of slice group s: the smallest of its values' terms, each summed as
 * ag_slice_terms sums it (the group's samples share their labels, so its nearest value
 * stands for it); kv, col, nd: the slice factor's key part, dg its columns */
static aerogs_real ag_group_term(const aerogs_design *d, int dg, const aerogs_real kv[], const int col[], int nd,
                                 int s)
{
    const aerogs_real *r = d->slice_values + (long)d->slice_member_start[s] * dg;
    const aerogs_real *end = d->slice_values + (long)d->slice_member_start[s + 1] * dg;
    aerogs_real low = AG_LIT(1e30);
    int c;
    if (nd == 4 && dg == 4 && col[0] == 0 && col[1] == 1 && col[2] == 2 && col[3] == 3) {
        /* the payload of the dynamics key, unrolled; 0 + t0 * t0 is t0 * t0 to the bit */
        const aerogs_real k0 = kv[0], k1 = kv[1], k2 = kv[2], k3 = kv[3];
        for (; r < end; r += 4) {
            const aerogs_real t0 = k0 - r[0], t1 = k1 - r[1], t2 = k2 - r[2], t3 = k3 - r[3];
            const aerogs_real v = ((t0 * t0 + t1 * t1) + t2 * t2) + t3 * t3;
            low = v < low ? v : low;
        }
        return low;
    }
    for (; r < end; r += dg) {
        aerogs_real acc = AG_LIT(0.0);
        for (c = 0; c < nd; ++c) {
            const aerogs_real t = kv[c] - r[col[c]];
            acc += t * t;
        }
        low = acc < low ? acc : low;
    }
    return low;
}

/* when the slice key changes: per group a lower bound of its term (gd, exact[s] = 0),
 * the squared distance from the key to the box of the group's values (slice_box) summed
 * in the terms' order (|key - value| >= the distance to the box in every column, and
 * rounding is monotone, so never above the exact term); then the nearest group exactly:
 * every group whose bound is not above the smallest exact term so far gets its exact
 * term (exact[s] = 1; any other group's term is larger).  Returns the nearest group (the
 * first of equal terms); the other terms are made exact when a step needs them. */
static int ag_slice_bounds(const aerogs_design *d, int dg, const aerogs_real kv[], const int col[], int nd,
                           aerogs_real gd[], unsigned short exact[])
{
    const int ns = d->n_slices;
    int s, c, first = 0;
    aerogs_real m;
    if (nd == 4 && dg == 4 && col[0] == 0 && col[1] == 1 && col[2] == 2 && col[3] == 3) {
        /* unrolled; the distance to [a, b] is max(a - x, x - b, 0), 0 + e0 * e0 is e0 * e0 */
        const aerogs_real k0 = kv[0], k1 = kv[1], k2 = kv[2], k3 = kv[3], zero = AG_LIT(0.0);
        const aerogs_real *lo = d->slice_box;
        for (s = 0; s < ns; ++s, lo += 8) {
            const aerogs_real e0 = AG_FMAX(AG_FMAX(lo[0] - k0, k0 - lo[4]), zero);
            const aerogs_real e1 = AG_FMAX(AG_FMAX(lo[1] - k1, k1 - lo[5]), zero);
            const aerogs_real e2 = AG_FMAX(AG_FMAX(lo[2] - k2, k2 - lo[6]), zero);
            const aerogs_real e3 = AG_FMAX(AG_FMAX(lo[3] - k3, k3 - lo[7]), zero);
            const aerogs_real acc = ((e0 * e0 + e1 * e1) + e2 * e2) + e3 * e3;
            gd[s] = acc;
            exact[s] = 0;
            first = acc < gd[first] ? s : first;
        }
    } else {
        for (s = 0; s < ns; ++s) {
            const aerogs_real *lo = d->slice_box + 2L * dg * s, *hi = lo + dg;
            aerogs_real acc = AG_LIT(0.0);
            for (c = 0; c < nd; ++c) {
                const aerogs_real x = kv[c], a = lo[col[c]], b = hi[col[c]];
                const aerogs_real e = x < a ? a - x : (x > b ? x - b : AG_LIT(0.0));
                acc += e * e;
            }
            gd[s] = acc;
            exact[s] = 0;
            first = acc < gd[first] ? s : first;
        }
    }
    m = gd[first] = ag_group_term(d, dg, kv, col, nd, first);
    exact[first] = 1;
    for (s = 0; s < ns; ++s) {
        if (!exact[s] && !(gd[s] > m)) {
            gd[s] = ag_group_term(d, dg, kv, col, nd, s);
            exact[s] = 1;
            m = gd[s] < m ? gd[s] : m;
        }
    }
    for (s = 0; s < ns - 1 && !(gd[s] == m); ++s) { /* (bounded: a NaN key has no equal term) */
    }
    return s;
}


/* joints this far outside the grid's box (weighted key units) still use the short list */
#define AG_OUT_MARGIN AG_LIT(0.05)

#define AG_SCAN(d, st, xj, pos, ts, S, ...)                                                                     \
    ((d)->n_joint_factors == 2 ? ((S) == 1 ? ag_scan_slice21(d, st, xj, pos, ts, __VA_ARGS__)                   \
                                           : ag_scan_slice2(d, st, xj, pos, ts, S, __VA_ARGS__))                \
                               : ag_scan_slice(d, st, xj, pos, ts, S, __VA_ARGS__))

static int ag_lookup_bounded(const aerogs_design *d, aerogs_state *st, const aerogs_real key[], int cluster[],
                             aerogs_real dist2[])
{
    const int G = d->n_groups, J = d->n_joint_factors, k = d->k;
    const aerogs_real huge = AG_LIT(1e30);
    aerogs_real xj[AEROGS_GROUPS_MAX], ts[AEROGS_GROUPS_MAX];
    aerogs_real t1[AEROGS_GROUPS_MAX], t2[AEROGS_GROUPS_MAX];
    aerogs_real near = AG_LIT(0.0), near2 = huge, cap;
    aerogs_real skv[AEROGS_KEY_MAX];
    int pos[AEROGS_GROUPS_MAX], scol[AEROGS_KEY_MAX];
    int g, h, i, j, n = 0, many = -1, off = 0, inside = 1, changed = 0, n_values = 0, snd = 0;
    long near_off = 0;
    for (g = 0; g < G; ++g) {
        n_values += d->group_size[g];
    }
    for (g = 0; g < G; ++g) {
        const int ng = d->group_size[g];
        const aerogs_real *vals = d->group_values + d->group_offset[g];
        const int voff = off;
        off += ng;
        if (g < J) { /* a joint factor: the key's place among the sorted values */
            int lo = 0, hi = ng, a, b;
            for (j = 0; j < d->n_key && d->key_group[j] != g; ++j) {
            }
            xj[g] = key[j];
            inside = inside && xj[g] >= vals[0] && xj[g] <= vals[ng - 1];
            while (lo < hi) {
                const int mid = (lo + hi) / 2;
                if (vals[mid] < xj[g]) {
                    lo = mid + 1;
                } else {
                    hi = mid;
                }
            }
            pos[g] = lo;
            /* the nearest value (a) and the next nearest (b) of this factor */
            a = lo < ng ? lo : ng - 1;
            if (lo > 0 && (lo == ng || xj[g] - vals[lo - 1] < vals[lo] - xj[g])) {
                a = lo - 1;
            }
            b = a + 1 < ng && (a == 0 || vals[a + 1] - xj[g] < xj[g] - vals[a - 1]) ? a + 1 : a - 1;
            {
                const aerogs_real ta = xj[g] - vals[a];
                t1[g] = AG_LIT(0.0) + ta * ta;
                if (b >= 0 && b < ng) {
                    const aerogs_real tb = xj[g] - vals[b];
                    t2[g] = AG_LIT(0.0) + tb * tb;
                } else {
                    t2[g] = huge;
                }
            }
            near_off += (long)a * d->slice_stride[g];
            near = near + t1[g];
            continue;
        }
        if (ng > 1) {
            many = g;
        }
        {   /* a slice factor: every value's term, kept while its key part is unchanged */
            int same = st->group_cached[g];
            for (j = 0; j < d->n_key; ++j) {
                if (d->key_group[j] == g) {
                    same = same && st->group_key[j] == key[j];
                    st->group_key[j] = key[j];
                }
            }
            st->group_cached[g] = 1;
            if (ng > 1) { /* the slice factor's key part */
                for (j = 0; j < d->n_key; ++j) {
                    if (d->key_group[j] == g) {
                        skv[snd] = key[j];
                        scol[snd++] = d->key_column[j];
                    }
                }
            }
            if (!same) {
                if (ng > 1) { /* the slice factor: its groups' terms (bounds until needed) after
                               * every factor's values */
                    st->merge_lo[g] = ag_slice_bounds(d, d->group_dims[g], skv, scol, snd, st->value_dist + n_values,
                                                      st->value_heap);
                } else {
                    ag_slice_terms(d, key, g, st->value_dist + voff);
                }
                changed = 1;
            }
            st->merge_hi[g] = ng > 1 ? n_values : voff;
        }
        ts[g - J] = st->value_dist[voff];
    }
    /* a lower bound of the joint part of every joint grid point but the nearest */
    for (g = 0; g < J; ++g) {
        aerogs_real s2 = AG_LIT(0.0);
        for (h = 0; h < J; ++h) {
            s2 = s2 + (h == g ? t2[h] : t1[h]);
        }
        near2 = s2 < near2 ? s2 : near2;
    }
    st->visited = 0;
    if (many < 0) { /* one slice */
        cap = huge;
        if (inside) {
            cap = AG_LIT(0.0);
            for (g = 0; g < G - J; ++g) {
                cap += ts[g];
            }
            cap += d->slice_radius2[0];
        }
        AG_SCAN(d, st, xj, pos, ts, G - J, 0, cap, &n, cluster, dist2);
        return n;
    }
    {
        aerogs_real *sd = st->value_dist + st->merge_hi[many];
        unsigned short *exact = st->value_heap;
        const int best = st->merge_lo[many], ns = d->n_slices;
        int full = 0, m;
        /* with the joints inside the box the k-th distance is below cap = the nearest
         * slice's term plus its radius (whatever the payload: the radius is over the joint
         * box), and only the slices whose term is below cap can hold a nearer sample:
         * listed once per slice key (they do not depend on the joints) */
        cap = sd[best] + d->slice_radius2[best];
        if (changed) { /* listed for joints up to AG_OUT_MARGIN outside the box */
            const aerogs_real r = AG_SQRT(d->slice_radius2[best]) + AG_OUT_MARGIN;
            const aerogs_real cap_list = sd[best] + r * r;
            m = 0;
            for (i = 0; i < ns; ++i) {
                if (i != best && sd[i] < cap_list) {
                    st->value_order[m++] = (unsigned short)i;
                }
            }
            st->order_n[many] = m;
        }
        if (!inside) {
            /* joints outside by delta: the nearest slice's k clusters within its radius of
             * the box point nearest the key are within delta + radius of the key */
            aerogs_real e2 = AG_LIT(0.0);
            for (g = 0; g < J; ++g) {
                const aerogs_real *vals = d->group_values + d->group_offset[g];
                const aerogs_real e = xj[g] < vals[0] ? vals[0] - xj[g]
                                      : (xj[g] > vals[d->group_size[g] - 1] ? xj[g] - vals[d->group_size[g] - 1]
                                                                            : AG_LIT(0.0));
                e2 += e * e;
            }
            cap = sd[best] + (d->slice_radius2[best] + AG_LIT(1.001) * (e2 + AG_LIT(2.0) *
                              AG_SQRT(e2 * d->slice_radius2[best])));
            /* beyond the margin the list does not hold: every slice */
            full = !(e2 < AG_OUT_MARGIN * AG_OUT_MARGIN * AG_LIT(0.99));
        }
        ts[many - J] = sd[best];
        AG_SCAN(d, st, xj, pos, ts, G - J, (long)best, cap, &n, cluster, dist2);
        m = full ? ns : st->order_n[many];
        for (i = 0; i < m; ++i) {
            const int s = full ? i : st->value_order[i];
            const aerogs_real lim = (n == k && dist2[k - 1] < cap) ? dist2[k - 1] : cap;
            if (s == best || !(near + sd[s] < lim)) { /* (a bound of the term, or the term) */
                continue;
            }
            if (!exact[s]) { /* the term, once per slice key */
                sd[s] = ag_group_term(d, d->group_dims[many], skv, scol, snd, s);
                exact[s] = 1;
                if (!(near + sd[s] < lim)) {
                    continue;
                }
            }
            ts[many - J] = sd[s];
            if (near2 + sd[s] < lim) {
                AG_SCAN(d, st, xj, pos, ts, G - J, (long)s, cap, &n, cluster, dist2);
            } else { /* only the nearest joint grid point can be nearer than the limit */
                aerogs_real low = near;
                int q;
                for (q = 0; q < G - J; ++q) {
                    low += ts[q];
                }
                if (low < lim) {
                    const short lab = ag_slice_label(d, (long)s + near_off);
                    ++st->visited;
                    if (lab >= 0) {
                        ag_vote(k, &n, cluster, dist2, lab, low);
                    }
                }
            }
        }
    }
    return n;
}
