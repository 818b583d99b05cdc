"""The device layout of a subdivision plan: the index and weight arrays ``evaluate`` reads,
derived from the plan's host tables while tracing (NumPy; nothing is cached, the plan holds
every table once).

- Initial taps: the rows of ``plan.stencil`` in buckets of similar tap counts (zero-padded);
  their concatenation is the internal order of the coarse vertices.
- Coarse normals (``normals="shading"``): per bucket of coarse vertices with similar face
  counts, their faces (padded with a zero face).
- Tap rows: the coarse vertices' own output points (``plan.vertex_stencil`` and its tangents)
  and every point of the small groups (:data:`SMALL_GROUP_TAPS`), as stencils over the internal
  coarse rows, in buckets; output rows sorted (one scatter per bucket).
- Groups: the other groups, one gather of control points + one matmul with the table rows.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jaxrtg.subdiv.layout import Plan

#: A group with at most this many (output points x control points) is evaluated with the coarse
#: vertices' own points, as padded tap rows (one fused loop for all of them), instead of a
#: gather + matmul + writes of its own: fewer XLA ops (compile time) for a little more work.
SMALL_GROUP_TAPS = 4096
#: At most this many taps of small groups in all (their weights are program constants; their
#: gathers, unlike a group's, fetch every control point once per output point).
SMALL_TAPS_TOTAL = 1 << 16
#: Padding (taps) that a tap count may add to a bucket instead of opening its own (_buckets).
BUCKET_TAPS = 4096


class _Device(NamedTuple):
    """The plan's tables in the layout the program reads (NumPy, derived while tracing)."""

    taps: list          # [(idx (K, n) into V0, w (K, n))] per tap count, internal row order
    internal: np.ndarray  # (V_k,) internal row of each coarse vertex
    faces: np.ndarray   # (F_k, d) coarse faces over internal rows
    normal_taps: list   # [idx (K, n) into faces (F_k = zero pad)] per bucket of coarse vertices
    normal_order: np.ndarray  # (V_k,) row of each internal row in the buckets' concatenation
    rows: list          # [(idx (K, R) internal rows, w (j, K, R), out (R,) output rows)]
    groups: list        # [(gather (S, n) internal rows, table (P' or 3P', S), offset)]


def _buckets(counts, rows=None) -> list:
    """Items (tap count ``counts[i]``, ``rows[i]`` rows, default 1) in buckets of ascending
    count, each padded to its largest count. Greedy from the smallest count: the next count
    joins the current bucket while padding the bucket's rows up to it adds at most
    :data:`BUCKET_TAPS` taps (a bucket of its own costs a few more XLA ops: one gather, one sum
    and the writes)."""
    counts = np.asarray(counts, np.int64)
    rows = np.ones(len(counts), np.int64) if rows is None else np.asarray(rows, np.int64)
    order = np.argsort(counts, kind="stable")
    values, start = np.unique(counts[order], return_index=True)
    per_value = np.add.reduceat(rows[order], start) if len(order) else np.zeros(0, np.int64)
    bounds = list(start) + [len(order)]
    out, first, total, top = [], 0, 0, None
    for v, k, r in zip(range(len(values)), values, per_value):
        if top is not None and (k - top) * total > BUCKET_TAPS:
            out.append(order[bounds[first]:bounds[v]])
            first, total = v, 0
        total += int(r)
        top = int(k)
    if len(order):
        out.append(order[bounds[first]:])
    return out


