/* aerogs: the online law of a multirotor with an arm (C99): the gain-scheduled blend, or
 * exact computed torque.
 *
 * One call per control step, aerogs_step(): measured state, reference and declared
 * payload in; rotor thrusts and joint torques out, with the clusters and weights used.
 * No dynamic allocation, no dependency beyond <math.h>; every table is const.
 *
 * Precision: double by default; define AEROGS_FLOAT (e.g. -DAEROGS_FLOAT) for a float
 * build (tables, arithmetic and math functions in single precision).
 *
 * Size: AEROGS_N degrees of freedom, q = [z, phi, theta, psi, j_1 .. j_(n-4)] (an export
 * sets it from its tables; 6, the paper's two arm joints, by default).
 *
 * Units: q (m, rad), rates m/s, rad/s, payload [m_p, a, b, c] (kg, m), thrusts N,
 * torques N m.
 */
#ifndef AEROGS_H
#define AEROGS_H

#ifdef AEROGS_FLOAT
typedef float aerogs_real;
#else
typedef double aerogs_real;
#endif

/* Degrees of freedom n: the held base [z, phi, theta, psi] and n - 4 >= 1 arm joints. */
#ifndef AEROGS_N
#define AEROGS_N 6
#endif
#if AEROGS_N < 5
#error "aerogs: AEROGS_N counts the base's 4 coordinates and at least one arm joint"
#endif
#define AEROGS_JOINTS (AEROGS_N - 4)   /* arm joints */
#define AEROGS_SCHEDULE (2 * AEROGS_N) /* schedule vector [joints, q_dot (n), m_p, a, b, c] */

/* Capacities of the per-vehicle working memory (aerogs_state).  An exported design
 * sets them to what its tables need; they may be raised, never lowered. */
#ifndef AEROGS_K_MAX
#define AEROGS_K_MAX 8 /* clusters blended per step */
#endif
#ifndef AEROGS_CLUSTERS_MAX
#define AEROGS_CLUSTERS_MAX 4096 /* clusters of a design */
#endif
#ifndef AEROGS_GROUPS_MAX
#define AEROGS_GROUPS_MAX 4 /* factors of the training-sample product grid */
#endif
#ifndef AEROGS_VALUES_MAX
#define AEROGS_VALUES_MAX 8192 /* sum over the factors of their numbers of values */
#endif
#ifndef AEROGS_HEAP_MAX
#define AEROGS_HEAP_MAX 4096 /* best-first frontier of the sample lookup */
#endif
#ifndef AEROGS_ROTORS_MAX
#define AEROGS_ROTORS_MAX 4 /* rotors of the airframe */
#endif
#define AEROGS_KEY_MAX (AEROGS_SCHEDULE + 4) /* lookup key dimensions */

#define AEROGS_LOOKUP_CENTROIDS 0
#define AEROGS_LOOKUP_SAMPLES 1
#define AEROGS_LOOKUP_BOUNDED 2 /* the samples, scanned with a bounded worst case */
#define AEROGS_LOOKUP_TREE 3    /* the samples of a space-filling joint design, by a k-d tree (lookup_tree.inc) */

#define AEROGS_LAW_SCHEDULED 0        /* the blend of the k nearest clusters' laws */
#define AEROGS_LAW_COMPUTED_TORQUE 1  /* exact M(q) (qdd_des + kd e_dot + kp e) + N(q, qd);
                                         needs AEROGS_WITH_COMPUTED_TORQUE */

/* The constants of one design: per-cluster law, lookup tables, model, actuation.
 * Arrays are row-major; K = n_clusters, n = AEROGS_N. */
