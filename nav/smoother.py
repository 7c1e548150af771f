"""Rauch-Tung-Striebel fixed-interval smoother, and its use with a closed-loop error-state filter.

Standard RTS (Rauch, Tung & Striebel, "Maximum likelihood estimates of linear dynamic
systems", AIAA J. 3(8), 1965; Groves 2013, eqs. 3.67-3.69)::

    A_k   = P_k|k Phi_k+1^T P_k+1|k^-1
    x_k|N = x_k|k + A_k (x_k+1|N - x_k+1|k)
    P_k|N = P_k|k + A_k (P_k+1|N - P_k+1|k) A_k^T

Closed-loop (feedback) filters
------------------------------
A feedback filter resets its error estimate after each update, so the stored nominal
trajectory already contains the corrections.  Expressing every error state relative to
the stored a-posteriori (corrected) nominal at each epoch, the filtered estimate is
``x_k|k = 0`` and the prediction is ``x_k|k-1 = -dx_k`` where ``dx_k`` is the correction
fed back at epoch k (the a-priori nominal minus the a-posteriori one, in error units).
The RTS recursion then runs unchanged on these vectors and the smoothed error ``x_k|N``
is fed back into the stored nominal (Groves 2013, sec. 14.3.2 "smoothing of closed-loop
integration"; Shin, "Estimation techniques for low-cost inertial navigation", UCGE
report 20219, 2005, sec. 6.3).  :func:`feedback_priors` builds those vectors.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg

__all__ = ["SmootherResult", "rts_smooth", "feedback_priors"]


@dataclasses.dataclass(frozen=True)
class SmootherResult:
    """Smoothed states (N, n) and covariances (N, n, n)."""

    x: np.ndarray
    p: np.ndarray


def rts_smooth(x_post, p_post, x_prior, p_prior, phi, *, progress=False):
    """Fixed-interval RTS smoother.

    Parameters
    ----------
    x_post : ndarray, shape (N, n)
        Filtered (a-posteriori) states ``x_k|k``.
    p_post : ndarray, shape (N, n, n)
        Their covariances.
    x_prior : ndarray, shape (N, n)
        Predicted states ``x_k|k-1`` (row 0 unused).
    p_prior : ndarray, shape (N, n, n)
        Their covariances (row 0 unused).
    phi : ndarray, shape (N, n, n)
        ``phi[k]`` is the transition from epoch k-1 to k (row 0 unused).

    Returns
    -------
    SmootherResult
    """
    from ldvsig.progress import progress_bar

    n_ep = len(x_post)
    xs = np.array(x_post, dtype=float, copy=True)
    ps = np.array(p_post, dtype=float, copy=True)
    bar = progress_bar(range(n_ep - 2, -1, -1), total=max(n_ep - 1, 0), desc="smoothing",
                       enabled=progress)
    for k in bar:
        pp = p_prior[k + 1]
        pp = 0.5 * (pp + pp.T)
        cross = p_post[k] @ phi[k + 1].T          # P_k|k Phi^T  (n, n)
        try:
            cf = scipy.linalg.cho_factor(pp, check_finite=False)
            a = scipy.linalg.cho_solve(cf, cross.T, check_finite=False).T
        except (np.linalg.LinAlgError, ValueError):
            a = cross @ np.linalg.pinv(pp)
        xs[k] = x_post[k] + a @ (xs[k + 1] - x_prior[k + 1])
        pk = p_post[k] + a @ (ps[k + 1] - pp) @ a.T
        ps[k] = 0.5 * (pk + pk.T)
    return SmootherResult(xs, ps)


def feedback_priors(corrections, *, x_post=None):
    """Priors and posteriors of a closed-loop filter relative to its corrected nominal.

    Parameters
    ----------
    corrections : ndarray, shape (N, n)
        Error estimate fed back at each epoch (zeros where no update happened).
    x_post : ndarray, shape (N, n), optional
        Error-state parts that are *not* fed back (e.g. measurement accumulators),
        a-posteriori; default zeros.

    Returns
    -------
    x_post, x_prior : ndarray, shape (N, n)
        ``x_post`` as given (or zeros) and ``x_prior = x_post - corrections`` (the
        prediction, expressed about the corrected nominal, is minus the correction).
    """
    corrections = np.asarray(corrections, dtype=float)
    xp = np.zeros_like(corrections) if x_post is None else np.asarray(x_post, dtype=float)
    return xp, xp - corrections
