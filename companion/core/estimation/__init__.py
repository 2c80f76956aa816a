"""estimation (see the module docstrings)."""
