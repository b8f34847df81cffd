"""Geometry helpers shared by datasets, methods and metrics (numpy only)."""
