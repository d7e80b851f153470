"""Independent checks of a finished design: dense re-check, envelope coverage, Monte Carlo."""
