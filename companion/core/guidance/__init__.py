"""guidance (see the module docstrings)."""
