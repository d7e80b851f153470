/* aerogs: the online law (filter, lookup, blended law, B^-1, allocation, saturation).
 * C99, <math.h> only, no dynamic allocation.  See aerogs.h. */
#include "aerogs.h"
#include "aerogs_math.h"

#if AEROGS_N == 6
#include "dynamics.inc"
#endif
#ifdef AEROGS_WITH_RBD
#include "aerogs_rbd.c"
#elif AEROGS_N != 6
#error "aerogs: an airframe other than the paper's (AEROGS_N != 6) needs its model tables (AEROGS_WITH_RBD)"
#endif
#if defined(AEROGS_WITH_COMPUTED_TORQUE) && !defined(AEROGS_WITH_RBD) && !defined(AEROGS_WITH_MASS_BIAS)
#error "aerogs: computed torque needs M and N (AEROGS_WITH_RBD, or the paper's AEROGS_WITH_MASS_BIAS)"
#endif

/* a function kept out of line, so that its stack frame is not stacked under its caller's
 * callees (the static worst-case stack of a step, docs/flight-code-target.md) */
#if defined(__GNUC__)
#define AG_NOINLINE __attribute__((noinline))
#else
#define AG_NOINLINE
#endif

/* a loop of constant trip count unrolled (gcc >= 8 and clang; other compilers: as written) */
#if defined(__GNUC__) && (defined(__clang__) || __GNUC__ >= 8)
#define AG_UNROLL _Pragma("GCC unroll 16")
#else
#define AG_UNROLL
#endif

/* the generated dynamics' parameters: the airframe's 12 constants, then the payload */
static inline void ag_pack_params(const aerogs_real params[12], const aerogs_real payload[4], aerogs_real p[16])
{
    int i;
    for (i = 0; i < 12; ++i) {
        p[i] = params[i];
    }
    for (i = 0; i < 4; ++i) {
        p[12 + i] = payload[i];
    }
}

void aerogs_reset(aerogs_state *state)
{
    int i;
    for (i = 0; i < AEROGS_N; ++i) {
        state->qd_filtered[i] = AG_LIT(0.0);
    }
    state->started = 0;
    for (i = 0; i < AEROGS_GROUPS_MAX; ++i) {
        state->group_cached[i] = 0;
    }
    state->visited = 0;
    state->visited_max = 0;
    state->exhaustive = 0;
}

/* ---------------------------------------------------------------------------------- */
/* lookup key                                                                          */

/* f: the schedule (S = 2n values), the payload's central inertias (S .. S+2), the square
 * roots of its mass and of those (S+3 .. S+6) */
#define AG_S AEROGS_SCHEDULE
static void ag_key(const aerogs_design *d, const aerogs_real s[AEROGS_SCHEDULE], aerogs_real key[])
{
    aerogs_real f[7]; /* f[S + j], j < 7: the payload's features */
    int j;
    const aerogs_real m = s[AG_S - 4], a = s[AG_S - 3], b = s[AG_S - 2], c = s[AG_S - 1];
    f[0] = m * (b * b + c * c) / AG_LIT(12.0);
    f[1] = m * (a * a + c * c) / AG_LIT(12.0);
    f[2] = m * (a * a + b * b) / AG_LIT(12.0);
    f[3] = AG_SQRT(m > AG_LIT(0.0) ? m : AG_LIT(0.0));
    for (j = 0; j < 3; ++j) {
        f[4 + j] = AG_SQRT(f[j] > AG_LIT(0.0) ? f[j] : AG_LIT(0.0));
    }
    for (j = 0; j < d->n_key; ++j) {
        const int src = d->key_source[j];
        const aerogs_real v = src < AG_S ? s[src] : f[src - AG_S];
        key[j] = (v - d->key_low[j]) / d->key_span[j] * d->key_weight[j];
    }
}

/* insert (cluster c at squared distance d2) into the sorted top-k lists of length *n */
static void ag_top_insert(int k, int *n, int cluster[], aerogs_real dist2[], int c, aerogs_real d2)
{
    int i;
    if (*n == k && !(d2 < dist2[k - 1])) {
        return;
    }
    i = (*n < k) ? (*n)++ : k - 1;
    while (i > 0 && d2 < dist2[i - 1]) {
        cluster[i] = cluster[i - 1];
        dist2[i] = dist2[i - 1];
        --i;
    }
    cluster[i] = c;
    dist2[i] = d2;
}

