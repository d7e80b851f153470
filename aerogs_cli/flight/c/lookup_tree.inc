/* The k-d tree lookup: the samples vote when the joints are a space-filling design, not a
 * product grid (flight/tree.py has the method, the exactness argument and the bound).
 *
 * Factor 0 of the samples tables is the joint block: its group_size[0] points in leaf
 * order (group_dims[0] key columns, key_column 0, 1, ... in key order).  tree_node[2 i],
 * tree_node[2 i + 1] = (first, count): a leaf holds the points first .. first + count - 1,
 * an inner node (count 0) has the children first and first + 1; tree_box[i] holds the
 * smallest then the largest value of each column over the node's points.  At most one
 * other factor has several values, the slices; slice_labels[p * n_slices + s] is the label
 * of point p in slice s.  A sample's squared distance is summed as the best-first lookup
 * sums it: the joint part t_1^2 + ... + t_m^2 in key order, then each other factor's term
 * in factor order, so the distances agree to the bit.
 *
 * Working memory (aerogs_state): value_dist and value_order hold the other factors' terms
 * and the slices in increasing term order (kept while their key part is unchanged), as
 * the best-first lookup keeps them; the joint block's part of value_dist and value_heap
 * (group_size[0] entries, more than the depth of the tree) is the search's stack.  No
 * allocation, no fallback: the worst case is every node once and every sample once. */

/* (c, d2) votes: cluster c's entry of the sorted top-k lists becomes min(its distance, d2) */
static void ag_tree_vote(int k, int *n, int cluster[], aerogs_real dist2[], int c, aerogs_real d2)
{
    int i;
    for (i = 0; i < *n && cluster[i] != c; ++i) {
    }
    if (i == *n) {
        ag_top_insert(k, n, cluster, dist2, c, d2);
        return;
    }
    if (i >= AEROGS_K_MAX || !(d2 < dist2[i])) { /* (i < *n <= k <= AEROGS_K_MAX: for the compiler) */
        return;
    }
    while (i > 0 && d2 < dist2[i - 1]) {
        cluster[i] = cluster[i - 1];
        dist2[i] = dist2[i - 1];
        --i;
    }
    cluster[i] = c;
    dist2[i] = d2;
}

/* the joint part dj plus the other factors' terms of slice s, summed in factor order */
static aerogs_real ag_tree_fold(const aerogs_real *vd, const int voff[], int G, int sf, int s, aerogs_real dj)
{
    int g;
    for (g = 1; g < G; ++g) {
        dj += vd[voff[g] + (g == sf ? s : 0)];
    }
    return dj;
}

/* the joint key's squared distance to node i's box, summed in key order (0 inside) */
static aerogs_real ag_tree_bound(const aerogs_design *d, const aerogs_real xq[], int m, int i)
{
    const aerogs_real *lo = d->tree_box + (long)i * 2 * m, *hi = lo + m;
    aerogs_real s = AG_LIT(0.0);
    int c;
    for (c = 0; c < m; ++c) {
        const aerogs_real x = xq[c];
        if (x < lo[c]) {
            const aerogs_real t = lo[c] - x;
            s += t * t;
        } else if (x > hi[c]) {
            const aerogs_real t = x - hi[c];
            s += t * t;
        }
    }
    return s;
}

