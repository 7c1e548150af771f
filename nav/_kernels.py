"""numba kernels of ``nav`` (private).  Each kernel has a plain-Python twin that tests
compare it against (``nav.strapdown.integrate_reference`` for :func:`strapdown_kernel`).

Packed strapdown state (float64, length ``STATE_LEN``)::

    0 t | 1 lat | 2 lon | 3 h | 4..6 vel_n (E, N, U) | 7..10 quat_nb (w, x, y, z)
    11..13 dtheta_prev | 14..16 dvel_prev | 17 h_ref

History rows (``HIST_LEN``): t, lat, lon, h, vel_n (3), quat_nb (4).
"""

from __future__ import annotations

import math

import numba
import numpy as np

STATE_LEN = 18
HIST_LEN = 11

# WGS-84, identical to nav.earth (tests check this)
_A = 6378137.0
_F = 1.0 / 298.257223563
_E2 = _F * (2.0 - _F)
_OMEGA = 7.292115e-5
_GE = 9.7803253359
_K = 0.00193185265241
_M = _OMEGA**2 * _A**2 * (_A * (1.0 - _F)) / 3.986004418e14

VERTICAL_FREE = 0
VERTICAL_HOLD = 1
VERTICAL_DAMPED = 2


@numba.njit(cache=True)
def _gravity(lat, h):
    s2 = math.sin(lat) ** 2
    g0 = _GE * (1.0 + _K * s2) / math.sqrt(1.0 - _E2 * s2)
    return g0 * (1.0 - 2.0 / _A * (1.0 + _F + _M - 2.0 * _F * s2) * h + 3.0 * h * h / (_A * _A))


@numba.njit(cache=True)
def _rv_quat(x, y, z, sign):
    """Quaternion of rotation vector sign*(x, y, z)."""
    a2 = x * x + y * y + z * z
    if a2 < 1e-8:
        c = 1.0 - a2 / 8.0 + a2 * a2 / 384.0
        s = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        a = math.sqrt(a2)
        c = math.cos(0.5 * a)
        s = math.sin(0.5 * a) / a
    s *= sign
    return c, s * x, s * y, s * z


