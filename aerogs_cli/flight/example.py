"""The ``example.c`` an export ships: three control steps at one state, printing rotor
thrusts and joint torques (the tests compile and run it against the Python law)."""

from __future__ import annotations

__all__ = ["EXAMPLE_INPUT", "example_source"]


#: State, reference and payload the example steps with (also used by the tests).
EXAMPLE_INPUT = {
    "q": [1.0, 0.01, -0.02, 0.0, 0.3, -0.4],
    "qd": [0.0, 0.0, 0.0, 0.0, 0.5, -0.2],
    "q_des": [1.0, 0.0, 0.0, 0.0, 0.35, -0.35],
    "qd_des": [0.0, 0.0, 0.0, 0.0, 0.4, -0.3],
    "qdd_des": [0.0, 0.0, 0.0, 0.0, -0.2, 0.1],
    "payload": [0.5, 0.4, 0.05, 0.05],
}

_EXAMPLE = """/* Example: three control steps at one state; prints rotor thrusts and joint torques.
 * Build: cc -std=c99 -O2 example.c aerogs.c -lm   (add -DAEROGS_FLOAT for float) */
#include <stdio.h>

#include "aerogs.h"

static aerogs_state state; /* one per vehicle; static storage starts zeroed */

int main(void)
{
    const aerogs_real q[6] = {Q};
    const aerogs_real qd[6] = {QD};
    const aerogs_real q_des[6] = {Q_DES};
    const aerogs_real qd_des[6] = {QD_DES};
    const aerogs_real qdd_des[6] = {QDD_DES};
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
        printf(" joint_torque %.17g %.17g clusters", (double)out.joint_torque[0], (double)out.joint_torque[1]);
        for (i = 0; i < aerogs_default_design.k; ++i) {
            printf(" %d:%.4f", out.cluster[i], (double)out.weight[i]);
        }
        printf(" saturated %d\\n", out.saturated);
    }
    return 0;
}
"""


def example_source(n_rotors: int = 4) -> str:
    """The text of ``example.c`` (three control steps at :data:`EXAMPLE_INPUT`, printing
    ``n_rotors`` thrusts)."""
    text = _EXAMPLE.replace("for (i = 0; i < 4; ++i)", f"for (i = 0; i < {n_rotors}; ++i)")
    for key, vals in EXAMPLE_INPUT.items():
        text = text.replace("{" + key.upper() + "}", "{" + ", ".join(repr(float(v)) for v in vals) + "}")
    return text
