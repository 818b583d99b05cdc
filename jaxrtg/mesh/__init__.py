"""jaxrtg.mesh: host-side polygon meshes, built-ins, topology (NumPy + libigl).

Example:
    >>> import jaxrtg as rtg
    >>> m = rtg.mesh.torus(quads=True)
    >>> rings = rtg.mesh.one_rings(m.faces)
    >>> int(rings.valence.max()), rtg.mesh.edges(m.faces).num_edges
    (4, 256)
"""

from jaxrtg.mesh.builtin import BUILTINS, cube, grid, icosahedron, irregular, octahedron, tetrahedron, torus
from jaxrtg.mesh.info import describe, format_info, markdown_table
from jaxrtg.mesh.io import load, save
from jaxrtg.mesh.mesh import Mesh, pack_polygons, triangle_fans
from jaxrtg.mesh.validate import SCHEMES, polygon_areas, validate
from jaxrtg.mesh.topology import (
    Edges,
    OneRings,
    boundary_loops,
    boundary_vertices,
    connected_components,
    nonmanifold_vertices,
    edges,
    extraordinary_vertices,
    one_rings,
    valences,
    vertex_faces,
)

__all__ = [
    "Mesh",
    "load",
    "save",
    "validate",
    "SCHEMES",
    "polygon_areas",
    "pack_polygons",
    "triangle_fans",
    "BUILTINS",
    "tetrahedron",
    "octahedron",
    "icosahedron",
    "cube",
    "torus",
    "grid",
    "irregular",
    "Edges",
    "OneRings",
    "edges",
    "one_rings",
    "valences",
    "vertex_faces",
    "boundary_vertices",
    "boundary_loops",
    "connected_components",
    "extraordinary_vertices",
    "nonmanifold_vertices",
    "describe",
    "format_info",
    "markdown_table",
]
