"""Normals: unit length, outward, close to a sphere's, exact limit normals (against the
reference's limit tangents and against finite differences of limit positions), for loop and
catmark, and finite unit normals for any finite float32 input scale."""

from __future__ import annotations

import numpy as np
import pytest

import jaxrtg
from reference import subdiv as ref
from tests.subdiv.util import diagonal, match, mesh

QUADS = {"cube": lambda: jaxrtg.mesh.cube(quads=True)}


def _mesh(name):
    return QUADS[name]() if name in QUADS else mesh(name)


def _angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1, 1)))


def _face_normals(P, F):
    if F.shape[1] == 3:
        return np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    return np.cross(P[F[:, 2]] - P[F[:, 0]], P[F[:, 3]] - P[F[:, 1]])


def _host_limit(p, vertices):
    """(positions, unit limit normals) of a ``normals="limit"`` plan through its host twin,
    float64: the normalized cross product of the two limit tangents, as evaluate computes it."""
    V = np.asarray(vertices, np.float64)
    n = np.cross(p.to_scipy("tangent_u") @ V, p.to_scipy("tangent_v") @ V)
    return p.to_scipy() @ V, n / np.linalg.norm(n, axis=1, keepdims=True)


@pytest.mark.parametrize("normals", ["shading", "limit"])
@pytest.mark.parametrize("name,scheme", [("ico4.obj", "loop"), ("irregular", "loop"),
                                         ("tetrahedron", "loop"), ("cube", "catmark"),
                                         ("irregular", "catmark")])
def test_normals_unit_and_outward_on_closed_meshes(normals, name, scheme):
    m = _mesh(name)
    p = jaxrtg.subdiv.plan(m.faces, level=2, normals=normals, scheme=scheme)
    out = jaxrtg.subdiv.evaluate(p, np.asarray(m.vertices, np.float32))
    N, P = np.asarray(out.normals, np.float64), np.asarray(out.positions, np.float64)
    assert np.abs(np.linalg.norm(N, axis=1) - 1).max() < 1e-5
    fn = _face_normals(P, p.faces)   # outward: the normals agree with the faces' orientation
    assert np.all(np.einsum("ij,ij->i", fn, N[p.faces[:, 0]]) > 0)


@pytest.mark.parametrize("normals,tol", [("shading", 2.0), ("limit", 2.0)])
def test_normals_near_sphere_normals(normals, tol):
    """ico4's vertices lie on a sphere; its Loop surface is a slightly shrunk sphere, so the
    surface normal is within a couple of degrees of the radial direction."""
    m = mesh("ico4.obj")
    V = np.asarray(m.vertices) - np.asarray(m.vertices).mean(0)
    r = np.linalg.norm(V, axis=1)
    assert r.std() < 1e-3 * r.mean()
    p = jaxrtg.subdiv.plan(m.faces, level=3, normals=normals, limit=normals == "limit")
    out = jaxrtg.subdiv.evaluate(p, V.astype(np.float32))
    ang = _angle_deg(np.asarray(out.normals, np.float64), np.asarray(out.positions, np.float64))
    assert ang.max() < tol, ang.max()