static int ag_lookup_centroids(const aerogs_design *d, const aerogs_real key[], int cluster[],
                               aerogs_real dist2[])
{
    int c, j, n = 0;
    for (c = 0; c < d->n_clusters; ++c) {
        const aerogs_real *z = d->centroids + (long)c * d->n_key;
        aerogs_real s = AG_LIT(0.0);
        for (j = 0; j < d->n_key; ++j) {
            const aerogs_real t = key[j] - z[j];
            s += t * t;
        }
        ag_top_insert(d->k, &n, cluster, dist2, c, s);
    }
    return n;
}

/* ---- samples lookup: best-first enumeration of the product grid ------------------- */

/* the label at flat index `flat` (-1: no sample there) */
static short ag_label(const aerogs_design *d, long flat)
{
    const long bit = flat * (long)d->label_bits;
    const unsigned char *p = d->labels + (bit >> 3);
    const unsigned long word = (unsigned long)p[0] | ((unsigned long)p[1] << 8) | ((unsigned long)p[2] << 16);
    const unsigned long none = (1ul << d->label_bits) - 1ul;
    const unsigned long v = (word >> (bit & 7)) & none;
    return v == none ? (short)-1 : (short)v;
}

/* per-factor lazy sort: a binary min-heap of value indices by distance, popped into
 * value_order as ranks are needed */
static int ag_value_less(const aerogs_real *dist, unsigned short a, unsigned short b)
{
    return dist[a] < dist[b] || (dist[a] == dist[b] && a < b);
}

static void ag_value_sift(const aerogs_real *dist, unsigned short *heap, int n, int i)
{
    for (;;) {
        int l = 2 * i + 1, m = i;
        if (l < n && ag_value_less(dist, heap[l], heap[m])) {
            m = l;
        }
        if (l + 1 < n && ag_value_less(dist, heap[l + 1], heap[m])) {
            m = l + 1;
        }
        if (m == i) {
            return;
        }
        {
            unsigned short t = heap[i];
            heap[i] = heap[m];
            heap[m] = t;
        }
        i = m;
    }
}

/* one-value factor (sorted values, one key column): the next value in (distance,
 * index) order is the nearer of the next candidates below and above the key, the one
 * below on a tie; its distance is computed when it is reached */
static void ag_merge_next(const aerogs_design *d, aerogs_state *st, int g, int off, aerogs_real x)
{
    const aerogs_real *vals = d->group_values + d->group_offset[g];
    const int lo = st->merge_lo[g], hi = st->merge_hi[g];
    int pick;
    if (lo >= 0) {
        const aerogs_real t = x - vals[lo];
        st->value_dist[off + lo] = AG_LIT(0.0) + t * t;
    }
    if (hi < d->group_size[g]) {
        const aerogs_real t = x - vals[hi];
        st->value_dist[off + hi] = AG_LIT(0.0) + t * t;
    }
    if (lo < 0) {
        pick = hi;
    } else if (hi >= d->group_size[g]) {
        pick = lo;
    } else {
        pick = st->value_dist[off + hi] < st->value_dist[off + lo] ? hi : lo;
    }
    if (pick == lo) {
        st->merge_lo[g] = lo - 1;
    } else {
        st->merge_hi[g] = hi + 1;
    }
    st->value_order[off + st->order_n[g]++] = (unsigned short)pick;
}

/* value index of rank r in factor g (ranks are asked for in increasing order) */
static unsigned short ag_rank_value(const aerogs_design *d, aerogs_state *st, int g, int off, int r,
                                    const aerogs_real key[])
{
    if (st->merge_key[g] >= 0) { /* a one-value factor, merged outward from the key */
        while (st->order_n[g] <= r) {
            ag_merge_next(d, st, g, off, key[st->merge_key[g]]);
        }
        return st->value_order[off + r];
    }
    while (st->order_n[g] <= r) {
        unsigned short *heap = st->value_heap + off;
        const aerogs_real *dist = st->value_dist + off;
        int n = st->heap_n[g];
        st->value_order[off + st->order_n[g]++] = heap[0];
        heap[0] = heap[n - 1];
        st->heap_n[g] = n - 1;
        ag_value_sift(dist, heap, n - 1, 0);
    }
    return st->value_order[off + r];
}

static void ag_frontier_push(aerogs_node *h, int *n, const aerogs_node *x)
{
    int i = (*n)++;
    while (i > 0) {
        int p = (i - 1) / 2;
        if (!(x->key < h[p].key)) {
            break;
        }
        h[i] = h[p];
        i = p;
    }
    h[i] = *x;
}

static aerogs_node ag_frontier_pop(aerogs_node *h, int *n)
{
    aerogs_node top = h[0], last = h[--(*n)];
    int i = 0;
    for (;;) {
        int l = 2 * i + 1, m;
        if (l >= *n) {
            break;
        }
        m = (l + 1 < *n && h[l + 1].key < h[l].key) ? l + 1 : l;
        if (!(h[m].key < last.key)) {
            break;
        }
        h[i] = h[m];
        i = m;
    }
    if (*n > 0) {
        h[i] = last;
    }
    return top;
}

