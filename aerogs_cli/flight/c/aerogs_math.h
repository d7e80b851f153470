/* aerogs: the precision macros of the flight code's C sources (internal, not API).
 *
 * aerogs_real (aerogs.h) is double, or float with AEROGS_FLOAT; these follow it:
 *   AG_LIT(x)   a floating literal of that type (1.0 -> 1.0f in float)
 *   AG_SIN, AG_COS, AG_SQRT   the <math.h> functions of that type.
 * Included by aerogs_law.c and aerogs_rbd.c (one definition; the export inlines it once). */
#ifndef AEROGS_MATH_H
#define AEROGS_MATH_H

#include <math.h>

#ifdef AEROGS_FLOAT
#define AG_LIT(x) x##f
#define AG_SIN sinf
#define AG_COS cosf
#define AG_SQRT sqrtf
#else
#define AG_LIT(x) x
#define AG_SIN sin
#define AG_COS cos
#define AG_SQRT sqrt
#endif

#endif /* AEROGS_MATH_H */
