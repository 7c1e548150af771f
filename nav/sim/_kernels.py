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


@numba.njit(cache=True)
def _body_points(t, s, sd, sdd, psi, psid, psidd, th, thd, ph, phd, w, c, d, ws, cs, ds,
                 c_slip, ref, vel_n, acc_n, mat, omega, vel_v, scal):
    n, m = w.size, ws.size
    for p in range(t.size):
        tp = t[p]
        x0 = x1 = x2 = xd0 = xd1 = xd2 = xdd0 = 0.0
        for j in range(n):
            wj = w[j]
            sn = math.sin(wj * tp)
            co = math.cos(wj * tp)
            v0 = c[0, j] * sn + d[0, j] * co
            x0 += v0
            xd0 += wj * (c[0, j] * co - d[0, j] * sn)
            xdd0 -= wj * wj * v0
            x1 += c[1, j] * sn + d[1, j] * co
            xd1 += wj * (c[1, j] * co - d[1, j] * sn)
            x2 += c[2, j] * sn + d[2, j] * co
            xd2 += wj * (c[2, j] * co - d[2, j] * sn)
        q = qd = 0.0
        for j in range(m):
            wj = ws[j]
            sn = math.sin(wj * tp)
            co = math.cos(wj * tp)
            q += cs[j] * sn + ds[j] * co
            qd += wj * (cs[j] * co - ds[j] * sn)
        sp_, sdp, sddp, psp, psdp = s[p], sd[p], sdd[p], psid[p], psidd[p]
        g, gd, gdd = sp_ / ref, sdp / ref, sddp / ref
        slip = -c_slip * sp_ * sp_ * psp + g * q
        slip_r = -c_slip * (2.0 * sp_ * sdp * psp + sp_ * sp_ * psdp) + gd * q + g * qd
        heave = g * x0
        hr = gd * x0 + g * xd0
        ha = gdd * x0 + 2.0 * gd * xd0 + g * xdd0
        dp, dpr = g * x1, gd * x1 + g * xd1
        dr, drr = g * x2, gd * x2 + g * xd2
        # road frame axes in n
        ct, st = math.cos(th[p]), math.sin(th[p])
        cf, sf = math.cos(ph[p]), math.sin(ph[p])
        cp, sp = math.cos(psi[p]), math.sin(psi[p])
        ex0, ex1, ex2 = cp * cf + sp * st * sf, -sp * cf + cp * st * sf, -ct * sf
        ey0, ey1, ey2 = sp * ct, cp * ct, st
        ez0, ez1, ez2 = cp * sf - sp * st * cf, -sp * sf - cp * st * cf, ct * cf
        vel_n[p, 0] = slip * ex0 + sp_ * ey0 + hr * ez0
        vel_n[p, 1] = slip * ex1 + sp_ * ey1 + hr * ez1
        vel_n[p, 2] = slip * ex2 + sp_ * ey2 + hr * ez2
        wr0 = cf * thd[p] + sf * ct * psp
        wr1 = phd[p] - st * psp
        wr2 = sf * thd[p] - cf * ct * psp
        a0 = slip_r + wr1 * hr - wr2 * sp_
        a1 = sdp + wr2 * slip - wr0 * hr
        a2 = ha + wr0 * sp_ - wr1 * slip
        acc_n[p, 0] = a0 * ex0 + a1 * ey0 + a2 * ez0
        acc_n[p, 1] = a0 * ex1 + a1 * ey1 + a2 * ez1
        acc_n[p, 2] = a0 * ex2 + a1 * ey2 + a2 * ez2
        # body: the road's angles plus the vibration
        thb, phb = th[p] + dp, ph[p] + dr
        thbd, phbd = thd[p] + dpr, phd[p] + drr
        ct, st = math.cos(thb), math.sin(thb)
        cf, sf = math.cos(phb), math.sin(phb)
        mat[p, 0, 0] = cp * cf + sp * st * sf
        mat[p, 0, 1] = sp * ct
        mat[p, 0, 2] = cp * sf - sp * st * cf
        mat[p, 1, 0] = -sp * cf + cp * st * sf
        mat[p, 1, 1] = cp * ct
        mat[p, 1, 2] = -sp * sf - cp * st * cf
        mat[p, 2, 0] = -ct * sf
        mat[p, 2, 1] = st
        mat[p, 2, 2] = ct * cf
        omega[p, 0] = cf * thbd + sf * ct * psp
        omega[p, 1] = phbd - st * psp
        omega[p, 2] = sf * thbd - cf * ct * psp
        for i in range(3):
            vel_v[p, i] = (mat[p, 0, i] * vel_n[p, 0] + mat[p, 1, i] * vel_n[p, 1]
                           + mat[p, 2, i] * vel_n[p, 2])
        scal[0, p] = slip
        scal[1, p] = heave
        scal[2, p] = hr
        scal[3, p] = thb
        scal[4, p] = phb
        scal[5, p] = thbd
        scal[6, p] = phbd


def body_points(t, chans, tones, c_slip, ref_speed):
    """Body-motion kinematics at points (the kernel of
    :meth:`nav.sim.trajectory.Trajectory.kinematics` with a :class:`BodyMotion`; its
    plain-NumPy twin is ``Trajectory._body_kinematics_reference``).

    Parameters
    ----------
    t : ndarray
        Times, s.
    chans : sequence of 10 ndarray (shape of t)
        s, s', s'', psi, psi', psi'', theta, theta', phi, phi' of the road (SI units).
    tones : dict
        ``BodyMotion._tones``.
    c_slip : float
        Sideslip per lateral acceleration, rad / (m/s^2).
    ref_speed : float
        Reference speed of the body motion's amplitudes, m/s.

    Returns
    -------
    dict of ndarray
        ``vel_n``, ``acc_n``, ``omega`` (..., 3), ``mat_nv`` (..., 3, 3), ``vel_v``, and
        ``slip``, ``heave``, ``heave_rate``, ``pitch``, ``roll``, ``pitch_rate``,
        ``roll_rate`` (shape of t).
    """
    shape = np.shape(t)
    flat = [np.ascontiguousarray(np.asarray(a, np.float64).reshape(-1))
            for a in (t, *chans)]
    n = flat[0].size
    out = dict(vel_n=np.empty((n, 3)), acc_n=np.empty((n, 3)), mat_nv=np.empty((n, 3, 3)),
               omega=np.empty((n, 3)), vel_v=np.empty((n, 3)))
    scal = np.empty((7, n))
    f = np.ascontiguousarray
    _body_points(*flat, f(tones["w"]), f(tones["c"]), f(tones["d"]), f(tones["ws"]),
                 f(tones["cs"]), f(tones["ds"]), float(c_slip), float(ref_speed),
                 out["vel_n"], out["acc_n"], out["mat_nv"], out["omega"], out["vel_v"], scal)
    res = {k: v.reshape(shape + v.shape[1:]) for k, v in out.items()}
    for i, k in enumerate(("slip", "heave", "heave_rate", "pitch", "roll", "pitch_rate",
                           "roll_rate")):
        res[k] = scal[i].reshape(shape)
    return res