typedef struct {
    int n_clusters;                 /* K */
    int k;                          /* clusters blended per step (<= AEROGS_K_MAX) */
    int gravity_online;             /* add the exact G(q, declared payload) */
    const aerogs_real *M_hat;       /* [K][n][n] nominal inertia */
    const aerogs_real *N_hat;       /* [K][n] nominal bias */
    const aerogs_real *Kp;          /* [K][n][n] q-space proportional gain */
    const aerogs_real *Kd;          /* [K][n][n] q-space derivative gain */
    int packed;                     /* 1: M_hat, Kp, Kd hold each symmetric matrix as its
                                       n(n+1)/2 upper-triangle entries, row by row */
    aerogs_real eps;                /* w_i = 1 / (D_i + eps), normalised */
    /* lookup key: key[j] = (f[source[j]] - low[j]) / span[j] * weight[j] where f is the
     * schedule [j_1 .. j_(n-4), q_dot (n), m_p, a, b, c] (2n values) followed by the
     * payload's central inertia [m(b^2+c^2)/12, m(a^2+c^2)/12, m(a^2+b^2)/12] (2n .. 2n+2)
     * and the square roots of m_p and of those inertias (2n+3 .. 2n+6) */
    int n_key;
    const int *key_source;          /* [n_key] */
    const aerogs_real *key_low;     /* [n_key] */
    const aerogs_real *key_span;    /* [n_key] */
    const aerogs_real *key_weight;  /* [n_key] */
    int lookup;                     /* AEROGS_LOOKUP_CENTROIDS, _SAMPLES or _BOUNDED */
    const aerogs_real *centroids;   /* [K][n_key] (centroids lookup) */
    /* samples lookup: the training keys are the product of n_groups factors; factor g has
     * group_size[g] values of group_dims[g] key dimensions (group_values + group_offset[g],
     * row-major); key dimension j belongs to factor key_group[j] at column key_column[j].
     * The sample with value index i_g of every factor has the label at flat index
     * sum_g i_g * group_stride[g]: label_bits-bit fields packed little-endian, field f at
     * bit f * label_bits (all ones: no such sample), two zero bytes at the end. */
    int n_groups;
    const int *group_size;          /* [n_groups] */
    const int *group_dims;          /* [n_groups] */
    const int *group_offset;        /* [n_groups] */
    const int *group_stride;        /* [n_groups] */
    const int *key_group;           /* [n_key] */
    const int *key_column;          /* [n_key] */
    const aerogs_real *group_values;
    const unsigned char *labels;    /* [ceil(prod group_size * label_bits / 8) + 2] */
    int label_bits;                 /* 1..16 */
    /* model and actuation */
    aerogs_real params[16];         /* the paper airframe (n = 6, no model tables): [m_uav,
                                       Ix, Iy, Iz, r0x, r0y, r0z, L1, m1, L2, m2, g, m_p, a, b,
                                       c]; the payload entries are per step */
    aerogs_real alloc[4 * AEROGS_ROTORS_MAX];     /* [T_sum, tau_B] = alloc [T1..Tr], row-major 4 x r */
    aerogs_real alloc_inv[4 * AEROGS_ROTORS_MAX]; /* its (minimum-norm) inverse, row-major r x 4 */
    aerogs_real thrust_min, thrust_max, joint_torque_max; /* N, N, N m */
    int saturation;                 /* clip thrusts and joint torques */
    aerogs_real alpha;              /* velocity filter: qf += alpha (qd - qf) */
    /* bounded lookup (lookup_bounded.inc) */
    int n_joint_factors;            /* the leading factors that are one sorted key column each */
    const aerogs_real *slice_radius2; /* [n_slices] the k-th distinct cluster of slice s is
                                       nearer than this to any key inside the box */
    int n_slices;                   /* slice groups: slices with the same labels everywhere */
    const int *slice_member_start;  /* [n_slices + 1] group s: rows start[s] .. start[s + 1] of slice_values */
    const aerogs_real *slice_values; /* [values][dims] the slice factor's values, group by group */
    const aerogs_real *slice_box;   /* [n_slices][2 dims] per group the smallest, then the largest
                                       of each column over its values */
    const int *slice_stride;        /* [n_joint_factors] joint strides in slice_labels */
    const short *slice_labels;      /* label of joint point i of group s at sum_j i_j slice_stride[j] + s (-1: none) */
    int n_rotors;                   /* r <= AEROGS_ROTORS_MAX; 0 means 4 */
    int law;                        /* AEROGS_LAW_SCHEDULED (0) or AEROGS_LAW_COMPUTED_TORQUE */
    aerogs_real ct_kp, ct_kd;       /* computed torque's gains, 1/s^2 and 1/s */
    const aerogs_real *joint_torque_limits; /* [n-4] per arm joint, N m; NULL: joint_torque_max */
    const aerogs_real *blend_cap;   /* [K] or NULL: the largest weight the other clusters may
                                       carry when cluster c is the nearest (certified) */
    /* k-d tree lookup (lookup_tree.inc; with n_slices and slice_labels, point-major) */
    int n_tree_nodes;               /* nodes of the tree over the joint points (factor 0, leaf order) */
    const int *tree_node;           /* [n_tree_nodes][2] (first, count): a leaf's points, or count 0
                                       and the children first, first + 1 */
    const aerogs_real *tree_box;    /* [n_tree_nodes][2][group_dims[0]] the node's smallest, largest values */
#ifdef AEROGS_WITH_RBD
    /* the airframe's model tables (aerogs_rbd.h): with them, gravity online comes from
     * aerogs_gravity over the tables (and the runtime's plant from aerogs_aba); NULL: the
     * paper airframe's generated dynamics (params) */
    const struct aerogs_model *model;
#endif
} aerogs_design;

