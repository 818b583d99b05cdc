"""Instant radiosity frames: ``Renderer`` (explicit state between frames) and ``render``.

One frame, stage by stage (each timed in ``stats["ms"]``, results blocked on):

1. ``surfels``, ``tree`` (first frame) or ``refit`` (moved geometry): the surfels and their
   ManyLoDs tree (``lod.build_tree`` / ``lod.refit``, same topology);
2. ``gbuffer``: the camera's G-buffer (``raster.gbuffer``) and albedo: the receivers;
3. ``shadow_maps``, ``direct``: cube shadow maps and direct light (or exact shadow rays);
4. ``rsm``, ``vpls``: cube RSMs and VPLs drawn from them;
5. ``cut``, ``ism_splat``, ``pull_push``: the VPLs' ISMs (the cut by ``lod.update`` of the
   previous frame's cut when there is one and the VPLs moved a little, :func:`small_motion`,
   else a fresh ``lod.cut`` over its buffers) — or ``visibility``: Embree shadow rays (exact);
6. ``gather``: the indirect light, chunked over VPLs (interleaved and blurred when asked).

State is explicit: :meth:`Renderer.frame` takes the previous :class:`FrameState` (or None)
and returns a new one; the previous state's cut is consumed (handed to ``lod.update``), so a
state must not be used twice.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from jaxrtg import lod
from jaxrtg.errors import InputError
from jaxrtg.gi.cubemap import cube_visibility, light_arrays, shadow_maps
from jaxrtg.gi.direct import direct_radiance
from jaxrtg.gi.exact import RayCaster
from jaxrtg.gi.frame import GIResult, sample_receivers, timed
from jaxrtg.gi.gather import default_clamp, exact_visibility, gather
from jaxrtg.gi.interleave import interleaved_gather
from jaxrtg.gi.ism import POINT_SETS, TAU, hemisphere_views, ism
from jaxrtg.gi.materials import albedo_table
from jaxrtg.gi.pbgi import pbgi_frame
from jaxrtg.gi.rsm import reflective_shadow_maps, sample_vpls
from jaxrtg.gi.surfels import surfel_tree, surfels
from jaxrtg.gi.validate import (check_camera, check_clamp, check_count, check_power_of_two,
                                check_scene)
from jaxrtg.raster import gbuffer

__all__ = ["GIResult", "FrameState", "Renderer", "render", "VISIBILITY"]

VISIBILITY = ("ism", "exact")


@dataclasses.dataclass(frozen=True)
class FrameState:
    """What a frame leaves for the next: ``vertices`` and ``faces`` it was rendered with, its
    ``surfels`` and ``tree``, and the VPLs' ``cut`` (consumed by the next frame)."""

    vertices: np.ndarray
    faces: np.ndarray
    surfels: object
    tree: object
    cut: object


