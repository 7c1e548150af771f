"""numba kernels of ``nav.sim`` (private).  Each kernel has a plain-NumPy twin that the
tests compare it against (:func:`tone_sums_reference` for :func:`tone_sums`)."""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["tone_sums", "tone_sums_reference"]


@numba.njit(cache=True)
def _tone_sums(w, c, d, t, x, xd, xdd):
    k, n = c.shape
    for p in range(t.size):
        tp = t[p]
        for j in range(n):
            wj = w[j]
            sn = math.sin(wj * tp)
            cs = math.cos(wj * tp)
            for i in range(k):
                v = c[i, j] * sn + d[i, j] * cs
                x[i, p] += v
                xd[i, p] += wj * (c[i, j] * cs - d[i, j] * sn)
                xdd[i, p] -= wj * wj * v


def tone_sums(w, c, d, t):
    """Sums of sinusoids and their first two time derivatives.

    ``x_i(t) = sum_j c_ij sin(w_j t) + d_ij cos(w_j t)`` for k rows i sharing the
    angular frequencies w (n,), rad/s; t in s.

    Returns
    -------
    x, xd, xdd : ndarray, shape (k,) + t.shape
        Values and first and second derivatives (unit, unit/s, unit/s^2).
    """
    t = np.asarray(t, dtype=np.float64)
    c = np.ascontiguousarray(c, dtype=np.float64).reshape(len(c), -1)
    d = np.ascontiguousarray(d, dtype=np.float64).reshape(c.shape)
    w = np.ascontiguousarray(w, dtype=np.float64).reshape(-1)
    flat = np.ascontiguousarray(t.reshape(-1))
    out = [np.zeros((c.shape[0], flat.size)) for _ in range(3)]
    _tone_sums(w, c, d, flat, *out)
    return tuple(o.reshape((c.shape[0],) + t.shape) for o in out)


def tone_sums_reference(w, c, d, t):
    """Plain-NumPy twin of :func:`tone_sums`."""
    t = np.asarray(t, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64).reshape(len(c), -1)
    d = np.asarray(d, dtype=np.float64).reshape(c.shape)
    ph = np.multiply.outer(t, np.asarray(w, float))  # t.shape + (n,)
    sn, cs = np.sin(ph), np.cos(ph)
    x = np.moveaxis(sn @ c.T + cs @ d.T, -1, 0)
    xd = np.moveaxis((cs * w) @ c.T - (sn * w) @ d.T, -1, 0)
    xdd = np.moveaxis(-(sn * w * w) @ c.T - (cs * w * w) @ d.T, -1, 0)
    return x, xd, xdd