/* every sample, per-cluster nearest distance: exact, bounded memory, used when the
 * frontier would outgrow AEROGS_HEAP_MAX */
static int ag_lookup_exhaustive(const aerogs_design *d, aerogs_state *st, const int voff[],
                                const aerogs_real key[], int cluster[], aerogs_real dist2[])
{
    int idx[AEROGS_GROUPS_MAX];
    int g, c, n = 0;
    const int G = d->n_groups;
    for (c = 0; c < d->n_clusters; ++c) {
        st->cluster_dist[c] = -AG_LIT(1.0);
    }
    for (g = 0; g < G; ++g) {
        idx[g] = 0;
        if (st->merge_key[g] >= 0) { /* a merged factor has the distances it reached only */
            const aerogs_real *vals = d->group_values + d->group_offset[g];
            for (c = 0; c < d->group_size[g]; ++c) {
                const aerogs_real t = key[st->merge_key[g]] - vals[c];
                st->value_dist[voff[g] + c] = AG_LIT(0.0) + t * t;
            }
        }
    }
    for (;;) {
        long flat = 0;
        short lab;
        for (g = 0; g < G; ++g) {
            flat += (long)idx[g] * d->group_stride[g];
        }
        lab = ag_label(d, flat);
        ++st->visited;
        if (lab >= 0) {
            aerogs_real s = AG_LIT(0.0);
            for (g = 0; g < G; ++g) {
                s += st->value_dist[voff[g] + idx[g]];
            }
            if (st->cluster_dist[lab] < AG_LIT(0.0) || s < st->cluster_dist[lab]) {
                st->cluster_dist[lab] = s;
            }
        }
        for (g = G - 1; g >= 0; --g) {
            if (++idx[g] < d->group_size[g]) {
                break;
            }
            idx[g] = 0;
        }
        if (g < 0) {
            break;
        }
    }
    for (c = 0; c < d->n_clusters; ++c) {
        if (st->cluster_dist[c] >= AG_LIT(0.0)) {
            ag_top_insert(d->k, &n, cluster, dist2, c, st->cluster_dist[c]);
        }
    }
    return n;
}

