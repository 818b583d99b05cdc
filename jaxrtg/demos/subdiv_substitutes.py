"""Demo part: the substitutes for subdivision beside BFT, lit by a strong specular light near an EV.

The thesis's Fig. 0.5: linear, Phong, PN and QAS tessellation and the true Loop surface (BFT) of
the built-in irregular mesh at level 3, seen from above its valence-3 extraordinary vertex with a
point light beside the camera, so that the Blinn–Phong highlight sits on the EV's neighbourhood
where the substitutes' normal fields deviate most. Panels left to right: linear, Phong, PN, QAS,
BFT. Rendered with ``jaxrtg.raster.rasterize`` (4 spp, box resolve), shaded per sample with the
interpolated vertex normals.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ORDER = 31
PANELS = ("linear", "phong", "pn", "qas", "BFT")
LEVEL = 3
SIZE = 224
EV_VALENCE = 3  # look at the built-in irregular mesh's valence-3 extraordinary vertex


def surfaces(level: int = LEVEL):
    """{panel: (positions (N, 3), unit normals (N, 3))} and the shared faces, float32."""
    import jax.numpy as jnp

    import jaxrtg
    from jaxrtg import subdiv

    m = jaxrtg.mesh.irregular()
    V = jnp.asarray(m.vertices, jnp.float32)
    plan = subdiv.plan(m.faces, level=level)
    out = {}
    for name in PANELS[:-1]:
        s = subdiv.substitute(V, m.faces, method=name, level=level)
        out[name] = (np.asarray(s.positions), np.asarray(s.normals))
    b = subdiv.evaluate(plan, V)
    out["BFT"] = (np.asarray(b.positions), np.asarray(b.normals))
    return out, np.asarray(plan.faces), m


def _view(m):
    """Camera and light above the EV, along its limit normal, the light beside the camera."""
    import jax.numpy as jnp

    import jaxrtg
    from jaxrtg import subdiv
    from jaxrtg.scene import Camera

    ev = int(np.flatnonzero(jaxrtg.mesh.valences(m.faces) == EV_VALENCE)[0])
    lim = subdiv.evaluate(subdiv.plan(m.faces, level=1, limit=True, normals="limit"),
                          jnp.asarray(m.vertices, jnp.float32))
    # the level-1 vertex at the EV (source bary 1 at the EV's corner of its source face)
    p1 = subdiv.plan(m.faces, level=1)
    corner = np.asarray(m.faces)[p1.source_face, np.argmax(p1.source_bary, 1)]
    k = int(np.flatnonzero((corner == ev) & (np.asarray(p1.source_bary).max(1) == 1.0))[0])
    p = np.asarray(lim.positions, np.float64)[k]
    n = np.asarray(lim.normals, np.float64)[k]
    side = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    eye = p + 0.7 * n + 0.2 * side
    cam = Camera.look_at(eye, p, np.cross(side, n), 38.0, SIZE, SIZE)
    light = p + 0.7 * n - 0.15 * side
    return cam, eye, light


def shade(positions, normals, faces, cam, eye, light, *, spp: int = 4):
    """(H, W, 3) linear radiance: ambient + Lambert + a sharp Blinn–Phong lobe (exponent 600)."""
    import jaxrtg

    g = jaxrtg.raster.rasterize(positions, faces, cam, spp=spp)
    hit = np.asarray(g.tri_id) >= 0
    P = np.asarray(jaxrtg.raster.interpolate(g, faces, positions), np.float64)
    N = np.asarray(jaxrtg.raster.interpolate(g, faces, normals), np.float64)
    N /= np.maximum(np.linalg.norm(N, axis=-1, keepdims=True), 1e-12)
    L = light - P
    L /= np.linalg.norm(L, axis=-1, keepdims=True)
    Vd = eye - P
    Vd /= np.linalg.norm(Vd, axis=-1, keepdims=True)
    H = L + Vd
    H /= np.linalg.norm(H, axis=-1, keepdims=True)
    ndl = np.clip(np.sum(N * L, -1), 0, None)
    ndh = np.clip(np.sum(N * H, -1), 0, None)
    albedo = np.array([0.55, 0.35, 0.25])
    c = 0.04 + ndl[..., None] * albedo + 1.6 * (ndh ** 600)[..., None] * (ndl > 0)[..., None]
    c = np.where(hit[..., None], c, np.array([0.02, 0.02, 0.03]))
    return c.mean(axis=2)                                            # box resolve over samples


def render(level: int = LEVEL) -> np.ndarray:
    """(H, 5·W + gaps, 3) display-encoded [0, 1] image: one panel per method, in PANELS order."""
    import jaxrtg

    surf, faces, m = surfaces(level)
    cam, eye, light = _view(m)
    panels = [shade(*surf[name], faces, cam, eye, light) for name in PANELS]
    gap = np.ones((SIZE, 3, 3))
    row = [jaxrtg.image.to_srgb(np.clip(p, 0, 1)) for p in panels]
    out = row[0]
    for p in row[1:]:
        out = np.concatenate([out, gap, p], axis=1)
    return _labelled(np.asarray(out), [k * (SIZE + 3) for k in range(len(PANELS))])


LABELS = {"linear": "linear", "phong": "Phong", "pn": "PN", "qas": "QAS", "BFT": "BFT (Loop)"}


def _labelled(img: np.ndarray, xs) -> np.ndarray:
    """The panels' names drawn in their top-left corners (OpenImageIO's built-in font)."""
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(np.ascontiguousarray(img, np.float32))
    for name, x in zip(PANELS, xs):
        oiio.ImageBufAlgo.render_text(buf, int(x) + 8, 22, LABELS[name], 16, "", (1.0, 1.0, 1.0))
    return np.asarray(buf.get_pixels(oiio.FLOAT)).reshape(img.shape)


def run(out: Path) -> list[dict]:
    """Write ``subdiv_substitutes.png`` into ``out``; one summary row."""
    import jaxrtg

    img = render()
    path = Path(out) / "subdiv_substitutes.png"
    jaxrtg.image.write(path, img)
    return [{"what": "substitutes vs BFT near a valence-3 EV, panels: " + ", ".join(PANELS),
             "file": str(path)}]
