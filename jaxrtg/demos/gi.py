"""Demo part: instant radiosity with imperfect shadow maps on the GI Cornell box.

Writes ``gi/frame.png`` (direct / indirect / total / Mitsuba reference (direct + one bounce) /
error map, each panel titled, the error map with its scale), ``gi/isms.png`` (a few VPLs' ISMs:
raw splats, after pull-push, exact depth by ray casting, one colour scale per row) and
``gi/cut_vs_uniform.png`` (agreement of the ISM shadow tests with exact visibility, cut vs
uniform points at the same budget, R = 16, 32, 64)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

ORDER = 70
SIZE = 64
VPLS = 256
SURFELS = 1 << 15


def _frame_figure(res, ref, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxrtg.image import to_display

    err = np.abs(res.image - ref).mean(-1) / max(float(ref.mean()), 1e-12)
    fig, ax = plt.subplots(1, 5, figsize=(17, 3.9))
    panels = [(res.direct, "direct (cube shadow maps)"), (res.indirect, "indirect (IR, ISMs)"),
              (res.image, "total = direct + indirect"), (ref, "Mitsuba 3 (direct + 1 bounce)")]
    for a, (img, title) in zip(ax, panels):
        a.imshow(to_display(img), interpolation="nearest")
        a.set_title(title, fontsize=10)
    im = ax[4].imshow(err, cmap="magma", vmin=0, vmax=1, interpolation="nearest")
    ax[4].set_title("|total - Mitsuba| / Mitsuba mean", fontsize=10)
    fig.colorbar(im, ax=ax[4], fraction=0.046)
    for a in ax:
        a.axis("off")
    fig.suptitle(f"GI Cornell box {SIZE}x{SIZE}, {res.stats['vpls']} VPLs, ISM R=32 from "
                 f"ManyLoDs cuts ({res.stats['surfels']} surfels)", fontsize=11)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)


def _ism_figure(scene, tree, vpls, path, r=32):
    import jax.numpy as jnp
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import jaxrtg.gi as gi
    from jaxrtg.gi.paraboloid import frame, unproject

    m = gi.ism(tree, vpls, r)
    picks = np.linspace(0, len(vpls) - 1, 4).astype(int)
    caster = gi.RayCaster(scene.vertices, scene.faces)
    fig, ax = plt.subplots(len(picks), 3, figsize=(9, 3 * len(picks)))
    yy, xx = np.mgrid[0:r, 0:r] + 0.5
    for row, j in enumerate(picks):
        n = vpls.normal[j:j + 1]
        t, b = frame(n)
        w, ok = unproject(jnp.asarray(np.stack([xx, yy], -1).reshape(-1, 2)), n, t, b, r)
        w, ok = np.asarray(w), np.asarray(ok)
        p = np.asarray(vpls.position[j])
        _, dist, _ = caster.intersect(np.tile(p, (len(w), 1)) + 1e-3 * w, w)
        exact = np.where(ok & np.isfinite(dist), dist, np.nan).reshape(r, r)
        vmax = np.nanmax(exact)
        for col, (img, title) in enumerate([(np.asarray(m.raw[j]), "raw splats (cut)"),
                                            (np.asarray(m.depth[j]), "after pull-push"),
                                            (exact, "exact (Embree)")]):
            im = ax[row, col].imshow(np.where(np.isfinite(img), img, np.nan), vmin=0, vmax=vmax,
                                     interpolation="nearest")
            ax[row, col].set_title(f"VPL {j}: {title}", fontsize=9)
            ax[row, col].axis("off")
        fig.colorbar(im, ax=ax[row].tolist(), fraction=0.02, label="distance (mm)")
    fig.suptitle("ISMs (paraboloid, R=32; white: nothing splatted / hit)", fontsize=11)
    fig.savefig(path, dpi=80, bbox_inches="tight")
    plt.close(fig)


def _agreement_figure(scene, tree, vpls, path):
    import jax.numpy as jnp
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import jaxrtg.gi as gi

    rec = gi.surfels(scene, 2048, seed=5)
    caster = gi.RayCaster(scene.vertices, scene.faces)
    exact = gi.exact_visibility(caster, vpls, rec.position, rec.normal)
    mask = np.asarray(gi.pair_mask(rec.position, rec.normal, vpls.position, vpls.normal))
    res = (16, 32, 64)
    curves = {}
    for points in ("cut", "uniform"):
        curves[points] = []
        for r in res:
            m = gi.ism(tree, vpls, r, points=points)
            vis = gi.ism_pair_visibility(m.depth, vpls.position, vpls.normal,
                                         jnp.asarray(rec.position), jnp.asarray(rec.normal),
                                         resolution=r)
            curves[points].append(100 * gi.agreement(np.asarray(vis), exact, mask)["agree"])
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for points, ys in curves.items():
        ax.plot(res, ys, "o-", label=f"points={points!r}")
    ax.set_xscale("log", base=2)
    ax.set_xticks(res, [str(r) for r in res])
    ax.set_xlabel("ISM resolution R")
    ax.set_ylabel("shadow tests agreeing with exact (%)")
    ax.set_title("ISM visibility vs Embree, same point budget", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return curves


def run(out: Path) -> list[dict]:
    import jaxrtg.gi as gi
    from jaxrtg.image import read

    folder = out / "gi"
    folder.mkdir(parents=True, exist_ok=True)
    scene = gi.gi_cornell_box(width=SIZE, height=SIZE)
    res = gi.render(scene, vpls=VPLS, spp=4, surfels=SURFELS)
    refs = Path(__file__).resolve().parents[2] / "benchmarks" / "references" / "gi"
    ref = sum(read(refs / f"cornell_{SIZE}_{k}_seed0.exr") for k in ("direct", "bounce1"))
    _frame_figure(res, ref, folder / "frame.png")
    tree = gi.surfel_tree(gi.surfels(scene, SURFELS, seed=0))
    vpls = gi.sample_vpls(gi.reflective_shadow_maps(scene, resolution=64), VPLS, seed=0)
    _ism_figure(scene, tree, vpls, folder / "isms.png")
    curves = _agreement_figure(scene, tree, vpls.__class__(vpls.position[:64], vpls.normal[:64],
                                                           vpls.flux[:64]),
                               folder / "cut_vs_uniform.png")
    st = gi.image_stats(res.image, ref)
    return [
        {"what": "GI Cornell box: direct / indirect / total / Mitsuba / error",
         "file": str(folder / "frame.png"),
         "mean vs Mitsuba": f"{100 * np.max(np.abs(st['mean_rel'])):.2f} %",
         "ms": ", ".join(f"{k} {v:.0f}" for k, v in res.stats["ms"].items())},
        {"what": "ISMs: raw splats, pull-push, exact depth", "file": str(folder / "isms.png")},
        {"what": "cut vs uniform agreement (%) at R=16/32/64",
         "file": str(folder / "cut_vs_uniform.png"),
         "cut": " / ".join(f"{v:.1f}" for v in curves["cut"]),
         "uniform": " / ".join(f"{v:.1f}" for v in curves["uniform"])},
    ]
