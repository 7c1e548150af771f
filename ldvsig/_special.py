"""The few special functions the signal pipeline needs, without importing ``scipy.special``.

``import scipy.special`` costs 0.2-0.4 s at start-up (its array-API layer imports
and wraps much of NumPy), more than the pipeline's own imports; ``ldv process`` only
needs the error function of a few values per frame and the regularised incomplete
gamma function (and its inverse) for a handful of constants per capture.  They are
computed here to double precision (agreeing with ``scipy.special`` to about 1e-14,
checked in ``tests/test_spectrum.py``).

erf          error function, elementwise (``math.erf``)
gammainc     regularised lower incomplete gamma function P(a, x), scalars
gammaincinv  its inverse in x: P(a, x) = p, scalars
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

__all__ = ["erf", "gammainc", "gammaincinv"]

_erf_ufunc = np.frompyfunc(math.erf, 1, 1)


def erf(x):
    """Error function ``2/sqrt(pi) int_0^x exp(-t^2) dt`` of each element (float64).

    Parameters
    ----------
    x : array_like
        Arguments (dimensionless).

    Returns
    -------
    ndarray or float
        Same shape as ``x`` (a float for a scalar).
    """
    a = np.asarray(x, dtype=float)
    out = np.asarray(_erf_ufunc(a), dtype=float)
    return float(out) if out.ndim == 0 else out


def _log_prefactor(a, x):
    """``log(x^a exp(-x) / Gamma(a + 1))`` for a > 0, x > 0.

    For ``a >= 10`` in the form ``a (log1p(d) - d) - log(2 pi a) / 2 - S(a)`` with
    ``d = (x - a) / a`` and S Stirling's series of ``log Gamma(a + 1)`` (Abramowitz
    & Stegun 6.1.41), which keeps full precision near ``x = a`` where the direct
    ``a log x - x - lgamma(a + 1)`` cancels (Temme, "Special functions", Wiley 1996,
    sec. 11.2).
    """
    if a < 10.0:
        return a * math.log(x) - x - math.lgamma(a + 1.0)
    d = (x - a) / a
    r = 1.0 / a
    r2 = r * r
    stirling = r * (1.0 / 12 - r2 * (1.0 / 360 - r2 * (1.0 / 1260 - r2 * (
        1.0 / 1680 - r2 * (1.0 / 1188 - r2 * 691.0 / 360360)))))
    return a * (math.log1p(d) - d) - 0.5 * math.log(2.0 * math.pi * a) - stirling


def _p_series(a, x, logpre):
    """P(a, x) by its power series (x < a + 1; Abramowitz & Stegun 6.5.29)."""
    term = 1.0
    terms = [1.0]
    n = 0
    while True:
        n += 1
        term *= x / (a + n)
        terms.append(term)
        if term < 1e-17 or n > 100000:
            break
    return math.exp(logpre) * math.fsum(terms)


def _q_fraction(a, x, logpre):
    """Q(a, x) = 1 - P(a, x) by its continued fraction (x >= a + 1; modified Lentz).

    ``Q = x^a e^-x / Gamma(a) * 1/(x + 1 - a - 1 (1 - a)/(x + 3 - a - ...))``
    (Abramowitz & Stegun 6.5.31; Press et al., "Numerical Recipes", 3rd ed., 6.2).
    """
    tiny = 1e-300
    b = x + 1.0 - a
    c = 1.0 / tiny
    d = 1.0 / b
    h = d
    i = 0
    while True:
        i += 1
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = tiny if abs(d) < tiny else d
        c = b + an / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-16 or i > 100000:
            break
    # x^a e^-x / Gamma(a) = (x^a e^-x / Gamma(a + 1)) * a
    return math.exp(logpre) * a * h


def gammainc(a, x):
    """Regularised lower incomplete gamma function ``P(a, x) = gamma(a, x) / Gamma(a)``.

    The same function as ``scipy.special.gammainc`` (for scalars): the
    probability that a gamma(shape a, scale 1) variable is at most x.

    Parameters
    ----------
    a : float
        Shape, > 0.
    x : float
        Argument, >= 0.

    Returns
    -------
    float
    """
    a, x = float(a), float(x)
    if not (a > 0) or not (x >= 0) or math.isnan(a) or math.isnan(x):
        return math.nan
    if x == 0.0:
        return 0.0
    if math.isinf(x):
        return 1.0
    logpre = _log_prefactor(a, x)
    if x < a + 1.0:
        return _p_series(a, x, logpre)
    return 1.0 - _q_fraction(a, x, logpre)


def gammaincinv(a, p):
    """Inverse of :func:`gammainc` in x: the ``p`` quantile of gamma(shape a, scale 1).

    The same function as ``scipy.special.gammaincinv`` (for scalars): Newton's
    method on ``P(a, x) - p`` (derivative ``x^(a-1) e^-x / Gamma(a)``) from the
    Wilson-Hilferty approximation (Wilson & Hilferty, PNAS 17, 684-688, 1931),
    kept inside a bracket that bisection narrows when a step leaves it.

    Parameters
    ----------
    a : float
        Shape, > 0.
    p : float
        Probability, 0 <= p <= 1.

    Returns
    -------
    float
    """
    a, p = float(a), float(p)
    if not (a > 0) or not (0.0 <= p <= 1.0):
        return math.nan
    if p == 0.0:
        return 0.0
    if p == 1.0:
        return math.inf
    z = NormalDist().inv_cdf(p)
    v = 1.0 / (9.0 * a)
    x = a * max(1.0 - v + z * math.sqrt(v), 1e-3) ** 3
    # above the median the upper tail Q = 1 - p is matched (as Cephes' igami does):
    # P = 1 - Q near 1 would leave only the absolute precision of 1 - Q
    upper = p > 0.5
    target = 1.0 - p if upper else p
    lo, hi = 0.0, math.inf
    for _ in range(200):
        logpre = _log_prefactor(a, x)
        if upper:
            tail = _q_fraction(a, x, logpre) if x >= a + 1.0 else 1.0 - _p_series(a, x, logpre)
            f = target - tail          # increasing in x, as P - p
        else:
            f = gammainc(a, x) - target
        if f > 0:
            hi = min(hi, x)
        else:
            lo = max(lo, x)
        deriv = math.exp(logpre) * a / x
        step = f / deriv if deriv > 0 else math.inf
        x_new = x - step
        if not lo < x_new < hi:  # outside the bracket: bisect (or grow it)
            x_new = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * max(x, lo)
        if abs(x_new - x) <= 2e-16 * abs(x_new) or x_new in (lo, hi):
            return x_new
        x = x_new
    return x
