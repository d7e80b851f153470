/* aerogs: the precision macros of the flight code's C sources (internal, not API).
 *
 * aerogs_real (aerogs.h) is double, or float with AEROGS_FLOAT; these follow it:
 *   AG_LIT(x)   a floating literal of that type (1.0 -> 1.0f in float)
 *   AG_SIN, AG_COS, AG_SQRT   the <math.h> functions of that type, the first two with a
 *               bounded argument (below).
 * Included by aerogs_law.c and aerogs_rbd.c (one definition; the export inlines it once).
 *
 * Bounded trigonometry: an angle of magnitude above AG_TRIG_WRAP radians (no flight state:
 * thousands of turns) is first wrapped by fmod into (-2 pi, 2 pi); any other is passed
 * unchanged, so the results are the libm's to the bit.  The libm then never takes its
 * large-argument reduction (newlib's __kernel_rem_pio2, for |x| >= 2^19 pi/2 in double,
 * 2^7 pi/2 in float), whose frames would otherwise count in the static worst-case stack of a
 * step (aerogs_cli/flight/target.py checks AG_TRIG_WRAP against those thresholds).  Every
 * sine and cosine of the flight code goes through AG_SIN and AG_COS. */
#ifndef AEROGS_MATH_H
#define AEROGS_MATH_H

#include <math.h>

#ifdef AEROGS_FLOAT
#define AG_LIT(x) x##f
#define AG_TRIG_WRAP 100.0f
#define AG_BOUNDED(x) (fabsf(x) <= AG_TRIG_WRAP ? (x) : fmodf((x), 6.2831853071795864769f))
#define AG_SIN(x) sinf(AG_BOUNDED(x))
#define AG_COS(x) cosf(AG_BOUNDED(x))
#define AG_SQRT sqrtf
#else
#define AG_LIT(x) x
#define AG_TRIG_WRAP 100000.0
#define AG_BOUNDED(x) (fabs(x) <= AG_TRIG_WRAP ? (x) : fmod((x), 6.2831853071795864769))
#define AG_SIN(x) sin(AG_BOUNDED(x))
#define AG_COS(x) cos(AG_BOUNDED(x))
#define AG_SQRT sqrt
#endif

#endif /* AEROGS_MATH_H */