static int ag_lookup_samples(const aerogs_design *d, aerogs_state *st, const aerogs_real key[],
                             int cluster[], aerogs_real dist2[])
{
    int voff[AEROGS_GROUPS_MAX];
    int g, i, j, n_frontier = 0, found = 0;
    const int G = d->n_groups;
    aerogs_node node;
    int off = 0;
    /* distance of every factor value to the key, and its lazy heap; a factor whose key
     * part is unchanged since the last step (the declared payload, mostly) keeps them */
    for (g = 0; g < G; ++g) {
        const int ng = d->group_size[g], dg = d->group_dims[g];
        const aerogs_real *vals = d->group_values + d->group_offset[g];
        int same = st->group_cached[g];
        voff[g] = off;
        for (j = 0; j < d->n_key; ++j) {
            if (d->key_group[j] == g) {
                same = same && st->group_key[j] == key[j];
                st->group_key[j] = key[j];
            }
        }
        st->group_cached[g] = 1;
        if (same) {
            off += ng;
            continue;
        }
        st->order_n[g] = 0;
        st->merge_key[g] = -1;
        if (dg == 1) {
            int n_dims = 0, jk = -1;
            for (j = 0; j < d->n_key; ++j) {
                if (d->key_group[j] == g) {
                    ++n_dims;
                    jk = j;
                }
            }
            if (n_dims == 1 && d->key_column[jk] == 0) {
                /* sorted values (the export sorts them): start at the first value >= the key */
                int lo = 0, hi = ng;
                while (lo < hi) {
                    const int mid = (lo + hi) / 2;
                    if (vals[mid] < key[jk]) {
                        lo = mid + 1;
                    } else {
                        hi = mid;
                    }
                }
                st->merge_key[g] = jk;
                st->merge_lo[g] = lo - 1;
                st->merge_hi[g] = lo;
                off += ng;
                continue;
            }
        }
        for (i = 0; i < ng; ++i) {
            st->value_dist[off + i] = AG_LIT(0.0);
            st->value_heap[off + i] = (unsigned short)i;
        }
        for (j = 0; j < d->n_key; ++j) {
            if (d->key_group[j] == g) {
                const int col = d->key_column[j];
                for (i = 0; i < ng; ++i) {
                    const aerogs_real t = key[j] - vals[(long)i * dg + col];
                    st->value_dist[off + i] += t * t;
                }
            }
        }
        for (i = ng / 2 - 1; i >= 0; --i) {
            ag_value_sift(st->value_dist + off, st->value_heap + off, ng, i);
        }
        st->heap_n[g] = ng;
        off += ng;
    }
    st->visited = 0;
    /* best-first over rank tuples; a tuple's parent decrements its last non-zero rank,
     * so every tuple is reached once and keys never decrease along the way */
    node.key = AG_LIT(0.0);
    for (g = 0; g < G; ++g) {
        node.rank[g] = 0;
        node.key += st->value_dist[voff[g] + ag_rank_value(d, st, g, voff[g], 0, key)];
    }
    ag_frontier_push(st->frontier, &n_frontier, &node);
    while (n_frontier > 0 && found < d->k) {
        long flat = 0;
        int last = 0;
        short lab;
        node = ag_frontier_pop(st->frontier, &n_frontier);
        ++st->visited;
        for (g = 0; g < G; ++g) { /* every rank of a pushed node is in value_order */
            flat += (long)st->value_order[voff[g] + node.rank[g]] * d->group_stride[g];
            if (node.rank[g] > 0) {
                last = g;
            }
        }
        lab = ag_label(d, flat);
        if (lab >= 0) {
            for (i = 0; i < found && cluster[i] != lab; ++i) {
            }
            if (i == found) {
                cluster[found] = lab;
                dist2[found] = node.key;
                ++found;
            }
        }
        if (found >= d->k) {
            break;
        }
        for (g = last; g < G; ++g) {
            aerogs_node child;
            int h;
            if (node.rank[g] + 1 >= d->group_size[g]) {
                continue;
            }
            if (n_frontier >= AEROGS_HEAP_MAX) {
                ++st->exhaustive;
                st->visited = 0;
                return ag_lookup_exhaustive(d, st, voff, key, cluster, dist2);
            }
            child = node;
            child.rank[g] = (unsigned short)(node.rank[g] + 1);
            if (st->order_n[g] <= child.rank[g]) { /* the one new rank, if not reached yet */
                ag_rank_value(d, st, g, voff[g], child.rank[g], key);
            }
            child.key = AG_LIT(0.0);
            for (h = 0; h < G; ++h) { /* the same sum, in the same order, as for the root */
                child.key += st->value_dist[voff[h] + st->value_order[voff[h] + child.rank[h]]];
            }
            ag_frontier_push(st->frontier, &n_frontier, &child);
        }
    }
    return found;
}

#include "lookup_bounded.inc"
#include "lookup_tree.inc"

void aerogs_lookup(const aerogs_design *d, aerogs_state *state, const aerogs_real schedule[AEROGS_SCHEDULE],
                   int cluster[], aerogs_real distance[], aerogs_real weight[])
{
    aerogs_real key[AEROGS_KEY_MAX];
    aerogs_real dist2[AEROGS_K_MAX];
    aerogs_real total = AG_LIT(0.0);
    int i, n;
    ag_key(d, schedule, key);
    if (d->lookup == AEROGS_LOOKUP_CENTROIDS) {
        n = ag_lookup_centroids(d, key, cluster, dist2);
        state->visited = d->n_clusters;
    } else if (d->lookup == AEROGS_LOOKUP_BOUNDED) {
        n = ag_lookup_bounded(d, state, key, cluster, dist2);
    } else if (d->lookup == AEROGS_LOOKUP_TREE) {
        n = ag_lookup_tree(d, state, key, cluster, dist2);
    } else {
        n = ag_lookup_samples(d, state, key, cluster, dist2);
    }
    if (state->visited > state->visited_max) {
        state->visited_max = state->visited;
    }
    if (n == 0) {
        cluster[0] = 0;
        dist2[0] = AG_LIT(0.0);
        n = 1;
    }
    for (i = 0; i < d->k; ++i) {
        if (i >= n) { /* fewer distinct clusters than k: pad with the nearest */
            cluster[i] = cluster[0];
            dist2[i] = dist2[0];
        }
        distance[i] = AG_SQRT(dist2[i]);
        weight[i] = AG_LIT(1.0) / (distance[i] + d->eps);
        total += weight[i];
    }
    for (i = 0; i < d->k; ++i) {
        weight[i] /= total;
    }
}

/* ---------------------------------------------------------------------------------- */
/* law and actuation                                                                   */

#define AG_NN (AEROGS_N * AEROGS_N)

/* the certified cap: the clusters after the nearest carry at most blend_cap[nearest] of
 * the weight (scaled down together; the nearest takes the rest) */