@pytest.mark.parametrize("name,scheme,opts", [
    ("irregular", "loop", {}), ("sphere_low.off", "loop", {"beta": "loop"}),
    ("vertex_onering.off", "loop", {}), ("irregular", "catmark", {}),
    ("cube", "catmark", {"creases": ([[0, 2], [2, 3]], 10.0)}), ("grid", "catmark", {"boundary": "edgecorner"}),
])
def test_limit_normals_orthogonal_to_reference_limit_tangents(name, scheme, opts):
    """normals="limit" tables (through the host twin; the jit program's limit normals are
    checked against OpenSubdiv's tangents below) against the reference's L steps followed by
    its limit tangent masks."""
    m = _mesh(name)
    level = 2
    p = jaxrtg.subdiv.plan(m.faces, level=level, limit=True, normals="limit", scheme=scheme, **opts)
    positions, normals = _host_limit(p, m.vertices)
    r = ref.plan(m.faces, level=level, limit=True, normals="limit", scheme=scheme, **opts)
    V = np.asarray(m.vertices)
    used = np.unique(r.faces)
    pos = (r.matrix @ V)[used]
    t1, t2 = (t @ V for t in r.tangents)
    idx = used[match(positions, pos, 1e-12 * diagonal(V))]
    N = normals
    for t in (t1[idx], t2[idx]):
        t = t / np.linalg.norm(t, axis=1, keepdims=True)
        assert np.abs(np.sum(N * t, 1)).max() < 1e-9
    assert np.mean(np.einsum("ij,ij->i", np.cross(t1[idx], t2[idx]), N) > 0) > 0.99


@pytest.mark.parametrize("name,scheme", [("irregular", "loop"), ("irregular", "catmark")])
def test_limit_normals_against_finite_differences_of_limit_positions(name, scheme):
    """The plan's tables through its host twin (the jit normals equal the same tangents' cross
    product: the OpenSubdiv and reference tangent tests above and below). At the interior dyadic points of every patch the cross product of central differences of
    the limit positions along the two grid directions converges to the limit normal: the median
    angle falls about 4x per level (second-order differences; measured 3.9-4.0x), the 99th
    percentile (points next to extraordinary vertices) stays under a degree at level 4."""
    m = _mesh(name)
    worst = []
    for level in (3, 4):
        p = jaxrtg.subdiv.plan(m.faces, level=level, limit=True, normals="limit", scheme=scheme)
        P, N = _host_limit(p, m.vertices)
        pts, _ = p.tessellation
        n = p.segments
        ij = {tuple(x): k for k, x in enumerate(pts.tolist())}
        rows, du, dv = [], [], []
        for (i, j), k in ij.items():
            if (i + 1, j) in ij and (i - 1, j) in ij and (i, j + 1) in ij and (i, j - 1) in ij:
                rows.append(k)
                du.append((ij[(i + 1, j)], ij[(i - 1, j)]))
                dv.append((ij[(i, j + 1)], ij[(i, j - 1)]))
        assert rows and n >= 4
        live = ~p.coarse_hole
        W = p.weld[live]
        du, dv = np.array(du), np.array(dv)
        fd = np.cross(P[W[:, du[:, 0]]] - P[W[:, du[:, 1]]], P[W[:, dv[:, 0]]] - P[W[:, dv[:, 1]]])
        ang = _angle_deg(fd.reshape(-1, 3), N[W[:, rows]].reshape(-1, 3))
        worst.append((np.median(ang), np.percentile(ang, 99)))
    (m3, _), (m4, p99) = worst
    assert 3.0 < m3 / m4 < 5.0 and m4 < 0.1 and p99 < 1.0, worst


def test_shading_normals_stay_close_to_limit_normals(x64):
    """Subdivision shading subdivides the coarse normal field, which converges to a smooth field
    close to (not equal to) the limit surface's normals: a degree or so on average, up to ~10
    degrees next to the valence-3 and valence-8 vertices of this mesh."""
    m = mesh("irregular")
    for level in (1, 3):
        a = jaxrtg.subdiv.evaluate(jaxrtg.subdiv.plan(m.faces, level=level), m.vertices).normals
        b = _host_limit(jaxrtg.subdiv.plan(m.faces, level=level, normals="limit"), m.vertices)[1]
        ang = _angle_deg(np.asarray(a), b)
        assert ang.mean() < 2.0 and ang.max() < 15.0, (level, ang.mean(), ang.max())


