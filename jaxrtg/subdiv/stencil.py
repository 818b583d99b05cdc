"""Stencil tables: sparse linear maps "new vertex = sum of weights x old vertices", as CSR arrays.

The same layout as OpenSubdiv's ``Far::StencilTable`` (sizes, offsets, control indices,
weights). A stencil table is frozen and checks its own invariants: indices in range, offsets
consistent with sizes, every row summing to ``row_sum`` (1 for positions, 0 for tangents).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp


def readonly(a, dtype=None) -> np.ndarray:
    """A C-contiguous read-only copy-free view of ``a`` (copied when the dtype changes)."""
    out = np.ascontiguousarray(a, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class Stencil:
    """CSR stencil table: row ``r`` is ``sum(weights[o:o+s] * x[indices[o:o+s]])``.

    Attributes:
        sizes: (R,) int32 taps per row.
        offsets: (R + 1,) int64 row starts (``offsets[r + 1] - offsets[r] == sizes[r]``).
        indices: (nnz,) int32 control vertex of each tap, in ``[0, num_controls)``.
        weights: (nnz,) float64 weight of each tap.
        num_controls: number of control vertices (columns).
        row_sum: what every row's weights add up to (1.0 for point stencils, 0.0 for tangents).

    Example:
        >>> s = Stencil.from_rows([[0, 1], [1]], [[0.5, 0.5], [1.0]], num_controls=2)
        >>> s.sizes.tolist(), s.apply([[0.0], [2.0]]).ravel().tolist()
        ([2, 1], [1.0, 2.0])
    """

    sizes: np.ndarray
    offsets: np.ndarray
    indices: np.ndarray
    weights: np.ndarray
    num_controls: int
    row_sum: float = 1.0

    def __post_init__(self):
        for name, dtype in (("sizes", np.int32), ("offsets", np.int64), ("indices", np.int32),
                            ("weights", np.float64)):
            object.__setattr__(self, name, readonly(getattr(self, name), dtype))
        if len(self.offsets) != len(self.sizes) + 1 or self.offsets[0] != 0 \
                or np.any(np.diff(self.offsets) != self.sizes):
            raise AssertionError("stencil offsets do not match sizes")
        if len(self.indices) != self.offsets[-1] or len(self.weights) != self.offsets[-1]:
            raise AssertionError("stencil indices/weights length != offsets[-1]")
        if len(self.indices) and (self.indices.min() < 0 or self.indices.max() >= self.num_controls):
            raise AssertionError("stencil index out of range")
        sums = np.add.reduceat(self.weights, self.offsets[:-1]) if len(self.weights) else np.zeros(0)
        sums = np.where(self.sizes > 0, sums, 0.0)
        bad = np.flatnonzero(np.abs(sums - self.row_sum) > 1e-12)
        if len(bad):
            raise AssertionError(f"stencil row {int(bad[0])} sums to {sums[bad[0]]!r}, "
                                 f"not {self.row_sum}")

    @property
    def num_rows(self) -> int:
        return int(len(self.sizes))

    @classmethod
    def from_scipy(cls, m, *, row_sum: float = 1.0, keep_zeros: bool = False) -> "Stencil":
        """From a scipy sparse matrix (duplicates summed, explicit zeros dropped unless
        ``keep_zeros``)."""
        m = sp.csr_matrix(m, copy=True)
        m.sum_duplicates()
        if not keep_zeros:
            m.eliminate_zeros()
        return cls(sizes=np.diff(m.indptr).astype(np.int32), offsets=m.indptr.astype(np.int64),
                   indices=m.indices.astype(np.int32), weights=m.data.astype(np.float64),
                   num_controls=int(m.shape[1]), row_sum=row_sum)

    @classmethod
    def from_triplets(cls, rows, cols, weights, *, num_rows: int, num_controls: int,
                      row_sum: float = 1.0, keep_zeros: bool = False) -> "Stencil":
        """From (row, column, weight) triplets (duplicates summed)."""
        m = sp.coo_matrix((np.asarray(weights, np.float64), (np.asarray(rows), np.asarray(cols))),
                          shape=(num_rows, num_controls))
        return cls.from_scipy(m, row_sum=row_sum, keep_zeros=keep_zeros)

    @classmethod
    def from_rows(cls, indices, weights, *, num_controls: int, row_sum: float = 1.0) -> "Stencil":
        rows = np.concatenate([np.full(len(i), r) for r, i in enumerate(indices)])
        return cls.from_triplets(rows, np.concatenate(indices), np.concatenate(weights),
                                 num_rows=len(indices), num_controls=num_controls, row_sum=row_sum)

    def to_scipy(self) -> sp.csr_matrix:
        """(R, num_controls) scipy CSR matrix."""
        return sp.csr_matrix((self.weights, self.indices, self.offsets),
                             shape=(self.num_rows, self.num_controls))

    def apply(self, x) -> np.ndarray:
        """``S @ x`` in NumPy (float64), x of shape (num_controls, ...)."""
        x = np.asarray(x, np.float64)
        return (self.to_scipy() @ x.reshape(len(x), -1)).reshape((self.num_rows,) + x.shape[1:])

    def tap_groups(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Rows grouped by tap count: [(rows (n,), indices (K, n), weights (K, n))], K ascending.

        This is the layout of the fused gather: per group, ``sum_t w[t] * x[idx[t]]`` unrolls
        into K row gathers that XLA fuses into one loop (docs/subdivision.md, "Evaluate").
        """
        groups = []
        for k in np.unique(self.sizes):
            rows = np.flatnonzero(self.sizes == k)
            taps = self.offsets[rows][None, :] + np.arange(k)[:, None]
            groups.append((rows, self.indices[taps], self.weights[taps]))
        return groups