static void ag_cap(const aerogs_design *d, aerogs_output *out)
{
    aerogs_real rest = AG_LIT(0.0), lam, scale, others = AG_LIT(0.0);
    int i;
    if (AEROGS_K_MAX < 2 || !d->blend_cap || d->k < 2) { /* (K_MAX: no weight[1] to bound) */
        return;
    }
    for (i = 1; i < d->k; ++i) {
        rest += out->weight[i];
    }
    lam = d->blend_cap[out->cluster[0]];
    if (rest > lam) {
        scale = lam / rest;
        for (i = 1; i < d->k; ++i) {
            out->weight[i] *= scale;
            others += out->weight[i];
        }
        out->weight[0] = AG_LIT(1.0) - others;
    }
}

/* out[i] = w[0] p[0][i] + w[1] p[1][i] + ... + w[k-1] p[k-1][i] for i < n, the terms added in
 * that order.  The reference sum starts at 0: 0 + w[0] p[0][i] is w[0] p[0][i] but for the
 * sign of a zero, which no use of a blended entry sees (ag_blend's sums start at +0, and
 * +0 + (+-0) is +0), so the law's commands are the same to the bit. */
static void ag_mix(int k, int n, const aerogs_real *const p[], const aerogs_real w[], aerogs_real out[])
{
    int i, c;
    if (k == 4) { /* the common case, unrolled: the weights and the rows stay in registers */
        const aerogs_real *p0 = p[0], *p1 = p[1], *p2 = p[2], *p3 = p[3];
        const aerogs_real w0 = w[0], w1 = w[1], w2 = w[2], w3 = w[3];
        for (i = 0; i < n; ++i) {
            out[i] = w0 * p0[i] + w1 * p1[i] + w2 * p2[i] + w3 * p3[i];
        }
        return;
    }
    for (i = 0; i < n; ++i) {
        aerogs_real s = w[0] * p[0][i];
        for (c = 1; c < k; ++c) {
            s += w[c] * p[c][i];
        }
        out[i] = s;
    }
}

/* the blended law for the clusters and weights already in out (gravity apart): only the
 * stored entries are blended (the packed triangle of a symmetric design), each once */
static AG_NOINLINE void ag_blend(const aerogs_design *d, const aerogs_real q[AEROGS_N], const aerogs_real qd[AEROGS_N],
                                 const aerogs_real q_des[AEROGS_N], const aerogs_real qd_des[AEROGS_N],
                                 const aerogs_real qdd_des[AEROGS_N], aerogs_output *out)
{
    aerogs_real buf[3 * AG_NN], ed[AEROGS_N], e[AEROGS_N]; /* buf: the blended M, Kd, Kp (nm each) */
    const aerogs_real *rows[AEROGS_K_MAX];
    const aerogs_real *const tab[3] = {d->M_hat, d->Kd, d->Kp};
    int i, j, c;
    const int nm = d->packed ? AEROGS_N * (AEROGS_N + 1) / 2 : AG_NN, k = d->k;
    const aerogs_real *const Mb = buf, *const Kdb = buf + nm, *const Kpb = buf + 2 * nm;
    for (i = 0; i < AEROGS_N; ++i) {
        ed[i] = qd_des[i] - qd[i];
        e[i] = q_des[i] - q[i];
    }
    for (j = 0; j < 3; ++j) {
        for (c = 0; c < k; ++c) {
            rows[c] = tab[j] + (long)out->cluster[c] * nm;
        }
        ag_mix(k, nm, rows, out->weight, buf + j * nm);
    }
    for (c = 0; c < k; ++c) {
        rows[c] = d->N_hat + (long)out->cluster[c] * AEROGS_N;
    }
    ag_mix(k, AEROGS_N, rows, out->weight, out->Q); /* N blended; the rest is added to it below */
    if (d->packed) {
        /* row i's sums over j = 0 .. n-1, as for a full matrix, walked along the packed upper
         * triangle: entry (r, c), c >= r, is row r's term j = c and row c's term j = r; the
         * rows r < c reach row c in increasing r, before row c's own entries, so every row
         * adds its terms in the order j = 0, 1, ... (the same sums to the bit).  The loops have
         * constant bounds (n = AEROGS_N): unrolled, the rows' partial sums stay in registers. */
        aerogs_real a[AEROGS_N], b[AEROGS_N], s[AEROGS_N];
        int m = 0;
        AG_UNROLL
        for (i = 0; i < AEROGS_N; ++i) {
            a[i] = b[i] = s[i] = AG_LIT(0.0);
        }
        AG_UNROLL
        for (i = 0; i < AEROGS_N; ++i) {
            const aerogs_real xa = qdd_des[i], xb = ed[i], xs = e[i];
            aerogs_real ai = a[i] + Mb[m] * xa, bi = b[i] + Kdb[m] * xb, si = s[i] + Kpb[m] * xs;
            AG_UNROLL
            for (j = i + 1, ++m; j < AEROGS_N; ++j, ++m) {
                ai += Mb[m] * qdd_des[j];
                bi += Kdb[m] * ed[j];
                si += Kpb[m] * e[j];
                a[j] += Mb[m] * xa;
                b[j] += Kdb[m] * xb;
                s[j] += Kpb[m] * xs;
            }
            out->Q[i] = ai + bi + si + out->Q[i];
        }
        return;
    }
    for (i = 0; i < AEROGS_N; ++i) {
        aerogs_real a = AG_LIT(0.0), b = AG_LIT(0.0), s = AG_LIT(0.0);
        const int m = AEROGS_N * i;
        for (j = 0; j < AEROGS_N; ++j) {
            a += Mb[m + j] * qdd_des[j];
            b += Kdb[m + j] * ed[j];
            s += Kpb[m + j] * e[j];
        }
        out->Q[i] = a + b + s + out->Q[i];
    }
}

