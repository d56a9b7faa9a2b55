"""File formats at the edge: design and gait TOML."""
