"""jaxrtg.subdiv: subdivision surfaces (Loop, Catmull-Clark, bilinear) with basis function tables.

``plan(faces, level=L, scheme=...)`` is host precompute from the faces and tags alone (initial
steps, patches, tables, welding); ``evaluate(plan, vertices)`` is one jit program per frame;
``adaptive(plan, vertices, ...)`` tessellates each face at its own dyadic level, crack-free.

Example:
    >>> import jaxrtg
    >>> m = jaxrtg.mesh.icosahedron()
    >>> p = jaxrtg.subdiv.plan(m.faces, level=3)
    >>> out = jaxrtg.subdiv.evaluate(p, m.vertices)
    >>> out.positions.shape, p.faces.shape
    ((642, 3), (1280, 3))
"""

from jaxrtg.subdiv.adaptive import Tessellation, adaptive
from jaxrtg.subdiv.evaluate import Subdivided, evaluate
from jaxrtg.subdiv.plan import Plan, plan, tag_options
from jaxrtg.subdiv.stencil import Stencil
from jaxrtg.subdiv.substitutes import SubstitutePlan, substitute, substitute_plan, vertex_normals
from jaxrtg.subdiv.tables import BasisTable

__all__ = [
    "plan",
    "evaluate",
    "adaptive",
    "tag_options",
    "Plan",
    "Subdivided",
    "Tessellation",
    "Stencil",
    "BasisTable",
    "substitute",
    "substitute_plan",
    "SubstitutePlan",
    "vertex_normals",
]
