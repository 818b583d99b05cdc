"""jaxrtg.subdiv: Loop subdivision surfaces evaluated with basis function tables.

``plan(faces, level=L)`` is host precompute from the faces alone (stencils, patches, tables,
welding); ``evaluate(plan, vertices)`` is one jit function per frame.

Example:
    >>> import jaxrtg
    >>> m = jaxrtg.mesh.icosahedron()
    >>> p = jaxrtg.subdiv.plan(m.faces, level=3)
    >>> out = jaxrtg.subdiv.evaluate(p, m.vertices)
    >>> out.positions.shape, p.faces.shape
    ((642, 3), (1280, 3))
"""

from jaxrtg.subdiv.evaluate import Subdivided, evaluate
from jaxrtg.subdiv.evaluate_into import empty_output, evaluate_into
from jaxrtg.subdiv.plan import Group, NormalTable, Plan, output_size, plan
from jaxrtg.subdiv.rules import LimitStencil, beta_weight, limit_stencil, loop_step
from jaxrtg.subdiv.stencil import Stencil
from jaxrtg.subdiv.substitutes import SubstitutePlan, substitute, substitute_plan, vertex_normals
from jaxrtg.subdiv.tables import BasisTable, build_table

__all__ = [
    "plan",
    "evaluate",
    "evaluate_into",
    "empty_output",
    "Plan",
    "Subdivided",
    "Group",
    "NormalTable",
    "Stencil",
    "BasisTable",
    "build_table",
    "LimitStencil",
    "limit_stencil",
    "loop_step",
    "beta_weight",
    "output_size",
    "substitute",
    "substitute_plan",
    "SubstitutePlan",
    "vertex_normals",
]