@pytest.mark.parametrize("normals", ["shading", "limit"])
@pytest.mark.parametrize("scale", [1e-20, 1e-10, 1.0, 1e10, 1e20, 1e30])
def test_unit_normals_at_any_finite_float32_scale(normals, scale):
    """Cross products of float32 coordinates over- or underflow at 1e20 or 1e-20: the normals are
    computed from positions scaled by 1 / max |coordinate| (the bug: all-zero normals at 1e10
    and 1e-20, NaN at 1e20)."""
    m = mesh("irregular")
    p = jaxrtg.subdiv.plan(m.faces, level=2, normals=normals)
    V = np.asarray(m.vertices, np.float64)
    base = np.asarray(jaxrtg.subdiv.evaluate(p, V.astype(np.float32)).normals)
    out = jaxrtg.subdiv.evaluate(p, (V * scale).astype(np.float32))
    N = np.asarray(out.normals)
    assert np.all(np.isfinite(N)) and np.abs(np.linalg.norm(N, axis=1) - 1).max() < 1e-5
    assert _angle_deg(N, base).max() < 0.1
    assert np.all(np.isfinite(np.asarray(out.positions)))


@pytest.mark.parametrize("normals", ["shading", "limit"])
def test_catmark_and_adaptive_unit_normals_at_extreme_scales(normals):
    """The scale bug for quads and for adaptive's normals: one plan, one program, three scales
    whose float32 cross products over- or underflow without the rescaling."""
    m = jaxrtg.mesh.cube(quads=True)
    p = jaxrtg.subdiv.plan(m, level=2, scheme="catmark", normals=normals)
    V = np.asarray(m.vertices, np.float64)
    base = np.asarray(jaxrtg.subdiv.evaluate(p, V.astype(np.float32)).normals)
    levels = np.full(len(p.coarse_edges), 2)
    for scale in (1e-20, 1e20, 1e30):
        Vs = (V * scale).astype(np.float32)
        for N in (np.asarray(jaxrtg.subdiv.evaluate(p, Vs).normals),
                  np.asarray(jaxrtg.subdiv.adaptive(p, Vs, levels=levels).normals)):
            assert np.all(np.isfinite(N)) and np.abs(np.linalg.norm(N, axis=1) - 1).max() < 1e-5, scale
        assert _angle_deg(np.asarray(jaxrtg.subdiv.evaluate(p, Vs).normals), base).max() < 0.1


OSD_TANGENTS = {"catmark_cube": ("creases", "opensubdiv", "catmark_cube.obj"),
                "loop_icosahedron": ("creases", "opensubdiv", "loop_icosahedron.obj"),
                "spot_control_mesh": ("quad", "spot_control_mesh.obj"), "irregular": None}


@pytest.mark.parametrize("name", sorted(OSD_TANGENTS))
def test_limit_normals_equal_opensubdiv_limit_tangents(name, x64):
    """normals="limit" against OpenSubdiv's own limit tangents (``PrimvarRefiner::Limit``, level 2;
    tests/subdiv/data/osd_tangents.npz, written by make_osd_tangents.py): the normal is the
    normalized cross product of the same two tangents, to float64 rounding."""
    from pathlib import Path

    from tests.conftest import shared_path

    z = np.load(Path(__file__).parent / "data" / "osd_tangents.npz")
    rel = OSD_TANGENTS[name]
    m = jaxrtg.mesh.irregular() if rel is None else jaxrtg.mesh.load(shared_path("meshes", *rel))
    scheme = str(z[f"{name}_scheme"])
    p = jaxrtg.subdiv.plan(m, level=int(z["level"]), scheme=scheme, limit=True, normals="limit",
                           **({"beta": "loop"} if scheme == "loop" else {}))
    out = jaxrtg.subdiv.evaluate(p, np.asarray(m.vertices))
    P = z[f"{name}_positions"]
    used = np.unique(z[f"{name}_faces"])
    idx = used[match(np.asarray(out.positions), P[used], 1e-12 * diagonal(P[used]))]
    n = np.cross(z[f"{name}_t1"], z[f"{name}_t2"])[idx]
    assert _angle_deg(n, np.asarray(out.normals)).max() < 1e-5
