"""The compilation of the kernels (numba), in one place: :func:`jit` for the kernels and their
small helpers, :func:`step` for the steps of the link kernel called per UAV and realization.
Without numba (a broken install) both return the plain Python function, and
:data:`sagin.phy.kernels.ENABLED` is False.
"""

from __future__ import annotations

from types import ModuleType

__all__ = ["jit", "numba", "step"]

numba: ModuleType | None
try:  # numba is a dependency; a broken install still leaves the NumPy path working
    import numba
except ImportError:  # pragma: no cover - exercised only without numba
    numba = None


def jit(fn):  # type: ignore[no-untyped-def]
    """``fn`` compiled in nopython mode, cached on disk, releasing the GIL."""
    if numba is None:  # pragma: no cover
        return fn
    return numba.njit(cache=True, nogil=True)(fn)


def step(fn):  # type: ignore[no-untyped-def]
    """A step of the link kernel (:mod:`sagin.phy.kernels.serve`), called per UAV and
    realization. Compiled without numba's reference counting (``_nrt=False``: the steps only
    read and write the caller's buffers, never allocate), whose atomic increments on every
    array argument cost more than the split into steps itself (``docs/PERFORMANCE.md``)."""
    if numba is None:  # pragma: no cover
        return fn
    return numba.njit(cache=True, nogil=True, _nrt=False)(fn)
