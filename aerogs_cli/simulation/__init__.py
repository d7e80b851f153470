"""Closed-loop simulation: scenarios, the plant integrator, metrics."""

from .metrics import RunMetrics, count_switches, run_metrics
from .scenario import COORDS, payload_at, reference
from .simulator import SimulationResult, simulate, simulate_batch

__all__ = ["simulate", "simulate_batch", "SimulationResult", "reference", "payload_at", "COORDS", "run_metrics", "RunMetrics", "count_switches"]