/* G(q, payload): over the airframe's model tables (aerogs_rbd.c; trig: the sine and cosine
 * of q[1] and q[2] if known, else NULL), else the paper airframe's generated expressions
 * (dynamics.inc) */
static void ag_model_gravity(const aerogs_design *d, const aerogs_real q[AEROGS_N], const aerogs_real payload[4],
                             const aerogs_real *trig, aerogs_real G[AEROGS_N])
{
#ifdef AEROGS_WITH_RBD
    if (d->model) {
        rb_gravity(d->model, payload, q, trig, G);
        return;
    }
#endif
    (void)trig;
#if AEROGS_N == 6
    {
        aerogs_real p[16];
        ag_pack_params(d->params, payload, p);
        ag_gravity(q, p, G);
    }
#else
    { /* no model: not a design this build flies (the export and the Python side refuse it) */
        int i;
        for (i = 0; i < AEROGS_N; ++i) {
            G[i] = AG_LIT(0.0) / AG_LIT(0.0);
        }
    }
#endif
}

/* the blended law, then the exact gravity online (after the blend has returned: the
 * blend's frame and the trigonometry's are never on the stack together); trig as for
 * ag_model_gravity */
static void ag_blend_law(const aerogs_design *d, const aerogs_real q[AEROGS_N], const aerogs_real qd[AEROGS_N],
                         const aerogs_real q_des[AEROGS_N], const aerogs_real qd_des[AEROGS_N],
                         const aerogs_real qdd_des[AEROGS_N], const aerogs_real payload[4], const aerogs_real *trig,
                         aerogs_output *out)
{
    ag_blend(d, q, qd, q_des, qd_des, qdd_des, out);
    if (d->gravity_online) {
        aerogs_real G[AEROGS_N];
        int i;
        ag_model_gravity(d, q, payload, trig, G);
        for (i = 0; i < AEROGS_N; ++i) {
            out->Q[i] += G[i];
        }
    }
}

/* aerogs_law, trig as for ag_model_gravity */
static void ag_law(const aerogs_design *d, aerogs_state *state, const aerogs_real q[AEROGS_N],
                   const aerogs_real qd[AEROGS_N], const aerogs_real q_des[AEROGS_N], const aerogs_real qd_des[AEROGS_N],
                   const aerogs_real qdd_des[AEROGS_N], const aerogs_real payload[4], const aerogs_real *trig,
                   aerogs_output *out)
{
    aerogs_real schedule[AEROGS_SCHEDULE];
    int i;
    for (i = 0; i < AEROGS_JOINTS; ++i) {
        schedule[i] = q[4 + i];
    }
    for (i = 0; i < AEROGS_N; ++i) {
        schedule[AEROGS_JOINTS + i] = qd[i];
    }
    for (i = 0; i < 4; ++i) {
        schedule[AEROGS_JOINTS + AEROGS_N + i] = payload[i];
    }
    aerogs_lookup(d, state, schedule, out->cluster, out->distance, out->weight);
    ag_cap(d, out);
    ag_blend_law(d, q, qd, q_des, qd_des, qdd_des, payload, trig, out);
}

void aerogs_law(const aerogs_design *d, aerogs_state *state, const aerogs_real q[AEROGS_N],
                const aerogs_real qd[AEROGS_N], const aerogs_real q_des[AEROGS_N], const aerogs_real qd_des[AEROGS_N],
                const aerogs_real qdd_des[AEROGS_N], const aerogs_real payload[4], aerogs_output *out)
{
    ag_law(d, state, q, qd, q_des, qd_des, qdd_des, payload, 0, out);
}