@numba.njit(cache=True)
def strapdown_kernel(state, dtheta, dvel, dt, vmode, k1, k2, coning, sculling, decim):
    """Integrate the strapdown equations over a block of IMU increments.

    See ``nav.strapdown`` for the algorithm and its references.  Returns the new packed
    state, the history (one row every ``decim`` steps) and the block sums
    ``[sum dvel_sf_n (3), sum dtheta_b (3), sum dvel_b (3), sum dt]``.
    """
    n = dtheta.shape[0]
    out = state.copy()
    t = state[0]
    lat = state[1]
    lon = state[2]
    h = state[3]
    ve = state[4]
    vn = state[5]
    vu = state[6]
    q0 = state[7]
    q1 = state[8]
    q2 = state[9]
    q3 = state[10]
    ptx = state[11]
    pty = state[12]
    ptz = state[13]
    pvx = state[14]
    pvy = state[15]
    pvz = state[16]
    h_ref = state[17]
    c_con = 1.0 / 12.0 if coning else 0.0
    c_scu = 1.0 / 12.0 if sculling else 0.0
    nh = n // decim if decim > 0 else 0
    hist = np.empty((nh, 11))
    sums = np.zeros(10)
    ih = 0
    for k in range(n):
        d = dt[k]
        tx = dtheta[k, 0]
        ty = dtheta[k, 1]
        tz = dtheta[k, 2]
        ux = dvel[k, 0]
        uy = dvel[k, 1]
        uz = dvel[k, 2]
        # --- earth model at the start of the interval
        sl = math.sin(lat)
        cl = math.cos(lat)
        w = 1.0 - _E2 * sl * sl
        rn = _A / math.sqrt(w)
        rm = rn * (1.0 - _E2) / w
        rmh = rm + h
        rnh = rn + h
        wie_n = _OMEGA * cl
        wie_u = _OMEGA * sl
        wen_e = -vn / rmh
        wen_n = ve / rnh
        wen_u = ve * sl / (cl * rnh)
        zx = wen_e * d
        zy = (wie_n + wen_n) * d
        zz = (wie_u + wen_u) * d
        g = _gravity(lat, h)
        # --- body rotation vector with two-sample coning correction
        px = tx + c_con * (pty * tz - ptz * ty)
        py = ty + c_con * (ptz * tx - ptx * tz)
        pz = tz + c_con * (ptx * ty - pty * tx)
        # --- velocity increment: rotation compensation + two-sample sculling
        bx = ux + 0.5 * (ty * uz - tz * uy) + c_scu * (
            (pty * uz - ptz * uy) + (pvy * tz - pvz * ty))
        by = uy + 0.5 * (tz * ux - tx * uz) + c_scu * (
            (ptz * ux - ptx * uz) + (pvz * tx - pvx * tz))
        bz = uz + 0.5 * (tx * uy - ty * ux) + c_scu * (
            (ptx * uy - pty * ux) + (pvx * ty - pvy * tx))
        # C_b^n(k-1) from q
        c00 = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
        c01 = 2.0 * (q1 * q2 - q0 * q3)
        c02 = 2.0 * (q1 * q3 + q0 * q2)
        c10 = 2.0 * (q1 * q2 + q0 * q3)
        c11 = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
        c12 = 2.0 * (q2 * q3 - q0 * q1)
        c20 = 2.0 * (q1 * q3 - q0 * q2)
        c21 = 2.0 * (q2 * q3 + q0 * q1)
        c22 = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
        ne = c00 * bx + c01 * by + c02 * bz
        nn = c10 * bx + c11 * by + c12 * bz
        nu = c20 * bx + c21 * by + c22 * bz
        # n-frame rotation over the interval: (I - 0.5 [zeta x])
        se = ne - 0.5 * (zy * nu - zz * nn)
        sn = nn - 0.5 * (zz * ne - zx * nu)
        su = nu - 0.5 * (zx * nn - zy * ne)
        # Coriolis (2 w_ie + w_en) x v and gravity
        ox = wen_e
        oy = 2.0 * wie_n + wen_n
        oz = 2.0 * wie_u + wen_u
        ae = -(oy * vu - oz * vn)
        an = -(oz * ve - ox * vu)
        au = -(ox * vn - oy * ve) - g
        ve1 = ve + se + ae * d
        vn1 = vn + sn + an * d
        vu1 = vu + su + au * d
        dh = h - h_ref
        if vmode == 1:
            vu1 = 0.0
        elif vmode == 2:
            vu1 -= k2 * dh * d
        # --- position (trapezoidal velocity)
        vme = 0.5 * (ve + ve1)
        vmn = 0.5 * (vn + vn1)
        vmu = 0.5 * (vu + vu1)
        lat1 = lat + vmn * d / rmh
        lon1 = lon + vme * d / (rnh * cl)
        if vmode == 1:
            h1 = h_ref
        elif vmode == 2:
            h1 = h + (vmu - k1 * dh) * d
        else:
            h1 = h + vmu * d
        # --- attitude: q(k) = q(-zeta) * q(k-1) * q(phi)
        a0, a1, a2, a3 = _rv_quat(px, py, pz, 1.0)
        # r = q * a
        r0 = q0 * a0 - q1 * a1 - q2 * a2 - q3 * a3
        r1 = q0 * a1 + q1 * a0 + q2 * a3 - q3 * a2
        r2 = q0 * a2 - q1 * a3 + q2 * a0 + q3 * a1
        r3 = q0 * a3 + q1 * a2 - q2 * a1 + q3 * a0
        b0, b1, b2, b3 = _rv_quat(zx, zy, zz, -1.0)
        # q = b * r
        s0 = b0 * r0 - b1 * r1 - b2 * r2 - b3 * r3
        s1 = b0 * r1 + b1 * r0 + b2 * r3 - b3 * r2
        s2 = b0 * r2 - b1 * r3 + b2 * r0 + b3 * r1
        s3 = b0 * r3 + b1 * r2 - b2 * r1 + b3 * r0
        nq = 1.0 / math.sqrt(s0 * s0 + s1 * s1 + s2 * s2 + s3 * s3)
        q0 = s0 * nq
        q1 = s1 * nq
        q2 = s2 * nq
        q3 = s3 * nq
        lat = lat1
        lon = lon1
        h = h1
        ve = ve1
        vn = vn1
        vu = vu1
        t += d
        ptx = tx
        pty = ty
        ptz = tz
        pvx = ux
        pvy = uy
        pvz = uz
        sums[0] += se
        sums[1] += sn
        sums[2] += su
        sums[3] += tx
        sums[4] += ty
        sums[5] += tz
        sums[6] += ux
        sums[7] += uy
        sums[8] += uz
        sums[9] += d
        if decim > 0 and (k + 1) % decim == 0 and ih < nh:
            hist[ih, 0] = t
            hist[ih, 1] = lat
            hist[ih, 2] = lon
            hist[ih, 3] = h
            hist[ih, 4] = ve
            hist[ih, 5] = vn
            hist[ih, 6] = vu
            hist[ih, 7] = q0
            hist[ih, 8] = q1
            hist[ih, 9] = q2
            hist[ih, 10] = q3
            ih += 1
    out[0] = t
    out[1] = lat
    out[2] = lon
    out[3] = h
    out[4] = ve
    out[5] = vn
    out[6] = vu
    out[7] = q0
    out[8] = q1
    out[9] = q2
    out[10] = q3
    out[11] = ptx
    out[12] = pty
    out[13] = ptz
    out[14] = pvx
    out[15] = pvy
    out[16] = pvz
    return out, hist, sums


