"""Figures drawn from artifact data only."""