/* Node of the best-first enumeration of the sample product grid. */
typedef struct {
    aerogs_real key;
    unsigned short rank[AEROGS_GROUPS_MAX];
} aerogs_node;

/* Per-vehicle state and working memory; zero it (or call aerogs_reset) before the
 * first step. */
typedef struct {
    aerogs_real qd_filtered[AEROGS_N];
    int started;
    /* lookup working memory */
    aerogs_real value_dist[AEROGS_VALUES_MAX];
    unsigned short value_heap[AEROGS_VALUES_MAX];
    unsigned short value_order[AEROGS_VALUES_MAX];
    int heap_n[AEROGS_GROUPS_MAX];
    int order_n[AEROGS_GROUPS_MAX];
    int merge_key[AEROGS_GROUPS_MAX];   /* one-value factor: its key dimension (-1: heap) */
    int merge_lo[AEROGS_GROUPS_MAX];    /* one-value factors: next candidates below and */
    int merge_hi[AEROGS_GROUPS_MAX];    /* above the key in their sorted values */
    int group_cached[AEROGS_GROUPS_MAX]; /* the factor's distances are those of group_key */
    aerogs_real group_key[AEROGS_KEY_MAX];
    aerogs_node frontier[AEROGS_HEAP_MAX];
    aerogs_real cluster_dist[AEROGS_CLUSTERS_MAX];
    /* diagnostics */
    long visited;       /* samples visited by the last lookup */
    long visited_max;   /* largest over the steps so far */
    long exhaustive;    /* lookups that outgrew the frontier and scanned every sample */
} aerogs_state;

/* One step's output. */
typedef struct {
    aerogs_real thrust[AEROGS_ROTORS_MAX]; /* rotor thrusts T1..Tr, N (saturated) */
    aerogs_real joint_torque[AEROGS_JOINTS]; /* arm joint torques, N m (saturated) */
    aerogs_real u[AEROGS_N];        /* [T_sum, tau_x, tau_y, tau_z, joint torques] applied */
    aerogs_real Q[AEROGS_N];        /* generalised force the law asked for */
    int cluster[AEROGS_K_MAX];      /* clusters blended, nearest first */
    aerogs_real weight[AEROGS_K_MAX];
    aerogs_real distance[AEROGS_K_MAX];
    int saturated;                  /* a rotor or joint was at its limit */
} aerogs_output;

void aerogs_reset(aerogs_state *state);

/* The clusters and weights at a schedule vector [joints, q_dot (n), m_p, a, b, c]. */
void aerogs_lookup(const aerogs_design *d, aerogs_state *state, const aerogs_real schedule[AEROGS_SCHEDULE],
                   int cluster[], aerogs_real distance[], aerogs_real weight[]);

/* The blended law: Q from the filtered velocity, no filter and no actuation. */
void aerogs_law(const aerogs_design *d, aerogs_state *state, const aerogs_real q[AEROGS_N],
                const aerogs_real qd[AEROGS_N], const aerogs_real q_des[AEROGS_N], const aerogs_real qd_des[AEROGS_N],
                const aerogs_real qdd_des[AEROGS_N], const aerogs_real payload[4], aerogs_output *out);

/* u = B(q)^-1 Q, rotor allocation and saturation; fills out->thrust, joint_torque, u,
 * saturated from out->Q. */
void aerogs_actuate(const aerogs_design *d, const aerogs_real q[AEROGS_N], aerogs_output *out);

/* One control step: velocity filter, the design's law (blend or computed torque), actuation. */
void aerogs_step_design(const aerogs_design *d, aerogs_state *state, const aerogs_real q[AEROGS_N],
                        const aerogs_real qd_measured[AEROGS_N], const aerogs_real q_des[AEROGS_N],
                        const aerogs_real qd_des[AEROGS_N], const aerogs_real qdd_des[AEROGS_N],
                        const aerogs_real payload[4], aerogs_output *out);

#endif /* AEROGS_H */