@numba.njit(cache=True)
def attitude_chain_kernel(dtheta, coning):
    """Body attitude in its own start frame frozen in inertial space (private).

    ``q[k]`` is the quaternion of C_b(t_k)^{b(t_0)} after the first k angle increments
    (q[0] = identity), each step the rotation vector ``dtheta_k`` plus the two-sample
    coning term ``dtheta_{k-1} x dtheta_k / 12`` when ``coning``.  Plain-NumPy twin:
    :func:`nav.inertial_align.attitude_chain_reference`.
    """
    n = dtheta.shape[0]
    q = np.empty((n + 1, 4))
    w, x, y, z = 1.0, 0.0, 0.0, 0.0
    q[0, 0], q[0, 1], q[0, 2], q[0, 3] = w, x, y, z
    px, py, pz = 0.0, 0.0, 0.0
    for k in range(n):
        ax, ay, az = dtheta[k, 0], dtheta[k, 1], dtheta[k, 2]
        rx, ry, rz = ax, ay, az
        if coning and k > 0:
            rx += (py * az - pz * ay) / 12.0
            ry += (pz * ax - px * az) / 12.0
            rz += (px * ay - py * ax) / 12.0
        c, sx, sy, sz = _rv_quat(rx, ry, rz, 1.0)
        w, x, y, z = (w * c - x * sx - y * sy - z * sz,
                      w * sx + x * c + y * sz - z * sy,
                      w * sy - x * sz + y * c + z * sx,
                      w * sz + x * sy - y * sx + z * c)
        nq = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / nq, x / nq, y / nq, z / nq
        q[k + 1, 0], q[k + 1, 1], q[k + 1, 2], q[k + 1, 3] = w, x, y, z
        px, py, pz = ax, ay, az
    return q


@numba.njit(cache=True)
def cholesky_whiten_kernel(r, b):
    """Cholesky factor L of the SPD matrix ``r`` (m, m) and ``L^-1 b`` for ``b`` (m, k);
    returns ``(L^-1 b, log det r)`` (private; single-threaded on purpose: small dense
    systems, where a threaded BLAS on a loaded machine is slower by orders of magnitude).
    Plain twin: ``np.linalg.cholesky`` + ``scipy.linalg.solve_triangular``
    (:func:`nav.inertial_align.whiten_reference`)."""
    m = r.shape[0]
    lo = np.zeros((m, m))
    logdet = 0.0
    for j in range(m):
        s = r[j, j]
        for k in range(j):
            s -= lo[j, k] * lo[j, k]
        if s <= 0.0:
            return np.full(b.shape, np.nan), np.nan
        d = math.sqrt(s)
        lo[j, j] = d
        logdet += 2.0 * math.log(d)
        for i in range(j + 1, m):
            s = r[i, j]
            for k in range(j):
                s -= lo[i, k] * lo[j, k]
            lo[i, j] = s / d
    out = np.empty(b.shape)
    for c in range(b.shape[1]):
        for i in range(m):
            s = b[i, c]
            for k in range(i):
                s -= lo[i, k] * out[k, c]
            out[i, c] = s / lo[i, i]
    return out, logdet
