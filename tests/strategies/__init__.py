"""Hypothesis strategies shared across the test suite: meshes, cameras, trees, G-buffers."""
