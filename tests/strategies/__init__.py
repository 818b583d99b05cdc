"""Hypothesis strategies shared across the test suite: meshes, cameras, trees, G-buffers."""

from tests.strategies.mesh import (  # noqa: E402,F401  (mesh strategies)
    cameras_looking_at,
    closed_triangle_meshes,
    convex_hulls,
    flipped_meshes,
    hull_mesh,
    manifold_meshes,
    mixed_meshes,
    open_meshes,
    quad_meshes,
)
from tests.strategies.gbuffer import SyntheticGBuffer, gbuffers, synthetic_gbuffer  # noqa: E402,F401  (G-buffers)
from tests.strategies.tree import NUM_VIEWS, TREE_SIZES, resolutions, surfel_sets, taus, view_sets  # noqa: E402,F401  (trees, views)
