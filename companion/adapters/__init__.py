"""Adapters at the edge: they own sockets, tasks and clocks."""
