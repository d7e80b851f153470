"""Robust analysis of the per-cluster PD loops (paper eq. 17).

Modules
-------
loops
    Axis blocks ``a_i = K_i/(s^2+K_i)``, ``b_i = 1/(s^2+K_i)`` of the filtered PD on a
    double integrator, the 12x12 interconnection and Routh-Hurwitz nominal stability.
closed_form
    Exact, vectorised mu of the two-full-block structure.
peak
    Its peak over frequency (``beta``, ``beta_stab``).
frequency
    Frequency grids (log grid plus resonance points) and vectorised refinement of the
    supremum.
ssv
    General structured singular value bounds for full complex blocks (D-scaled upper
    bound, power-iteration lower bound with a destabilising perturbation) and a
    frequency sweep.

Shape convention: gains ``batch + (n_axes,)``; frequencies (rad/s) ``(nw,)`` or
``batch + (nw,)``; frequency responses ``batch + (nw, n_axes)``.
"""

from .closed_form import mu2_two_block, mu_two_block
from .peak import PeakMu, peak_mu
from .frequency import (
    FrequencyGrid,
    grid_sup,
    log_grid,
    merge_grids,
    refine_maxima,
    resonance_frequencies,
    resonance_points,
    top_local_maxima,
)
from .loops import (
    DEFAULT_T,
    broadcast_gains,
    closed_loop_poly,
    interconnection,
    nominal_stable,
    pd_block_gains_sq,
    pd_blocks,
)
from .ssv import MuBounds, MuSweep, mu_bounds, mu_sweep

__all__ = [
    # loops
    "DEFAULT_T",
    "broadcast_gains",
    "pd_blocks",
    "pd_block_gains_sq",
    "interconnection",
    "closed_loop_poly",
    "nominal_stable",
    # closed form
    "mu2_two_block",
    "mu_two_block",
    "PeakMu",
    "peak_mu",
    # frequency
    "FrequencyGrid",
    "log_grid",
    "resonance_frequencies",
    "resonance_points",
    "merge_grids",
    "top_local_maxima",
    "refine_maxima",
    "grid_sup",
    # general mu
    "MuBounds",
    "MuSweep",
    "mu_bounds",
    "mu_sweep",
]