def _row_taps(plan: Plan, internal: np.ndarray, small: list) -> list:
    """The coarse vertices' own output points and the points of the ``small`` groups as tap
    rows over the internal coarse rows, in buckets of similar tap counts (zero-padded)."""
    chunks = []     # (output rows (R,), idx (K, R), w (j, K, R))
    stencils = [plan.vertex_stencil] + list(plan.vertex_tangents or ())
    for parts in zip(*(s.tap_groups() for s in stencils)):
        rows, idx, _ = parts[0]
        if any(not (np.array_equal(r, rows) and np.array_equal(i, idx)) for r, i, _ in parts):
            raise AssertionError("vertex tangent stencils do not share the position taps")
        chunks.append((rows.astype(np.int64), internal[idx], np.stack([w for _, _, w in parts])))
    for g in small:
        tab = plan.tables[g.config]
        S = tab.weights.shape[1]
        ctrl = internal[plan.patches.controls[g.patches, :S]]          # (n, S)
        P, n = len(g.rows), len(g.patches)
        ws = [tab.weights] + ([tab.tangent_u, tab.tangent_v] if plan.normals == "limit" else [])
        # Output point offset + r * n + k is table row rows[r] of patch k.
        w = np.stack([np.repeat(t[g.rows].T, n, axis=1) for t in ws])  # (j, S, P n)
        chunks.append((g.offset + np.arange(P * n), np.tile(ctrl.T, (1, P)), w))
    out = []
    for b in _buckets([c[1].shape[0] for c in chunks], [len(c[0]) for c in chunks]):
        K = max(chunks[i][1].shape[0] for i in b)
        pad = [K - chunks[i][1].shape[0] for i in b]
        rows = np.concatenate([chunks[i][0] for i in b])
        idx = np.concatenate([np.pad(chunks[i][1], ((0, k), (0, 0))) for i, k in zip(b, pad)], 1)
        w = np.concatenate([np.pad(chunks[i][2], ((0, 0), (0, k), (0, 0))) for i, k in zip(b, pad)], 2)
        order = np.argsort(rows, kind="stable")
        out.append((idx[:, order], w[:, :, order], rows[order]))
    return out


def _device(plan: Plan) -> _Device:
    taps, order = [], []
    groups = plan.stencil.tap_groups()
    for b in _buckets([idx.shape[0] for _, idx, _ in groups], [len(r) for r, _, _ in groups]):
        K = max(groups[i][1].shape[0] for i in b)
        pad = [((0, K - groups[i][1].shape[0]), (0, 0)) for i in b]
        taps.append((np.concatenate([np.pad(groups[i][1], p) for i, p in zip(b, pad)], 1),
                     np.concatenate([np.pad(groups[i][2], p) for i, p in zip(b, pad)], 1)))
        order.extend(groups[i][0] for i in b)
    order = np.concatenate(order)
    Vk = len(order)
    internal = np.empty(Vk, np.int64)
    internal[order] = np.arange(Vk)
    faces = internal[plan.coarse_faces]
    normal_taps, normal_order = [], np.arange(Vk)
    if plan.normals == "shading":
        F = len(faces)
        flat = faces.ravel()
        inc = np.argsort(flat, kind="stable") // faces.shape[1]       # faces by internal vertex
        counts = np.bincount(flat, minlength=Vk)
        off = np.concatenate([[0], np.cumsum(counts)])
        done = []
        for b in _buckets(counts):
            K = max(int(counts[b].max()), 1)
            slot = off[b][None, :] + np.arange(K)[:, None]
            valid = np.arange(K)[:, None] < counts[b][None, :]
            normal_taps.append(np.where(valid, inc[np.minimum(slot, len(inc) - 1)], F))
            done.append(b)
        normal_order = np.empty(Vk, np.int64)
        normal_order[np.concatenate(done)] = np.arange(Vk)
    small, groups, budget = [], [], SMALL_TAPS_TOTAL
    for g in plan.groups:
        tab = plan.tables[g.config]
        S = tab.weights.shape[1]
        if g.size * S <= min(SMALL_GROUP_TAPS, budget):
            small.append(g)
            budget -= g.size * S
            continue
        gather = internal[plan.patches.controls[g.patches, :S]].T
        w = tab.weights[g.rows]
        if plan.normals == "limit":
            w = np.concatenate([w, tab.tangent_u[g.rows], tab.tangent_v[g.rows]])
        groups.append((gather, w, g.offset))
    return _Device(taps, internal, faces, normal_taps, normal_order,
                   _row_taps(plan, internal, small), groups)
