"""coordination (see the module docstrings)."""
