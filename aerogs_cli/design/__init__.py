"""The offline design steps: sampling, clustering, the K sweep, formulations, bounds,
calibration, tuning, the scheduler lookups and the Design object (a design folder read)."""
