"""Small numeric helpers shared by the control modules (speed of the batch-shape-``()`` tick)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

_F64 = np.float64
_ND = np.ndarray
_DT = np.dtype(float)


if TYPE_CHECKING:
    def arr(x: ArrayLike) -> Array:
        """``np.asarray(x, float)``, but a numpy scalar (not a 0-d array) when ``x`` is a scalar.

        Typed as an array: a ``np.float64`` behaves as a 0-d float array under every operation
        the control code applies (arithmetic, ufuncs, ``np.where``, ``np.ndim``, ``[()]``).
        """
        ...
else:
    # The checker sees the signature above; the body stays free of casts (each is a call: on the
    # tick's hot path they cost a third of this function's time).
    def arr(x):
        """``np.asarray(x, float)``, but a numpy scalar (not a 0-d array) when ``x`` is a scalar.

        Arithmetic on numpy scalars is 5-10 times faster than on 0-d arrays, which keeps a tick
        of batch shape ``()`` (the daemon) cheap while batches (the campaign) stay arrays.
        """
        t = type(x)
        if t is _F64:
            return x
        if t is _ND and x.dtype == _DT and x.ndim:
            return x
        a = np.asarray(x, dtype=float)
        return a[()] if a.ndim == 0 else a


def stack_last(*parts: ArrayLike) -> Array:
    """``np.stack(parts, axis=-1)`` with broadcasting, fast when every part is a scalar."""
    if not any(type(p) is _ND for p in parts):
        return np.array(parts, dtype=float)
    return np.stack(np.broadcast_arrays(*parts), axis=-1)
