"""Surfels: stratified allocation, positions on their faces, albedo with textures."""

from __future__ import annotations

import numpy as np
from hypothesis import given, strategies as st

import jaxrtg.gi as gi
import reference.gi as ref


@given(st.lists(st.sampled_from([0.0, 1e-6, 0.5, 1.0, 3.0, 10.0]), min_size=1, max_size=12),
       st.integers(1, 200))
def test_allocation_sums_to_n_and_serves_every_face(areas, n):
    a = np.asarray(areas)
    if a.sum() == 0:
        a[0] = 1.0
    c = gi.face_allocation(a, n)
    assert c.sum() == n and (c >= 0).all()
    assert (c[a == 0] == 0).all()
    positive = a > 0
    if n >= positive.sum():
        assert (c[positive] >= 1).all()
    else:
        assert (np.abs(c - n * a / a.sum()) < 1 + 1e-9).all()


def test_allocation_pinned_cases():
    assert gi.face_allocation([1, 0, 1e-9, 5], 3).tolist() == [1, 0, 1, 1]
    assert gi.face_allocation([1, 1, 1], 2).tolist() == [1, 1, 0]


def test_surfels_lie_on_their_faces_and_cover_the_area(scene):
    s = gi.surfels(scene, 3000, seed=1)
    assert len(s) == 3000
    t = scene.vertices[scene.faces]
    area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    np.testing.assert_allclose(s.area.sum(), area.sum(), rtol=1e-5)
    assert (np.bincount(s.face, minlength=scene.num_faces) >= 1).all()
    b = s.bary.astype(np.float64)
    assert (b >= 0).all() and (b.sum(1) <= 1 + 1e-6).all()
    tri = t[s.face]
    p = tri[:, 0] + b[:, :1] * (tri[:, 1] - tri[:, 0]) + b[:, 1:] * (tri[:, 2] - tri[:, 0])
    np.testing.assert_allclose(s.position, p, atol=1e-3)
    fn = ref.face_normals(scene)[s.face]
    np.testing.assert_allclose(s.normal, fn, atol=1e-5)
    # stratified: every 1/8 of a wall's quad gets its share (no clumps)
    back = np.isin(s.face, [4, 5])                      # the back wall (z = 559.2)
    assert np.allclose(s.position[back, 2], 559.2)
    counts = np.histogram(s.position[back, 0], bins=8, range=(0, 556))[0]
    assert counts.min() > 0.5 * counts.mean()


def test_albedo_follows_the_texture(scene):
    tex = gi.gi_cornell_box(floor_texture="checker")
    s = gi.surfels(tex, 4000, seed=2)
    expected = ref.albedo(tex, s.face, s.bary.astype(np.float64))
    np.testing.assert_allclose(s.albedo, expected, atol=1e-4)   # float32 uv at texel edges
    floor = np.isin(s.face, [0, 1])
    assert len(np.unique(np.round(s.albedo[floor, 0], 3))) > 2   # the checker shows


def test_moved_surfels_follow_their_faces(scene):
    s = gi.surfels(scene, 1000, seed=3)
    shift = np.array([10.0, 0.0, -5.0])
    m = s.moved(scene.vertices + shift, scene.faces)
    np.testing.assert_allclose(m.position, s.position + shift, atol=1e-3)
    np.testing.assert_allclose(m.area, s.area, rtol=1e-5)
