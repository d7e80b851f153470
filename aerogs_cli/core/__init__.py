"""Ground floor: typed errors, the config models, the TOML writer, resource limits."""
