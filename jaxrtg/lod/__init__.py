"""jaxrtg.lod: ManyLoDs, many-view level-of-detail cuts through a bounding-volume tree.

- :func:`build_tree` / :func:`refit` / :func:`surfels_from_mesh`: the BVH over surfels.
- :class:`Views`: hemispherical or pinhole views; :func:`classify`: the criterion per pair.
- :func:`cut`: all views' cuts by breadth-first passes over (view, node) pairs, fixed capacity.
- :func:`update`: incremental cut from the previous frame (exactly equal to a fresh cut),
  optionally for a subset of views (:func:`round_robin`).
"""

from jaxrtg.lod.criterion import CULL, EMIT, REFINE, classify
from jaxrtg.lod.cuts import cut
from jaxrtg.lod.state import Cut, Pairs
from jaxrtg.lod.updates import update
from jaxrtg.lod.surfels import surfels_from_mesh
from jaxrtg.lod.tree import Tree, build_tree, refit
from jaxrtg.lod.views import Views, round_robin

__all__ = [
    "Tree", "build_tree", "refit", "surfels_from_mesh",
    "Views", "round_robin",
    "classify", "REFINE", "EMIT", "CULL",
    "Cut", "Pairs", "cut", "update",
]