static int ag_lookup_tree(const aerogs_design *d, aerogs_state *st, const aerogs_real key[], int cluster[],
                          aerogs_real dist2[])
{
    int voff[AEROGS_GROUPS_MAX];
    aerogs_real xq[AEROGS_KEY_MAX]; /* the joint block's key columns */
    int g, i, j, n = 0, sf = -1, S = 1, top = 1;
    const int G = d->n_groups, k = d->k, m = d->group_dims[0];
    const aerogs_real *pts = d->group_values + d->group_offset[0];
    aerogs_real *stack_bound = st->value_dist; /* the joint block's part: the search's stack */
    unsigned short *stack_node = st->value_heap;
    const unsigned short *slice_order;
    const aerogs_real *sterm;
    long visited = 0;
    /* the joint block's key columns, and the other factors' terms (cached) */
    for (j = 0, i = 0; j < d->n_key; ++j) {
        if (d->key_group[j] == 0) {
            xq[i++] = key[j];
        }
    }
    voff[0] = 0;
    for (g = 1; g < G; ++g) {
        const int ng = d->group_size[g], dg = d->group_dims[g];
        const aerogs_real *vals = d->group_values + d->group_offset[g];
        aerogs_real *v = st->value_dist;
        unsigned short *o = st->value_order;
        int same = st->group_cached[g];
        voff[g] = voff[g - 1] + d->group_size[g - 1];
        v += voff[g];
        o += voff[g];
        if (ng > 1) {
            sf = g;
            S = ng;
        }
        for (j = 0; j < d->n_key; ++j) {
            if (d->key_group[j] == g) {
                same = same && st->group_key[j] == key[j];
                st->group_key[j] = key[j];
            }
        }
        st->group_cached[g] = 1;
        if (same) {
            continue;
        }
        for (i = 0; i < ng; ++i) {
            v[i] = AG_LIT(0.0);
        }
        for (j = 0; j < d->n_key; ++j) {
            if (d->key_group[j] == g) {
                const int col = d->key_column[j];
                for (i = 0; i < ng; ++i) {
                    const aerogs_real t = key[j] - vals[(long)i * dg + col];
                    v[i] += t * t;
                }
            }
        }
        for (i = 0; i < ng; ++i) { /* the values in increasing term (then index) order */
            int h = i;
            o[i] = (unsigned short)i;
            while (h > 0 && v[o[h]] < v[o[h - 1]]) {
                const unsigned short t = o[h];
                o[h] = o[h - 1];
                o[h - 1] = t;
                --h;
            }
        }
    }
    {
        static const unsigned short one_slice[1] = {0};
        slice_order = sf >= 0 ? st->value_order + voff[sf] : one_slice;
        sterm = st->value_dist + voff[G > 1 ? G - 1 : 0]; /* G = 2: the slice terms */
    }
    /* depth first, the nearer child first; a node whose bound reaches the k-th distance
     * (with the smallest slice term, summed as a sample's distance) is skipped */
    stack_node[0] = 0;
    stack_bound[0] = ag_tree_bound(d, xq, m, 0);
    while (top > 0) {
        const int node = stack_node[--top];
        const int first = d->tree_node[2 * node], count = d->tree_node[2 * node + 1];
        int p;
        if (n == k && !(ag_tree_fold(st->value_dist, voff, G, sf, slice_order[0], stack_bound[top]) < dist2[k - 1])) {
            continue;
        }
        if (count == 0) { /* an inner node: push the farther child, then the nearer */
            const aerogs_real b0 = ag_tree_bound(d, xq, m, first), b1 = ag_tree_bound(d, xq, m, first + 1);
            const int near = b1 < b0 ? 1 : 0;
            stack_node[top] = (unsigned short)(first + 1 - near);
            stack_bound[top++] = near ? b0 : b1;
            stack_node[top] = (unsigned short)(first + near);
            stack_bound[top++] = near ? b1 : b0;
            continue;
        }
        for (p = first; p < first + count; ++p) {
            const aerogs_real *x = pts + (long)p * m;
            const short *lab = d->slice_labels + (long)p * S;
            aerogs_real s = AG_LIT(0.0);
            for (i = 0; i < m; ++i) {
                const aerogs_real t = xq[i] - x[i];
                s += t * t;
            }
            for (i = 0; i < S; ++i) { /* slices in increasing term: the first too far ends the point */
                const int sl = slice_order[i];
                const aerogs_real t = G == 2 ? s + sterm[sl] : ag_tree_fold(st->value_dist, voff, G, sf, sl, s);
                ++visited;
                if (n == k && !(t < dist2[k - 1])) {
                    break;
                }
                if (lab[sl] >= 0) {
                    ag_tree_vote(k, &n, cluster, dist2, lab[sl], t);
                }
            }
        }
    }
    st->visited = visited;
    return n;
}
