/* aerogs rigid-body algorithms over model tables (C99, <math.h> only, no allocation).
 *
 * A model is a tree of n one-degree-of-freedom joints (revolute or prismatic about a unit
 * axis of the joint's frame), parents before children, given as const tables
 * (aerogs_model, exported by aerogs_cli/flight/model_tables.py).  The algorithms are
 * Featherstone's, with spatial vectors in each joint's frame, linear part first:
 *   aerogs_rnea      inverse dynamics tau = M qdd + C qd + G  (qd or qdd may be NULL: zero)
 *   aerogs_bias      N = C qd + G
 *   aerogs_gravity   G (by the gradient of the potential energy: cheaper than RNEA)
 *   aerogs_crba      the mass matrix M (full, symmetric, row-major n x n)
 *   aerogs_aba       forward dynamics qdd = M^-1 (tau - N), articulated-body algorithm
 * Every vector is in the project's coordinate order: joint i's coordinate is
 * q[q_index[i]].  A cuboid payload [m_p, a, b, c] (kg, m) is added to the body of
 * payload_joint at each call; NULL means none.
 *
 * Precision follows aerogs.h (aerogs_real, AEROGS_FLOAT).  Working memory is on the stack,
 * sized by AEROGS_NV_MAX (joints; raise it for larger trees); n > AEROGS_NV_MAX returns -1.
 */
#ifndef AEROGS_RBD_H
#define AEROGS_RBD_H

#include "aerogs.h"

#ifndef AEROGS_NV_MAX
#define AEROGS_NV_MAX 12
#endif

#define AEROGS_JOINT_REVOLUTE 0
#define AEROGS_JOINT_PRISMATIC 1
#define AEROGS_PLACEMENT_IDENTITY 1

typedef struct aerogs_model {
    int n;                             /* joints = degrees of freedom */
    const int *parent;                 /* [n], -1: the world */
    const int *kind;                   /* [n], AEROGS_JOINT_* */
    const int *q_index;                /* [n], coordinate of each joint */
    const aerogs_real *axis;           /* [n][3] unit axis, joint frame */
    const aerogs_real *rotation;       /* [n][9] joint frame in its parent's, row-major */
    const aerogs_real *translation;    /* [n][3] its origin in the parent's frame, m */
    const aerogs_real *mass;           /* [n] kg */
    const aerogs_real *com;            /* [n][3] centre of mass, joint frame, m */
    const aerogs_real *inertia;        /* [n][6] about the joint origin: xx, yy, zz, xy, xz, yz, kg m^2 */
    const int *flags;                  /* [n], 1: rotation[i] is exactly the identity; then
                                          4 | k << 3 if also axis[i] = +-e_k exactly */
    aerogs_real gravity[3];            /* world frame, m/s^2 */
    int payload_joint;                 /* body carrying the payload */
    aerogs_real payload_rotation[9];   /* payload frame (centre, cuboid axes) in that body's */
    aerogs_real payload_translation[3];
} aerogs_model;

int aerogs_rnea(const aerogs_model *m, const aerogs_real payload[4], const aerogs_real q[],
                const aerogs_real qd[], const aerogs_real qdd[], aerogs_real tau[]);
int aerogs_bias(const aerogs_model *m, const aerogs_real payload[4], const aerogs_real q[],
                const aerogs_real qd[], aerogs_real N[]);
int aerogs_gravity(const aerogs_model *m, const aerogs_real payload[4], const aerogs_real q[],
                   aerogs_real G[]);
int aerogs_crba(const aerogs_model *m, const aerogs_real payload[4], const aerogs_real q[],
                aerogs_real M[]);
int aerogs_aba(const aerogs_model *m, const aerogs_real payload[4], const aerogs_real q[],
               const aerogs_real qd[], const aerogs_real tau[], aerogs_real qdd[]);

#endif /* AEROGS_RBD_H */
