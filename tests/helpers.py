"""Test helpers: tolerances that say where the worst mismatch is."""

from __future__ import annotations

import numpy as np

# Default tolerances per dtype (absolute, relative), used when a test does not state its own.
TOLERANCE = {
    np.dtype(np.float64): (1e-12, 1e-12),
    np.dtype(np.float32): (1e-5, 1e-5),
    np.dtype(np.float16): (1e-2, 1e-2),
}


def assert_close(actual, expected, *, atol: float | None = None, rtol: float | None = None,
                 name: str = "value") -> None:
    """Assert ``|actual - expected| <= atol + rtol * |expected|`` elementwise.

    On failure the message gives the count of bad elements, the largest error, its index and the
    two values there, which is what one needs to start debugging.
    """
    a = np.asarray(actual)
    e = np.asarray(expected)
    if a.shape != e.shape:
        raise AssertionError(f"{name}: shape {a.shape} != expected {e.shape}")
    dtype = np.result_type(a.dtype, e.dtype) if a.dtype.kind == "f" else np.dtype(np.float64)
    d_atol, d_rtol = TOLERANCE.get(np.dtype(dtype), (0.0, 0.0))
    atol = d_atol if atol is None else atol
    rtol = d_rtol if rtol is None else rtol
    a64, e64 = a.astype(np.float64), e.astype(np.float64)
    err = np.abs(a64 - e64)
    bound = atol + rtol * np.abs(e64)
    nan_mismatch = np.isnan(a64) != np.isnan(e64)
    bad = (err > bound) | nan_mismatch
    if np.any(bad):
        excess = np.where(bad, np.nan_to_num(err - bound, nan=np.inf), -np.inf)
        idx = np.unravel_index(int(np.argmax(excess)), a.shape) if a.ndim else ()
        raise AssertionError(
            f"{name}: {int(bad.sum())} of {a.size} elements differ; largest error "
            f"{float(np.nan_to_num(err[idx], nan=np.inf)):.3e} at index {tuple(int(i) for i in idx)} "
            f"(actual {a64[idx]!r}, expected {e64[idx]!r}; atol={atol:g}, rtol={rtol:g})"
        )


def max_error(actual, expected) -> tuple[float, tuple[int, ...]]:
    """(largest absolute error, its index)."""
    err = np.abs(np.asarray(actual, np.float64) - np.asarray(expected, np.float64))
    idx = np.unravel_index(int(np.argmax(err)), err.shape) if err.ndim else ()
    return float(err[idx]), tuple(int(i) for i in idx)


def ulp_distance(actual, expected) -> np.ndarray:
    """Elementwise distance in units in the last place between two float arrays of one dtype
    (0 for equal values and for infinities of the same sign; NaN vs non-NaN counts as huge)."""
    a, e = np.asarray(actual), np.asarray(expected)
    if a.dtype != e.dtype or a.dtype.kind != "f":
        raise TypeError(f"ulp_distance needs two float arrays of one dtype, got {a.dtype} and {e.dtype}")
    bits = {4: (np.int32, 0x7FFFFFFF), 8: (np.int64, 0x7FFFFFFFFFFFFFFF)}[a.dtype.itemsize]

    def ordered(x):  # sign-magnitude bits -> integers that order like the floats
        i = x.view(bits[0]).astype(np.int64)
        return np.where(i < 0, -(i & bits[1]), i)

    with np.errstate(over="ignore"):
        d = np.abs(ordered(a) - ordered(e))
    nan_a, nan_e = np.isnan(a), np.isnan(e)
    return np.where(nan_a & nan_e, 0, np.where(nan_a | nan_e, np.iinfo(np.int64).max, d))


def assert_ulp_close(actual, expected, *, max_ulp: int, name: str = "value") -> None:
    """Assert every element is within ``max_ulp`` units in the last place of the expected one.

    For floats from two different compiled programs (batched vs single, fused vs not): they may
    round differently in the last bits on another CPU, so bit equality is not a valid test.
    """
    a, e = np.asarray(actual), np.asarray(expected)
    if a.shape != e.shape:
        raise AssertionError(f"{name}: shape {a.shape} != expected {e.shape}")
    d = ulp_distance(a, e)
    bad = d > max_ulp
    if np.any(bad):
        idx = np.unravel_index(int(np.argmax(d)), a.shape)
        raise AssertionError(f"{name}: {int(bad.sum())} of {a.size} elements differ by more than {max_ulp} ulp; "
                             f"largest {int(d[idx])} ulp at {tuple(int(i) for i in idx)} "
                             f"(actual {a[idx]!r}, expected {e[idx]!r})")
