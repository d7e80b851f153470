"""The artifact schema: one HDF5 file per stage, its name and its required datasets.

This is a public interface (scripts and CI read these files); names listed here keep
their meaning.  More datasets may be added.
"""

from __future__ import annotations

__all__ = ["SCHEMA_VERSION", "STAGES", "FILENAMES", "REQUIRED_DATASETS", "REQUIRED_ATTRS"]

#: Bumped whenever a stored name or meaning changes; readers refuse other versions.
SCHEMA_VERSION = 2

#: Pipeline order.
STAGES = ("sample", "elbow", "cluster", "bound", "tune", "validate", "simulate")

FILENAMES = {
    "sample": "samples.h5",
    "elbow": "elbow.h5",
    "cluster": "clusters.h5",
    "bound": "bounds.h5",
    "tune": "gains.h5",
    "validate": "validation.h5",
    "simulate": "simulation.h5",
}

REQUIRED_DATASETS = {
    "sample": ("schedule", "q", "qd", "M", "N", "B", "G"),
    "elbow": ("k", "sse"),
    "cluster": (
        "labels",
        "centroids",
        "feature_mean",
        "feature_scale",
        "M_hat",
        "N_hat",
        "N_hat_velocity",
        "schedule_centroids",
        "counts",
    ),
    "bound": (
        "nominal_scale",
        "gamma_m",
        "gamma_a",
        "gamma_m_paper",  # every registered formulation's (aerogs_cli.formulations) is stored
        "gamma_a_paper",
        "gamma_m_normalized",
        "gamma_a_normalized",
    ),
    "tune": (
        "Kp",
        "Kd",
        "mu",
        "beta",
        "beta_stability",
        "rmse",
        "effort",
        "J",
        "global/Kp",
        "global/Kd",
        "global/beta",
        "global/mu",
    ),
    "validate": ("beta_dense",),
    "simulate": (
        "t",
        "q",
        "qd",
        "q_des",
        "u",
        "payload",
        "rotor_thrust",
        "active_cluster",
        "neighbors",
        "weights",
        "rmse",
    ),
}

REQUIRED_ATTRS = {
    "sample": ("schedule_names", "schedule_low", "schedule_high", "n_invalid"),
    "elbow": ("chosen_k", "rule"),
    "cluster": ("k", "sse", "features"),
    "bound": ("percentile", "formulation", "bias", "nominal"),
    "tune": ("T", "e_tol", "beta_min", "method", "formulation"),
    "validate": ("passed",),
    "simulate": ("controller", "switches", "unique_clusters"),
}