#ifdef AEROGS_WITH_COMPUTED_TORQUE
/* Q = M(q) y + Q, y = qdd_des + kd (qd_des - qd) + kp (q_des - q): the mass matrix in its own
 * frame, which is then not on the stack under the bias term's algorithm (RNEA); y_j is
 * remade for every row (the same value each time), so that no frame under CRBA holds it */
static AG_NOINLINE void ag_mass_term(const aerogs_design *d, const aerogs_real q[AEROGS_N], const aerogs_real qd[AEROGS_N],
                                     const aerogs_real q_des[AEROGS_N], const aerogs_real qd_des[AEROGS_N],
                                     const aerogs_real qdd_des[AEROGS_N], const aerogs_real payload[4],
                                     aerogs_real Q[AEROGS_N])
{
    aerogs_real M[AG_NN];
    const aerogs_real kp = d->ct_kp, kd = d->ct_kd;
    int i, j;
#ifdef AEROGS_WITH_RBD
    if (d->model) {
        aerogs_crba(d->model, payload, q, M);
    } else
#endif
    {
#if AEROGS_N == 6 && defined(AEROGS_WITH_MASS_BIAS)
        aerogs_real p[16];
        ag_pack_params(d->params, payload, p);
        ag_mass_matrix(q, p, M);
#else
        (void)payload;
        for (i = 0; i < AG_NN; ++i) { /* unreachable: ag_computed_torque_law checks the model */
            M[i] = AG_LIT(0.0) / AG_LIT(0.0);
        }
#endif
    }
    for (i = 0; i < AEROGS_N; ++i) {
        aerogs_real s = AG_LIT(0.0);
        for (j = 0; j < AEROGS_N; ++j) {
            s += M[AEROGS_N * i + j] * (qdd_des[j] + kd * (qd_des[j] - qd[j]) + kp * (q_des[j] - q[j]));
        }
        Q[i] = s + Q[i];
    }
}

/* Q = N(q, qd): RNEA over the model tables, else the paper airframe's generated expressions;
 * in a frame of its own (the generated expressions' temporaries are not under the blend's) */
static AG_NOINLINE void ag_bias_term(const aerogs_design *d, const aerogs_real q[AEROGS_N], const aerogs_real qd[AEROGS_N],
                                     const aerogs_real payload[4], aerogs_real Q[AEROGS_N])
{
#ifdef AEROGS_WITH_RBD
    if (d->model) {
        aerogs_bias(d->model, payload, q, qd, Q);
        return;
    }
#endif
#if AEROGS_N == 6 && defined(AEROGS_WITH_MASS_BIAS)
    {
        aerogs_real p[16];
        ag_pack_params(d->params, payload, p);
        ag_bias_forces(q, qd, p, Q);
    }
#else
    { /* unreachable: ag_computed_torque_law checks the model */
        int i;
        (void)d;
        (void)q;
        (void)qd;
        (void)payload;
        for (i = 0; i < AEROGS_N; ++i) {
            Q[i] = AG_LIT(0.0) / AG_LIT(0.0);
        }
    }
#endif
}

/* exact computed torque, Q = M(q) (qdd_des + kd e_dot + kp e) + N(q, qd), declared payload:
 * M and N over the model tables (CRBA, RNEA) if the design has them, else the paper
 * airframe's generated expressions; N first, into Q, then M, each in its own frame */
static AG_NOINLINE void ag_computed_torque_law(const aerogs_design *d, const aerogs_real q[AEROGS_N],
                                               const aerogs_real qd[AEROGS_N], const aerogs_real q_des[AEROGS_N],
                                               const aerogs_real qd_des[AEROGS_N], const aerogs_real qdd_des[AEROGS_N],
                                               const aerogs_real payload[4], aerogs_real Q[AEROGS_N])
{
#if !(AEROGS_N == 6 && defined(AEROGS_WITH_MASS_BIAS))
#ifdef AEROGS_WITH_RBD
    if (!d->model)
#endif
    {
        int i;
        for (i = 0; i < AEROGS_N; ++i) { /* no model: not a design this build flies */
            Q[i] = AG_LIT(0.0) / AG_LIT(0.0);
        }
        return;
    }
#endif
    ag_bias_term(d, q, qd, payload, Q);
    ag_mass_term(d, q, qd, q_des, qd_des, qdd_des, payload, Q);
}
#endif