@dataclasses.dataclass(frozen=True)
class Renderer:
    """Instant radiosity with ISMs (or exact visibility), frame after frame.

    Options (keyword-only, checked at construction):
        vpls: VPLs per frame (>= 1).
        visibility: ``"ism"`` (cube shadow maps for direct light, ISMs for VPLs) or
            ``"exact"`` (Embree shadow rays for both).
        ism_resolution: R of the ISMs, a power of two.
        points: ``"cut"`` or ``"uniform"`` (see :func:`~jaxrtg.gi.ism`).
        tau: the cut threshold (default :data:`~jaxrtg.gi.ism.TAU`).
        surfels: surfels of the tree (ISMs).
        clamp: d_min (scene units); None for :func:`~jaxrtg.gi.default_clamp` (2 % of the
            scene diagonal).
        spp: G-buffer samples per pixel (rotated pattern, box filter).
        shadow_resolution, rsm_resolution: texels per cube face.
        interleave: k: each pixel of a k x k tile gathers 1/k^2 of the VPLs (weighted k^2),
            then a geometry-aware k x k blur (1 = off).
        seed: seeds surfels, VPL strata and uniform subsets (fixed across frames).
        coherent_vpls: draw the VPLs by :func:`~jaxrtg.gi.sample_vpls`'s ``coherent``
            sampling, so that a light moved a little moves them a little and the next frame's
            cut is a cheap ``lod.update`` (default for frame sequences; :func:`render`, one
            frame, uses the flat stratified sampling).
        devices: devices to shard the gather's VPL axis over (None: the default device).
    """

    vpls: int = 1024
    visibility: str = "ism"
    ism_resolution: int = 32
    points: str = "cut"
    tau: float = TAU
    surfels: int = 1 << 18
    clamp: float | None = None
    spp: int = 1
    shadow_resolution: int = 512
    rsm_resolution: int = 128
    interleave: int = 1
    seed: int = 0
    coherent_vpls: bool = True
    devices: tuple | None = None

    def __post_init__(self):
        check_count(self.vpls, "vpls")
        check_count(self.surfels, "surfels")
        check_count(self.spp, "spp")
        check_count(self.shadow_resolution, "shadow_resolution")
        check_count(self.rsm_resolution, "rsm_resolution")
        check_count(self.interleave, "interleave")
        check_power_of_two(self.ism_resolution, "ism_resolution")
        if self.visibility not in VISIBILITY:
            raise InputError(f"visibility must be one of {VISIBILITY}, got {self.visibility!r}")
        if self.points not in POINT_SETS:
            raise InputError(f"points must be one of {POINT_SETS}, got {self.points!r}")
        if not (isinstance(self.tau, (int, float)) and np.isfinite(self.tau) and self.tau > 0):
            raise InputError(f"tau must be a finite number > 0, got {self.tau!r}")
        if self.clamp is not None:
            check_clamp(self.clamp)
        if self.devices is not None:
            object.__setattr__(self, "devices", tuple(self.devices))

    def _geometry(self, scene, state, ms):
        if state is not None and state.faces.shape == scene.faces.shape \
                and np.array_equal(state.faces, scene.faces):
            if np.array_equal(state.vertices, scene.vertices):
                return state.surfels, state.tree, state.cut
            s = state.surfels.moved(scene.vertices, scene.faces)
            tree = timed(ms, "refit", lod.refit, state.tree, s.position, s.normal, s.area,
                          albedo=s.albedo)
            return s, tree, state.cut
        if state is not None:
            raise InputError("a FrameState can only follow frames of the same faces (topology); "
                             "pass state=None for a new scene")
        s = surfels(scene, self.surfels, seed=self.seed)
        ms["surfels"] = 0.0
        tree = timed(ms, "tree", surfel_tree, s)
        return s, tree, None

    def frame(self, scene, camera=None, state: FrameState | None = None, *, progress=None):
        """Render one frame of ``scene`` (moved vertices or lights since ``state``'s frame are
        fine; faces must stay). Returns ``(GIResult, FrameState)``; ``state`` is consumed.
        ``progress``: optional callable, called with each stage's name as it starts."""
        check_scene(scene)
        camera = check_camera(scene, camera)
        ms: dict = {} if progress is None else {"_progress": progress}
        stats: dict = {}
        clamp = default_clamp(scene) if self.clamp is None else float(self.clamp)
        exact = self.visibility == "exact"
        caster = RayCaster(scene.vertices, scene.faces) if exact else None
        if not exact:
            s, tree, previous = self._geometry(scene, state, ms)
        g = timed(ms, "gbuffer", gbuffer, scene, camera, spp=self.spp)
        x, nx, rho = timed(ms, "gbuffer", sample_receivers, g, albedo_table(scene))
        lp, lpow = (jnp.asarray(a, jnp.float32) for a in light_arrays(scene))
        if exact:
            vis_d = timed(ms, "direct", lambda: jnp.asarray(np.stack([
                caster.visible(np.asarray(x), np.broadcast_to(p, (x.shape[0], 3)))
                for p in light_arrays(scene)[0]]), jnp.float32))
        else:
            maps = timed(ms, "shadow_maps", shadow_maps, scene,
                          resolution=self.shadow_resolution)
            vis_d = timed(ms, "direct", cube_visibility, maps, x, nx)
        direct = timed(ms, "direct", direct_radiance, lp, lpow, x, nx, rho, vis_d)
        rsm = timed(ms, "rsm", reflective_shadow_maps, scene, resolution=self.rsm_resolution)
        vpls = timed(ms, "vpls", sample_vpls, rsm, self.vpls, seed=self.seed,
                     coherent=bool(self.coherent_vpls))
        if exact:
            data = timed(ms, "visibility", exact_visibility, caster, vpls, x, nx)
            new_state = None
        else:
            cut, updated = None, False
            if self.points == "cut" and previous is not None:
                views = hemisphere_views(vpls, self.ism_resolution)
                updated = small_motion(previous, views, tree)
                # (views that jump: a fresh cut over the previous cut's buffers, see
                # small_motion)
                cut = timed(ms, "cut", lod.update if updated else _fresh_cut, tree, previous,
                             views, self.tau)
            if progress is not None:
                progress("ism")
            maps_i = ism(tree, vpls, self.ism_resolution, points=self.points, tau=self.tau,
                         seed=self.seed, cut=cut)
            for k, v in maps_i.stats["ms"].items():
                name = {"splat": "ism_splat"}.get(k, k)
                ms[name] = ms.get(name, 0.0) + v
            data = maps_i.depth
            st = maps_i.stats
            stats.update(cut_pairs=st["splats"],
                         points_per_map=float(np.mean(st["points_per_map"])),
                         footprints=st["footprints"], empty_before=st["empty_before"],
                         empty_after=st["empty_after"], overflow=st["overflow"],
                         cut_update=updated)
            new_state = FrameState(scene.vertices, scene.faces, s, tree, maps_i.cut)
        h, w, spp = g.tri_id.shape
        kw = dict(visibility=self.visibility, data=data, clamp=clamp,
                  resolution=self.ism_resolution, devices=self.devices)
        if self.interleave > 1:
            indirect = timed(ms, "gather", interleaved_gather, x, nx, rho, vpls, g,
                              self.interleave, **kw)
        else:
            indirect = timed(ms, "gather", gather, x, nx, rho, vpls, **kw)
        to_img = lambda a: np.asarray(a, np.float32).reshape(h, w, spp, 3).mean(axis=2)  # noqa
        d, i = to_img(direct), to_img(indirect)
        ms.pop("_progress", None)
        stats.update(ms={k: round(v, 3) for k, v in ms.items()}, vpls=len(vpls),
                     receivers=int(x.shape[0]), clamp=clamp,
                     surfels=None if exact else len(s))
        return GIResult(d, i, d + i, stats), new_state


