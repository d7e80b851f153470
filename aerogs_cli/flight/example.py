"""The ``example.c`` an export ships: three control steps at one state, printing rotor
thrusts and joint torques (the tests compile and run it against the Python law).

For n degrees of freedom other than the paper's 6, the state is :data:`EXAMPLE_INPUT`'s
base part with arm joints j_i at the two joints' values in turn (:func:`example_input`)."""

from __future__ import annotations

__all__ = ["EXAMPLE_INPUT", "example_input", "example_source"]


#: State, reference and payload the example steps with (also used by the tests).
EXAMPLE_INPUT = {
    "q": [1.0, 0.01, -0.02, 0.0, 0.3, -0.4],
    "qd": [0.0, 0.0, 0.0, 0.0, 0.5, -0.2],
    "q_des": [1.0, 0.0, 0.0, 0.0, 0.35, -0.35],
    "qd_des": [0.0, 0.0, 0.0, 0.0, 0.4, -0.3],
    "qdd_des": [0.0, 0.0, 0.0, 0.0, -0.2, 0.1],
    "payload": [0.5, 0.4, 0.05, 0.05],
}

def example_input(n: int = 6) -> dict:
    """:data:`EXAMPLE_INPUT` for ``n`` degrees of freedom (arrays of n; the payload as is)."""
    if n == 6:
        return dict(EXAMPLE_INPUT)
    out = {}
    for key, vals in EXAMPLE_INPUT.items():
        if key == "payload":
            out[key] = list(vals)
        else:
            out[key] = list(vals[:4]) + [vals[4 + (i % 2)] for i in range(n - 4)]
    return out


_EXAMPLE = """/* Example: three control steps at one state; prints rotor thrusts and joint torques.
 * Build: cc -std=c99 -O2 example.c aerogs.c -lm   (add -DAEROGS_FLOAT for float) */
#include <stdio.h>

#include "aerogs.h"

static aerogs_state state; /* one per vehicle; static storage starts zeroed */

int main(void)
{
    const aerogs_real q[AEROGS_N] = {Q};
    const aerogs_real qd[AEROGS_N] = {QD};
    const aerogs_real q_des[AEROGS_N] = {Q_DES};
    const aerogs_real qd_des[AEROGS_N] = {QD_DES};
    const aerogs_real qdd_des[AEROGS_N] = {QDD_DES};
    const aerogs_real payload[4] = {PAYLOAD}; /* declared m_p [kg], a, b, c [m] */
    aerogs_output out;
    int step, i;
    aerogs_reset(&state);
    for (step = 0; step < 3; ++step) {
        aerogs_step(&state, q, qd, q_des, qd_des, qdd_des, payload, &out);
        printf("step %d thrust", step);
        for (i = 0; i < 4; ++i) {
            printf(" %.17g", (double)out.thrust[i]);
        }
        printf(" joint_torque");
        for (i = 0; i < AEROGS_JOINTS; ++i) {
            printf(" %.17g", (double)out.joint_torque[i]);
        }
        printf(" clusters");
        for (i = 0; i < aerogs_default_design.k; ++i) {
            printf(" %d:%.4f", out.cluster[i], (double)out.weight[i]);
        }
        printf(" saturated %d\\n", out.saturated);
    }
    return 0;
}
"""


def example_source(n_rotors: int = 4, n: int = 6) -> str:
    """The text of ``example.c`` (three control steps at :func:`example_input` of ``n``,
    printing ``n_rotors`` thrusts)."""
    text = _EXAMPLE.replace("for (i = 0; i < 4; ++i)", f"for (i = 0; i < {n_rotors}; ++i)")
    for key, vals in example_input(n).items():
        text = text.replace("{" + key.upper() + "}", "{" + ", ".join(repr(float(v)) for v in vals) + "}")
    return text
