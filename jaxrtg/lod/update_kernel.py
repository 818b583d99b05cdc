"""The jit kernel of ``update``: the previous cut's items settled, the new cut written.

Why it is exact: a parent sphere contains its children's spheres and a parent cone its
children's cones, so "culled or small" is inherited downward (a child of a culled node is
culled; a child of a small node is small: r_c <= r_p - |c_c - c_p| and d_c >= d_p - |c_c - c_p|
give r_c <= d_c sin when r_p <= d_p sin). Hence a node whose parent refines has all ancestors
refining, and each previous cut item (emitted or culled marker) n can be settled locally:

- parent refines: n stays (EMIT or CULL, its new code) or, if n now refines, it seeds a
  breadth-first expansion (the same passes as :func:`~jaxrtg.lod.cut`);
- parent does not refine: walk up while the next parent does not refine either, to the topmost
  such ancestor a; of all previous items under a, the one on a's leftmost path
  (``first[n] == first[a]``) emits a, the others vanish.

Items that stay keep their place in their view's run: they are copied tile by tile
(:func:`_copy_kept`), the moved ones' replacements are appended and placed after them. With
certificates (:mod:`jaxrtg.lod.certify`) only the suspects are tested. The host side (buffers,
retries, subsets) is :mod:`jaxrtg.lod.updates`.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jax import lax

from jaxrtg.lod.certify import DROP, ITEM_CHUNK, TILE, certify
from jaxrtg.lod.compaction import PLACE_CHUNK, bit_counts, chunk_of, chunked_lists, pack_bits, \
    place_into, select_bits, source_counts
from jaxrtg.lod.criterion import CULL, EMIT, REFINE, node_codes
from jaxrtg.lod.engine import Config, bfs
from jaxrtg.lod.ranks import computed_once, exclusive_ranks
from jaxrtg.lod.state import Lists

__all__ = ["bits_before", "merge_jit", "seed_rows", "update_jit"]

#: How the update places its new items and counts their runs: its sources (the appended items,
#: the expansions' output) are short after small motion, so in chunks of one size, a
#: sixteenth of the cut's (one traced loop body per source instead of two).
SHORT = dict(chunk=PLACE_CHUNK // 16, tail=1)
#: Items settled per chunk (:func:`_outcomes`; one size: one traced body). Smaller chunks pay
#: a chunk's fixed cost more often where every item is settled (an uncertified update).
SETTLE_CHUNK = ITEM_CHUNK


def _outcomes(tr, va, s, items, suspects, certified, n_items, active, cfg: Config, appended, bits,
              dm, kappa, bases):
    """Settle the items of both lists (list g = 0: the emitted items, status EMIT; g = 1: the
    culled markers, CULL), ``n_items[g]`` of each, chunk by chunk in one loop
    (:func:`~jaxrtg.lod.compaction.chunked_lists`): with ``certified`` (a traced bool) list g's
    suspects ``suspects[g]`` = (view, node, row in their list), else the whole list
    ``items[g]`` = (view, node) (rows 0, 1, ...).

    An item stays where it is (same node, same list: its margin, the smaller of its own and its
    parent's, goes to ``dm`` at its row), or it moves: its row's bit is set in ``bits`` (one bit
    per row, 32 per word), and its outcome, a new item of the emitted or the culled list or an
    item to expand (a new item's margin is 0: the next update re-tests it), is appended as a
    (g * K + view, node) row to ``appended`` = (rows, counts (3,)): new emitted items from
    row 0, new culled markers from row R and items to expand from row 2 R (R = a third of the
    rows less a chunk; counts past R are overflow, their rows dropped); items collapsed into
    another item vanish. ``dm`` and ``bits`` hold both lists: list 1's rows start at
    ``bases`` = (row of ``dm``, bit of ``bits``, a multiple of 32). Margins weigh the "small"
    tests by ``kappa`` (see :func:`~jaxrtg.lod.certify.view_motion`). Every item of a chunk is
    tested; the moved ones (under small motion a few of the suspects) are then compacted from
    flag words (:func:`~jaxrtg.lod.certify.select_bits`) and settled on the compacted list (the
    collapse walk, their bits and their appended rows), so that work does not run over every
    lane.

    Returns (appended, bits, dm).
    """
    K = cfg.num_views
    i32 = jnp.int32

    def codes(n, v, with_margin=False):
        return node_codes(tr, va, s, jnp.maximum(n, 0), v, cull_backfaces=cfg.cull_backfaces,
                          with_margin=with_margin, kappa=kappa)

    def read(g, off, cp):
        """(view, node, row) of list g's items off, off + 1, ... (the chunk of one source: a
        switch, not a read of all four)."""
        def of_items(x):
            return lambda: tuple(chunk_of(a, off, cp) for a in x) \
                + (off + jnp.arange(cp, dtype=i32),)

        def of_suspects(x):
            return lambda: tuple(chunk_of(a, off, cp) for a in x)

        return lax.switch(2 * certified.astype(i32) + g,
                          [of_items(items[0]), of_items(items[1]), of_suspects(suspects[0]),
                           of_suspects(suspects[1])])

    def body(c, g, off, cp):
        appended, bits, dm = c
        status = jnp.where(g == 1, CULL, EMIT)
        d_base, b_base = g * bases[0], g * bases[1]
        i = off + jnp.arange(cp, dtype=i32)
        ok = i < jnp.where(g == 1, n_items[1], n_items[0])
        v, n, row = read(g, off, cp)
        v, n, row = (jnp.where(ok, x, 0) for x in (v, n, row))
        act = active[v]
        p = tr.parent[n]
        code_n, m_n = codes(n, v, True)
        code_p, m_p = codes(p, v, True)
        code_p = jnp.where(p >= 0, code_p, REFINE)
        m_p = jnp.where(p >= 0, m_p, jnp.inf)
        code_n, m_n, code_p, m_p, p = computed_once((code_n, m_n, code_p, m_p, p), v)
        stay = (p < 0) | (code_p == REFINE) | ~act
        keep = stay & (jnp.where(act, code_n, status) == status)
        out_m = jnp.where(act, jnp.minimum(m_n, m_p), 0).astype(dm.dtype)
        # certified: the kept suspects' rows (the moved ones' are never read), a scatter;
        # else the chunk's rows off, off + 1, ...: one contiguous store
        dm = lax.cond(certified,
                      lambda dm: dm.at[jnp.where(ok & keep, d_base + row, dm.shape[0])].set(
                          out_m, mode="drop", unique_indices=True),
                      lambda dm: lax.dynamic_update_slice(dm, out_m, (d_base + off,)), dm)
        # the moved items (a few of the suspects) are settled on a compacted list, a round of
        # cp / 4 at a time
        words = pack_bits(ok & ~keep)
        inc = bit_counts(words)
        sel = cp // 4

        def one_round(c):
            q0, (buf, counts), bits = c
            live = q0 + jnp.arange(sel, dtype=i32) < inc[-1]
            lanes = jnp.minimum(select_bits(words, inc, q0, sel), cp - 1)
            vv, nn, a, code_a, st, rr, aa = (x[lanes] for x in (v, n, p, code_p, stay, row, act))

            # collapse: walk up from the parent while the next parent does not refine either
            def up(c):
                a, code_a, moving = c
                pa = tr.parent[a]
                code_pa = codes(pa, vv)
                step = moving & (pa >= 0) & (code_pa != REFINE)
                return jnp.where(step, pa, a), jnp.where(step, code_pa, code_a), step

            a, code_a, _ = lax.while_loop(lambda c: jnp.any(c[2]), up,
                                          (a, code_a, live & ~st))
            rep = ~st & (tr.first[nn] == tr.first[jnp.maximum(a, 0)])
            out_n = jnp.where(st, nn, a)
            out_c = jnp.where(aa, jnp.where(st, code_n[lanes], code_a), status)
            out_c = jnp.where(live & (st | rep), out_c, DROP)
            rb = b_base + rr
            word = jnp.where(live, rb >> 5, bits.shape[0])
            bits = bits.at[word].add(jnp.left_shift(jnp.uint32(1), (rb & 31).astype(jnp.uint32)),
                                     mode="drop")
            masks = jnp.stack([out_c == EMIT, out_c == CULL, out_c == REFINE])
            ranks, tot = exclusive_ranks(masks)
            rows = jnp.stack([g * K + vv, out_n], -1)
            # each outcome has one region: one scatter for all three
            region = (buf.shape[0] - ITEM_CHUNK) // 3
            k = jnp.where(masks[0], 0, jnp.where(masks[1], 1, 2))
            at = jnp.where(k == 0, counts[0] + ranks[0],
                           jnp.where(k == 1, counts[1] + ranks[1], counts[2] + ranks[2]))
            dest = jnp.where(jnp.any(masks, 0) & (at < region), k * region + at, buf.shape[0])
            buf = buf.at[dest].set(rows, mode="drop", unique_indices=True)
            return q0 + sel, (buf, counts + tot), bits

        _, appended, bits = lax.while_loop(lambda c: c[0] < inc[-1], one_round,
                                           (i32(0), appended, bits))
        return appended, bits, dm

    # chunks of one size (one traced body: full chunks and quarters for the rest traced it twice)
    return chunked_lists(body, SETTLE_CHUNK, n_items, (appended, bits, dm), tail=1)


def bits_before(bits, rows):
    """Set bits of ``bits`` (uint32 words, bit b of word w for row 32 w + b) below each of
    ``rows``."""
    i32 = jnp.int32
    inc = bit_counts(bits)
    w = rows >> 5
    below = (jnp.uint32(1) << (rows & 31).astype(jnp.uint32)) - 1
    return jnp.where(w > 0, inc[jnp.maximum(w - 1, 0)], 0) \
        + lax.population_count(bits[w] & below).astype(i32)


def _window_scatter(out, starts, windows):
    """``out`` with ``windows[w]`` (W, TILE) written at rows ``starts[w]`` onward (windows that
    would not fit, e.g. at an out-of-range start, are dropped whole)."""
    dn = lax.ScatterDimensionNumbers(update_window_dims=(1,), inserted_window_dims=(),
                                     scatter_dims_to_operand_dims=(0,))
    return lax.scatter(out, starts[:, None], windows.astype(out.dtype), dn,
                       indices_are_sorted=False, unique_indices=True,
                       mode=lax.GatherScatterMode.FILL_OR_DROP)


def _copy_kept(outs, views, nodes, dm, count, offsets, bits, moved_before, base, dm_base=0):
    """Copy the items of a list that stay where they are (their ``bits`` clear) to the output
    ``outs`` (view, node, margin), view by view from row ``base[v]``, in list order.

    ``moved_before`` (K+1,): moved items before each view's first item. An item i of view v
    goes to ``i + base[v] - offsets[v] + moved_before[v] - (moved items before i)``: within a
    tile of :data:`TILE` items (one word of ``bits``) of one view and without moved items that
    is one shift, so such *clean* tiles are copied as windows (cheaper than a scatter item by
    item); the other (*dirty*) tiles, a few per moved item and per
    view start, are collected and then written item by item. The margins come from ``dm``
    (the items' next margins, by row).
    """
    cp = ITEM_CHUNK
    nt = cp // TILE
    i32 = jnp.int32
    shift = base - offsets[:-1] + moved_before[:-1]
    n_rows = outs[0].shape[0]
    dirty = jnp.zeros((nodes.shape[0] // TILE + nt + 1, 2), i32)
    t0 = TILE * jnp.arange(nt, dtype=i32)

    def clean_tiles(c):
        off, outs, dirty, n_dirty, run = c
        i0 = off + t0
        # (a tile is of one view when its first and last items are: views are sorted)
        first, last = (views[jnp.minimum(i, views.shape[0] - 1)] for i in (i0, i0 + TILE - 1))
        pc = lax.population_count(bits[i0 >> 5]).astype(i32)  # (a tile: one word of bits)
        inc = jnp.cumsum(pc, dtype=i32)
        before = run + inc - pc  # moved items before each tile
        v0 = jnp.clip(first, 0, shift.shape[0] - 1)
        clean = (i0 + TILE <= count) & (first == last) & (pc == 0) & (n_rows >= TILE)
        start = jnp.where(clean, i0 + shift[v0] - before, n_rows)
        wins = (jnp.broadcast_to(v0[:, None], (nt, TILE)),
                chunk_of(nodes, off, cp).reshape(nt, TILE),
                lax.dynamic_slice(dm, (dm_base + off,), (cp,)).reshape(nt, TILE))
        if n_rows >= TILE:  # (else no tile is clean)
            outs = tuple(_window_scatter(o, start, w) for o, w in zip(outs, wins))
        is_dirty = (i0 < count) & ~clean
        r, tot = exclusive_ranks(is_dirty[None])
        dest = jnp.where(is_dirty, n_dirty + r[0], dirty.shape[0])
        dirty = dirty.at[dest].set(jnp.stack([i0, before], -1), mode="drop",
                                   unique_indices=True)
        return off + cp, outs, dirty, n_dirty + tot[0], run + inc[-1]

    c0 = (i32(0), outs, dirty, i32(0), i32(0))
    _, outs, dirty, n_dirty, _ = lax.while_loop(lambda c: c[0] < count, clean_tiles, c0)

    # an item's moved predecessors in its tile: the bits below it in the tile's word
    lane = jnp.arange(TILE, dtype=jnp.uint32)
    below = (jnp.uint32(1) << lane) - 1
    n_src = nodes.shape[0]

    def dirty_tiles(c):
        j, outs = c
        rows = lax.dynamic_slice(dirty, (j, i32(0)), (nt, 2))
        ok_t = j + jnp.arange(nt, dtype=i32) < n_dirty
        i0, before = jnp.where(ok_t, rows[:, 0], 0), rows[:, 1]
        i = i0[:, None] + jnp.arange(TILE, dtype=i32)
        w = bits[i0 >> 5][:, None]
        moved = (w >> lane) & 1
        earlier = lax.population_count(w & below)
        src = jnp.minimum(i, n_src - 1)
        v = jnp.clip(views[src], 0, shift.shape[0] - 1)
        ok = ok_t[:, None] & (i < count) & (moved == 0)
        dest = jnp.where(ok, i + shift[v] - before[:, None] - earlier.astype(i32), n_rows)
        vals = (v, nodes[src], dm[jnp.minimum(dm_base + i, dm.shape[0] - 1)])
        outs = tuple(o.at[dest.reshape(-1)].set(x.reshape(-1), mode="drop", unique_indices=True)
                     for o, x in zip(outs, vals))
        return j + nt, outs

    return lax.while_loop(lambda c: c[0] < n_dirty, dirty_tiles, (i32(0), outs))[1]


def _crowded(views, dm, bits, count, motion, K, dm_base=0):
    """Kept items (of ``views``' first ``count`` rows, their ``bits`` clear) whose margin (``dm``
    from row ``dm_base``) is within their view's threshold ``motion[:, 1]``: the suspects of a next frame that moves
    as much (new items, margin 0, are not counted: after small motion they are few)."""
    n = views.shape[0]
    i = jnp.arange(n, dtype=jnp.int32)
    moved = (bits[i >> 5] >> (i & 31).astype(jnp.uint32)) & 1
    thr = motion[:, 1].astype(dm.dtype)[jnp.clip(views, 0, K - 1)]
    return jnp.sum((i < count) & (moved == 0) & (dm[dm_base:dm_base + n] <= thr),
                   dtype=jnp.int32)


def seed_rows(cfg: Config) -> int:
    """Rows of a certified update's buffer of items to expand (a 32nd of the capacity)."""
    return min(cfg.frontier_capacity, max(cfg.emit_capacity // 32, ITEM_CHUNK))


@partial(jax.jit, static_argnames=("cfg", "x_rows"),
         donate_argnames=("ws", "outs", "scratch"))
def update_jit(tr, va, s, prev, active, motion, kappa, certified, cfg: Config, x_rows: int, ws,
               outs: Lists, scratch):
    """The update program (see :mod:`jaxrtg.lod.update_kernel`).

    ``prev``: the previous lists (:class:`~jaxrtg.lod.state.Lists`, margins read only when
    ``certified``) as ``lists``, their counts ``count_e``, ``count_c`` and offsets ``offsets``,
    ``culled_offsets``; ``active`` (K,) bool: the views to update (the others' items stay);
    ``motion`` (K, 2): :func:`~jaxrtg.lod.certify.view_motion`; ``kappa``: the margins' weight;
    ``certified``: () bool, traced (certified or not, one program): whether the margins
    apply (only the suspects are tested) or every item is tested. ``x_rows`` (static): rows
    of each appended region (new emitted items, new culled markers, items to expand):
    :func:`seed_rows` in the frame loop's program; more are an overflow with
    ``retry_wide`` set, redone by the host in a program with ``x_rows =
    cfg.frontier_capacity``; more suspects than their buffer are an overflow with
    ``retry_uncertified`` set, redone without certificates; ``crowded``: the next frame's
    suspects would not fit either (see :attr:`~jaxrtg.lod.state.CutState.skip_certificates`).
    ``ws``, ``outs``, ``scratch`` are donated: the pass workspace, the output lists, the
    update's temporaries (handed back as the third result).
    """
    pl = prev["lists"]
    outs = ((outs.view, outs.node, outs.margin), (outs.culled_view, outs.culled_node,
                                                  outs.culled_margin))
    K = cfg.num_views
    i32 = jnp.int32
    # the items to expand: at most the frontier; an update after small motion expands a few
    # items only, so a small buffer (more: overflow, redone in the wide program) spares a
    # frontier-sized buffer, its zeroing, a full-size seed buffer and the copy into the bfs
    # appended rows: new emitted items, new culled markers, items to expand
    appended = (jnp.zeros((3 * x_rows + ITEM_CHUNK, 2), i32), jnp.zeros(3, i32))
    lists = [(pl.view, pl.node, pl.margin, prev["count_e"], prev["offsets"]),
             (pl.culled_view, pl.culled_node, pl.culled_margin, prev["count_c"],
              prev["culled_offsets"])]
    # both lists' margins in one buffer and their moved-row bits in one array (list 1's from
    # row / word ``*_base``): one traced settling loop serves both lists
    dm_base = pl.view.shape[0] + ITEM_CHUNK
    n_words = [lv.shape[0] // 32 + ITEM_CHUNK // 32 + 2 for lv, *_ in lists]
    # with certificates kept items need no test; the suspects are settled by the full rules
    # below (without, certify's loop runs no chunk and every item is settled)
    pre = ("", "culled_")
    dm, sus, n_sus, sus_over = certify(
        [x[:3] for x in lists], [jnp.where(certified, x[3], 0) for x in lists], motion,
        scratch["dm"], [[scratch[p + k] for k in ("sus_view", "sus_node", "sus_pos")] for p in pre],
        dm_base)
    back = {p + k: x for p, sus_g in zip(pre, sus)
            for k, x in zip(("sus_view", "sus_node", "sus_pos"), sus_g)}
    scnt = [jnp.where(certified, n, x[3]) for n, x in zip(n_sus, lists)]
    appended, bits, dm = _outcomes(tr, va, s, [x[:2] for x in lists], sus, certified, scnt,
                                   active, cfg, appended,
                                   jnp.zeros(sum(n_words), jnp.uint32), dm, kappa,
                                   (dm_base, 32 * n_words[0]))
    back["dm"] = dm
    sus_over_any = sus_over[0] | sus_over[1]  # (more suspects than their buffer: test every item)
    kept = []
    crowded = jnp.bool_(False)  # (the next frame's suspects would not fit either)
    for g, (lv, ln, _, cnt, offs) in enumerate(lists):
        bits_g = bits[g * n_words[0]:g * n_words[0] + n_words[g]]
        # would the next frame's suspects fit, were it to move as much as this one? certified:
        # this frame's did; else count the kept items whose new margin is within this motion
        # (an uncertified update tests every item: this pass is small beside it)
        crowded |= lax.cond(certified, lambda g=g: sus_over[g],
                            lambda: _crowded(lv, dm, bits_g, cnt, motion, K, g * dm_base)
                            > sus[g][0].shape[0])
        # items of each view that stay: its previous ones less the moved ones
        moved = bits_before(bits_g, offs)
        kept.append(((lv, ln, dm, cnt, offs, bits_g, moved),
                     (offs[1:] - offs[:-1]) - (moved[1:] - moved[:-1])))
    n_tested = scnt[0] + scnt[1]
    rows, (n_ne, n_nc, nx) = appended
    narrow = jnp.any(appended[1] > x_rows)  # (more appended items than x_rows: wider)
    over = narrow | sus_over_any
    # the items to expand, view-sorted, become the first frontier
    x_src = [(rows, 2 * x_rows, nx, 2)]
    x_counts, x_starts = source_counts(x_src, K, **SHORT)
    x_off = jnp.concatenate([jnp.zeros(1, i32), jnp.cumsum(jnp.sum(x_counts, 0)).astype(i32)])
    seeds = place_into(jnp.zeros((x_rows + cfg.chunk, 2), i32), x_src, x_counts, x_starts,
                       x_off[:-1], K, **SHORT)
    seeds = seeds.at[:, 1].set(tr.inner_rank[jnp.maximum(seeds[:, 1], 0)])
    # (the expansions' passes in small chunks only: after small motion their frontiers are
    # short, and one chunk size traces the passes' loop body half as often as the cut's two)
    st = bfs(tr, va, s, seeds, nx, cfg, ws, small_only=True)
    over |= st.over
    # per view: the items that stay in its list, then the new items and the expansion's
    src_e = [(rows, 0, n_ne, 2)] + st.sources(cfg, culled=False)
    src_c = [(rows, x_rows, n_nc, 2)] + st.sources(cfg, culled=True)
    (ce, se), (cc, sc) = source_counts(src_e, K, **SHORT), source_counts(src_c, K, **SHORT)
    tot_e = kept[0][1] + jnp.sum(ce, 0)
    tot_c = kept[1][1] + jnp.sum(cc, 0)
    zero = jnp.zeros(1, i32)
    eo = jnp.concatenate([zero, jnp.cumsum(tot_e).astype(i32)])
    co = jnp.concatenate([zero, jnp.cumsum(tot_c).astype(i32)])
    over |= (eo[-1] > cfg.emit_capacity) | (co[-1] > cfg.cull_capacity)
    out_e = place_into(_copy_kept(outs[0], *kept[0][0], eo[:-1]), src_e, ce, se,
                       eo[:-1] + kept[0][1], K, **SHORT)
    out_c = place_into(_copy_kept(outs[1], *kept[1][0], co[:-1], dm_base), src_c, cc, sc,
                       co[:-1] + kept[1][1], K, **SHORT)
    n_new = jnp.sum(tot_e - kept[0][1]) + jnp.sum(tot_c - kept[1][1])
    n_prev = prev["count_e"] + prev["count_c"]
    # (every previous item stays, expands, is replaced by a new item or collapses away)
    moved = n_prev - jnp.sum(kept[0][1]) - jnp.sum(kept[1][1])
    new_items = n_new - jnp.sum(st.ne) - jnp.sum(st.nc)
    stats = dict(tests=st.tests + 2 * n_tested, passes=st.passes, max_live=st.max_live,
                 pending=jnp.int32(0), expanded=nx, collapsed=moved - nx - new_items,
                 certified=n_prev - n_tested, appended=jnp.max(appended[1]))
    lists = Lists(out_e[0], out_e[1], out_c[0], out_c[1], out_e[2], out_c[2])
    return dict(lists=lists, offsets=eo, count=tot_e, culled_offsets=co, culled_count=tot_c,
                overflow=over, retry_wide=narrow, retry_uncertified=sus_over_any,
                crowded=crowded, stats=stats), (st.y0, st.y1), back


@jax.jit
def merge_jit(old_n, old_off, keep, new_off, sub_n, sub, sub_off):
    """The merged view-major list, written chunk by chunk with contiguous stores (no scatter):
    output row j belongs to view v = the run of ``new_off`` holding j (binary search over K+1
    offsets); kept views copy from the previous list, updated views from the subset's."""
    cap = old_n.shape[0]
    cp = ITEM_CHUNK
    i32 = jnp.int32
    K = keep.shape[0]
    local = jnp.zeros(K, i32).at[sub].set(jnp.arange(sub.shape[0], dtype=i32))
    total = new_off[-1]

    def body(c):
        off, out_v, out_n = c
        j = off + jnp.arange(cp, dtype=i32)
        # views of the rows off..off+cp: the first by binary search, then +1 at each view start
        # inside the chunk (a K-element scatter and a chunk prefix sum, not a search per row)
        v0 = jnp.searchsorted(new_off, off, side="right").astype(i32) - 1
        starts = new_off[1:] - off
        starts = jnp.where((starts > 0) & (starts < cp), starts, cp)  # (negative would wrap)
        marks = jnp.zeros(cp, i32).at[starts].add(1, mode="drop")
        marks = marks.at[0].set(0)
        v = jnp.clip(v0 + jnp.cumsum(marks), 0, K - 1)
        rank = j - new_off[v]
        src_old = jnp.clip(old_off[v] + rank, 0, cap - 1)
        src_sub = jnp.clip(sub_off[local[v]] + rank, 0, sub_n.shape[0] - 1)
        ok = j < total
        n = jnp.where(keep[v], old_n[src_old], sub_n[src_sub])
        out_v = lax.dynamic_update_slice(out_v, jnp.where(ok, v, -1), (off,))
        out_n = lax.dynamic_update_slice(out_n, jnp.where(ok, n, -1), (off,))
        return off + cp, out_v, out_n

    init = (jnp.int32(0), jnp.full(cap + cp, -1, i32), jnp.full(cap + cp, -1, i32))
    _, out_v, out_n = lax.while_loop(lambda c: c[0] < total, body, init)
    return out_v[:cap], out_n[:cap]