/* aerogs_actuate with trig = {sin q1, cos q1, sin q2, cos q2} */
static void ag_actuate(const aerogs_design *d, const aerogs_real trig[4], aerogs_output *out)
{
    const aerogs_real sp = trig[0], cp = trig[1], st = trig[2], ct = trig[3];
    const aerogs_real *Q = out->Q;
    const aerogs_real a = (Q[3] + st * Q[1]) / ct;
    const int r = d->n_rotors > 0 ? d->n_rotors : 4;
    aerogs_real u[AEROGS_N], raw[AEROGS_ROTORS_MAX];
    int i, j, sat = 0;
    u[0] = Q[0] / (cp * ct);
    u[1] = Q[1];
    u[2] = cp * Q[2] + sp * a;
    u[3] = -sp * Q[2] + cp * a;
    for (i = 4; i < AEROGS_N; ++i) {
        u[i] = Q[i];
    }
    for (i = 0; i < r; ++i) { /* (the sum of a loop from 0, written out) */
        const aerogs_real *A = d->alloc_inv + 4 * i;
        raw[i] = AG_LIT(0.0) + A[0] * u[0] + A[1] * u[1] + A[2] * u[2] + A[3] * u[3];
    }
    if (!d->saturation) {
        for (i = 0; i < r; ++i) {
            out->thrust[i] = raw[i];
        }
        for (i = 0; i < AEROGS_N; ++i) {
            out->u[i] = u[i];
        }
        for (i = 4; i < AEROGS_N; ++i) {
            out->joint_torque[i - 4] = u[i];
        }
        out->saturated = 0;
        return;
    }
    for (i = 0; i < r; ++i) {
        aerogs_real t = raw[i];
        if (t < d->thrust_min || t > d->thrust_max) {
            sat = 1;
        }
        t = t < d->thrust_min ? d->thrust_min : t;
        out->thrust[i] = t > d->thrust_max ? d->thrust_max : t;
    }
    for (i = 0; i < 4; ++i) {
        aerogs_real s = AG_LIT(0.0);
        for (j = 0; j < r; ++j) {
            s += d->alloc[r * i + j] * out->thrust[j];
        }
        out->u[i] = s;
    }
    for (i = 4; i < AEROGS_N; ++i) {
        const aerogs_real lim = d->joint_torque_limits ? d->joint_torque_limits[i - 4] : d->joint_torque_max;
        aerogs_real t = u[i];
        if (t > lim || -t > lim) {
            sat = 1;
        }
        t = t < -lim ? -lim : t;
        out->u[i] = t > lim ? lim : t;
        out->joint_torque[i - 4] = out->u[i];
    }
    out->saturated = sat;
}

/* the roll and pitch angles' sines and cosines, {sin q1, cos q1, sin q2, cos q2} */
static void ag_trig(const aerogs_real q[AEROGS_N], aerogs_real trig[4])
{
    trig[0] = AG_SIN(q[1]);
    trig[1] = AG_COS(q[1]);
    trig[2] = AG_SIN(q[2]);
    trig[3] = AG_COS(q[2]);
}

void aerogs_actuate(const aerogs_design *d, const aerogs_real q[AEROGS_N], aerogs_output *out)
{
    aerogs_real trig[4];
    ag_trig(q, trig);
    ag_actuate(d, trig, out);
}

void aerogs_step_design(const aerogs_design *d, aerogs_state *state, const aerogs_real q[AEROGS_N],
                        const aerogs_real qd_measured[AEROGS_N], const aerogs_real q_des[AEROGS_N],
                        const aerogs_real qd_des[AEROGS_N], const aerogs_real qdd_des[AEROGS_N],
                        const aerogs_real payload[4], aerogs_output *out)
{
    aerogs_real trig[4]; /* computed once: the actuation's and the tables' gravity's */
    int i;
    if (!state->started) {
        for (i = 0; i < AEROGS_N; ++i) {
            state->qd_filtered[i] = qd_measured[i];
        }
        state->started = 1;
    } else {
        for (i = 0; i < AEROGS_N; ++i) {
            state->qd_filtered[i] += d->alpha * (qd_measured[i] - state->qd_filtered[i]);
        }
    }
#ifdef AEROGS_WITH_COMPUTED_TORQUE
    if (d->law == AEROGS_LAW_COMPUTED_TORQUE) {
        ag_computed_torque_law(d, q, state->qd_filtered, q_des, qd_des, qdd_des, payload, out->Q);
        aerogs_actuate(d, q, out);
        return;
    }
#endif
    ag_trig(q, trig);
    ag_law(d, state, q, state->qd_filtered, q_des, qd_des, qdd_des, payload, trig, out);
    ag_actuate(d, trig, out);
}