#: a view "jumps" when it moves more than this fraction of the tree's root diameter or its
#: axis turns by more than :data:`JUMP_COS` (cosine) ...
JUMP_DISTANCE = 0.01
JUMP_COS = float(np.cos(np.radians(5.0)))
#: ... and a frame takes a fresh cut when more than this fraction of its views jump
JUMP_FRACTION = 0.25


def small_motion(previous, views, tree) -> bool:
    """Whether ``lod.update`` of ``previous`` (the last frame's cut) to ``views`` should beat
    a fresh cut: at most :data:`JUMP_FRACTION` of the views jump (see :data:`JUMP_DISTANCE`,
    :data:`JUMP_COS`) from the previous cut's view poses.

    The rule (docs/gi.md, docs/lod.md): an update pays only when the views move a little, as
    the VPLs do when the light moves a little (:func:`~jaxrtg.gi.sample_vpls`, ``coherent``, keeps them near
    their previous places); its work grows with the items that change, and a view that jumps
    changes most of its cut, so many jumping views cost more than a fresh cut (measured in
    ``benchmarks/results/lod_dynamic.md``)."""
    pose = previous.state.pose
    d = np.linalg.norm(views.positions - pose[:, :3], axis=1)
    turn = np.sum(views.directions * pose[:, 3:], axis=1)
    jumps = (d > JUMP_DISTANCE * 2 * tree.root_sphere[3]) | (turn < JUMP_COS)
    return bool(np.mean(jumps) <= JUMP_FRACTION)


def _fresh_cut(tree, previous, views, tau):
    return lod.cut(tree, views, tau, out=previous)


def render(scene, camera=None, *, method: str = "ir", vpls: int = 1024, visibility: str = "ism",
           ism_resolution: int = 32, tau: float = TAU, clamp: float | None = None, spp: int = 1,
           seed: int = 0, **options) -> GIResult:
    """Instant radiosity of ``scene`` through ``camera`` (default ``scene.camera``): one frame
    of a fresh :class:`Renderer` (``options``: its other fields, e.g. ``points``,
    ``surfels``, ``interleave``, ``devices``).

    Args:
        method: ``"ir"`` (instant radiosity) or ``"pbgi"`` (point-based GI by
            micro-rendering, :func:`jaxrtg.gi.pbgi.pbgi_frame`: ``options`` ``surfels``,
            ``micro_resolution``, ``receivers`` ("pixels" or "stride:k"), ``bounces``,
            ``shadow_resolution``; ``vpls``, ``visibility``, ``ism_resolution``, ``clamp`` unused).
        vpls: number of virtual point lights.
        visibility: ``"ism"`` (shadow maps for direct light, imperfect shadow maps from the
            VPLs' cuts for indirect) or ``"exact"`` (Embree shadow rays for both).
        ism_resolution: R of the R x R paraboloid ISM per VPL, a power of two.
        tau: the cut's threshold in ISM pixels (see ``jaxrtg.gi.TAU``).
        clamp: distance clamp of the gather (None: the scene's default).
        spp: G-buffer samples per pixel.
        seed: seed of the VPL and surfel sampling.

    Returns:
        :class:`GIResult`: direct, indirect, image (H, W, 3) float32 linear radiance, stats.

    Example:
        >>> r = jaxrtg.gi.render(jaxrtg.gi.gi_cornell_box(), vpls=256)     # doctest: +SKIP
        >>> r.image.shape, sorted(r.stats["ms"])                           # doctest: +SKIP
    """
    if method == "pbgi":  # point-based GI by micro-rendering (jaxrtg/gi/pbgi.py)
        return pbgi_frame(scene, camera, tau=tau, spp=spp, seed=seed, **options)
    if method != "ir":
        raise InputError(f"method must be 'ir' (instant radiosity) or 'pbgi' (point-based GI), "
                         f"got {method!r}")
    options.setdefault("coherent_vpls", False)  # (one frame: the flat stratified VPLs)
    renderer = Renderer(vpls=vpls, visibility=visibility, ism_resolution=ism_resolution, tau=tau,
                        clamp=clamp, spp=spp, seed=seed, **options)
    return renderer.frame(scene, camera)[0]
