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


# ------------------------------------------------------------------------------------------
# error-state filter kernels (plain twins: nav.error_model.system_matrix / discretize and
# the loop of nav.filter.ErrorStateFilter.propagate_reference; nav.filter.update_reference;
# nav.filter.guard_covariance_reference)
# ------------------------------------------------------------------------------------------
N_FULL_STATES = 20


@numba.njit(cache=True)
def _mm(a, b, out):
    """out = a @ b, skipping the zeros of the (sparse) left factor."""
    n, kk = a.shape
    m = b.shape[1]
    for i in range(n):
        for j in range(m):
            out[i, j] = 0.0
        for k in range(kk):
            aik = a[i, k]
            if aik != 0.0:
                for j in range(m):
                    out[i, j] += aik * b[k, j]


@numba.njit(cache=True)
def _mm_bt(a, b, out):
    """out = a @ b.T, summing only over the nonzeros of each row of the (sparse) b."""
    n = a.shape[0]
    m, kk = b.shape
    idx = np.empty(kk, dtype=np.int64)
    for j in range(m):
        cnt = 0
        for k in range(kk):
            if b[j, k] != 0.0:
                idx[cnt] = k
                cnt += 1
        for i in range(n):
            acc = 0.0
            for t in range(cnt):
                k = idx[t]
                acc += a[i, k] * b[j, k]
            out[i, j] = acc


@numba.njit(cache=True)
def system_matrix_full_kernel(lat, h, ve, vn, vu, c, f0, f1, f2, dg_dh, dg_dl, big):
    """Fill ``big`` (20, 20) with the full error-state F of one epoch (see
    :func:`nav.error_model.system_matrix`, whose formulas are transcribed term by term;
    ``c`` is C_b^n (3, 3), ``dg_dh``/``dg_dl`` the normal-gravity gradients)."""
    for i in range(N_FULL_STATES):
        for j in range(N_FULL_STATES):
            big[i, j] = 0.0
    sl = math.sin(lat)
    w = 1.0 - _E2 * sl * sl
    sw = math.sqrt(w)
    r_n = _A / sw
    r_m = _A * (1.0 - _E2) / (w * sw)
    rm = r_m + h
    rn = r_n + h
    cl = math.cos(lat)
    tl = sl / cl
    secl = 1.0 / cl
    wie_n = _OMEGA * cl
    wie_u = _OMEGA * sl
    wen_e = -vn / rm
    wen_n = ve / rn
    wen_u = ve * tl / rn
    # attitude rows: -[w_in x]
    wx, wy, wz = wen_e, wie_n + wen_n, wie_u + wen_u
    big[0, 1] = wz
    big[0, 2] = -wy
    big[1, 0] = -wz
    big[1, 2] = wx
    big[2, 0] = wy
    big[2, 1] = -wx
    big[0, 4] = -1.0 / rm
    big[1, 3] = 1.0 / rn
    big[2, 3] = tl / rn
    big[1, 6] = -_OMEGA * sl
    big[2, 6] = _OMEGA * cl + ve * (secl * secl) / rn
    big[0, 8] = vn / (rm * rm)
    big[1, 8] = -ve / (rn * rn)
    big[2, 8] = -ve * tl / (rn * rn)
    for i in range(3):
        for j in range(3):
            big[i, 9 + j] = -c[i, j]
            big[3 + i, 12 + j] = c[i, j]
    # velocity rows: [f x] phi
    big[3, 1] = -f2
    big[3, 2] = f1
    big[4, 0] = f2
    big[4, 2] = -f0
    big[5, 0] = -f1
    big[5, 1] = f0
    wx, wy, wz = wen_e, 2 * wie_n + wen_n, 2 * wie_u + wen_u
    big[3, 4] = wz
    big[3, 5] = -wy
    big[4, 3] = -wz
    big[4, 5] = wx
    big[5, 3] = wy
    big[5, 4] = -wx
    # [v x] d_omega_en/d(dv) and [v x] (2 d_omega_ie + d_omega_en)/d(position)
    vx = np.zeros((3, 3))
    vx[0, 1], vx[0, 2] = -vu, vn
    vx[1, 0], vx[1, 2] = vu, -ve
    vx[2, 0], vx[2, 1] = -vn, ve
    den10 = 1.0 / rn
    den20 = tl / rn
    den01 = -1.0 / rm
    dp10 = -2.0 * _OMEGA * sl
    dp20 = 2.0 * _OMEGA * cl + ve * (secl * secl) / rn
    dp02 = vn / (rm * rm)
    dp12 = -ve / (rn * rn)
    dp22 = -ve * tl / (rn * rn)
    for i in range(3):
        big[3 + i, 3] += vx[i, 1] * den10 + vx[i, 2] * den20
        big[3 + i, 4] += vx[i, 0] * den01
        big[3 + i, 6] = vx[i, 1] * dp10 + vx[i, 2] * dp20
        big[3 + i, 8] = vx[i, 0] * dp02 + vx[i, 1] * dp12 + vx[i, 2] * dp22
    big[5, 8] += dg_dh
    big[5, 6] += dg_dl
    # position rows
    big[6, 4] = 1.0 / rm
    big[6, 8] = -vn / (rm * rm)
    big[7, 3] = secl / rn
    big[7, 6] = ve * secl * tl / rn
    big[7, 8] = -ve * secl / (rn * rn)
    big[8, 5] = 1.0


@numba.njit(cache=True)
def gravity_gradients_kernel(lat, h):
    """``nav.error_model.gravity_gradients`` (the same differences of the same gravity)."""
    dg_dh = _gravity(lat, h - 0.5) - _gravity(lat, h + 0.5)
    dg_dl = (_gravity(lat - 5e-7, h) - _gravity(lat + 5e-7, h)) / 1e-6
    return dg_dh, dg_dl


@numba.njit(cache=True)
def error_state_propagate_kernel(lat, h, vel, cnb, fn, dt, qc, keep, x, p, want_total):
    """Build F (:func:`system_matrix_full_kernel`, states ``keep``; gravity gradients at the
    first sub-step as :func:`nav.error_model.system_matrix` takes them), Phi and Qd
    (:func:`nav.error_model.discretize`) of every sub-step and propagate ``x`` and ``p``
    through them (``x = Phi x``, ``P = Phi P Phi^T + Qd``; P symmetrised at the end).

    Returns ``(x, p, total, f_last)``: the propagated state and covariance, the product of
    the sub-steps' Phi (identity-sized zeros unless ``want_total``) and the last F.
    """
    k = dt.shape[0]
    n = keep.shape[0]
    dg_dh, dg_dl = gravity_gradients_kernel(lat[0], h[0])
    full = n == N_FULL_STATES
    for a in range(n):
        if keep[a] != a:
            full = False
    big = np.empty((N_FULL_STATES, N_FULL_STATES))
    fm = big if full else np.empty((n, n))
    fdt = np.empty((n, n))
    phi = np.empty((n, n))
    fq = np.empty((n, n))
    qd = np.empty((n, n))
    tmp = np.empty((n, n))
    tmp2 = np.empty((n, n))
    total = np.zeros((n, n))
    x = x.copy()
    p = p.copy()
    xn = np.empty(n)
    for s in range(k):
        system_matrix_full_kernel(lat[s], h[s], vel[s, 0], vel[s, 1], vel[s, 2], cnb[s],
                                  fn[s, 0], fn[s, 1], fn[s, 2], dg_dh, dg_dl, big)
        if not full:
            for a in range(n):
                for b in range(n):
                    fm[a, b] = big[keep[a], keep[b]]
        d = dt[s]
        for a in range(n):
            for b in range(n):
                fdt[a, b] = fm[a, b] * d
                fq[a, b] = fm[a, b] * qc[b]
        _mm(fdt, fdt, tmp)
        for a in range(n):
            for b in range(n):
                phi[a, b] = fdt[a, b] + 0.5 * tmp[a, b]
            phi[a, a] += 1.0
        _mm_bt(fq, fm, tmp)
        c2 = 0.5 * d * d
        c3 = math.pow(d, 3.0) / 3.0
        for a in range(n):
            for b in range(n):
                qd[a, b] = c2 * (fq[a, b] + fq[b, a]) + c3 * tmp[a, b]
            qd[a, a] += qc[a] * d
        for a in range(n):
            acc = 0.0
            for b in range(n):
                acc += phi[a, b] * x[b]
            xn[a] = acc
        x[:] = xn
        _mm(phi, p, tmp)
        _mm_bt(tmp, phi, p)
        for a in range(n):
            for b in range(n):
                p[a, b] += qd[a, b]
        if want_total:
            if s == 0:
                total[:, :] = phi
            else:
                _mm(phi, total, tmp2)
                total[:, :] = tmp2
    for a in range(n):
        for b in range(a + 1, n):
            v = 0.5 * (p[a, b] + p[b, a])
            p[a, b] = v
            p[b, a] = v
    return x, p, total, fm.copy()


@numba.njit(cache=True)
def _small_inverse(s):
    """Inverse of a small matrix by Gauss-Jordan elimination with partial pivoting;
    returns (inverse, ok) with ok False for an exactly singular (or non-finite) matrix."""
    m = s.shape[0]
    a = s.copy()
    inv = np.eye(m)
    if m == 1:
        if a[0, 0] == 0.0 or not math.isfinite(a[0, 0]):
            return inv, False
        inv[0, 0] = 1.0 / a[0, 0]
        return inv, True
    for col in range(m):
        piv = col
        best = abs(a[col, col])
        for r in range(col + 1, m):
            if abs(a[r, col]) > best:
                best = abs(a[r, col])
                piv = r
        if best == 0.0 or not math.isfinite(best):
            return inv, False
        if piv != col:
            for j in range(m):
                t = a[col, j]
                a[col, j] = a[piv, j]
                a[piv, j] = t
                t = inv[col, j]
                inv[col, j] = inv[piv, j]
                inv[piv, j] = t
        d = a[col, col]
        for j in range(m):
            a[col, j] /= d
            inv[col, j] /= d
        for r in range(m):
            if r != col:
                fr = a[r, col]
                if fr != 0.0:
                    for j in range(m):
                        a[r, j] -= fr * a[col, j]
                        inv[r, j] -= fr * inv[col, j]
    return inv, True


@numba.njit(cache=True)
def joseph_update_kernel(x, p, z, h, r, gate):
    """Gated Joseph-form update of :func:`nav.filter.update` (``gate < 0``: ungated).

    Returns ``(x, p, nu, s, nis, accepted)``; on rejection x and p are the inputs.
    """
    n = x.shape[0]
    m = z.shape[0]
    nu = np.empty(m)
    for i in range(m):
        acc = 0.0
        for j in range(n):
            acc += h[i, j] * x[j]
        nu[i] = z[i] - acc
    ph = np.empty((n, m))
    _mm_bt(p, h, ph)
    s = np.empty((m, m))
    _mm(h, ph, s)
    for i in range(m):
        for j in range(m):
            s[i, j] += r[i, j]
    for i in range(m):
        for j in range(i + 1, m):
            v = 0.5 * (s[i, j] + s[j, i])
            s[i, j] = v
            s[j, i] = v
    s_inv, ok = _small_inverse(s)
    if not ok:
        return x, p, nu, s, np.inf, False
    nis = 0.0
    for j in range(m):
        acc = 0.0
        for i in range(m):
            acc += nu[i] * s_inv[i, j]
        nis += acc * nu[j]
    diag_ok = True
    for i in range(m):
        if not s[i, i] > 0.0:
            diag_ok = False
    if not (math.isfinite(nis) and nis >= 0.0 and diag_ok):
        return x, p, nu, s, np.inf, False
    if gate >= 0.0 and nis > gate:
        return x, p, nu, s, nis, False
    kg = np.empty((n, m))
    _mm(ph, s_inv, kg)
    xo = np.empty(n)
    for i in range(n):
        acc = 0.0
        for j in range(m):
            acc += kg[i, j] * nu[j]
        xo[i] = x[i] + acc
    # Joseph form (I - K H) P (I - K H)^T + K R K^T, associated as M - (M H^T) K^T with
    # M = P - K (H P): the same product, at O(n^2 m) instead of O(n^3)
    hp = np.empty((m, n))
    _mm(h, p, hp)
    po = p.copy()
    for i in range(n):
        for r_ in range(m):
            kir = kg[i, r_]
            if kir != 0.0:
                for j in range(n):
                    po[i, j] -= kir * hp[r_, j]
    mh = np.empty((n, m))
    _mm_bt(po, h, mh)
    for i in range(n):
        for r_ in range(m):
            v = mh[i, r_]
            if v != 0.0:
                for j in range(n):
                    po[i, j] -= v * kg[j, r_]
    kr = np.empty((n, m))
    _mm(kg, r, kr)
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for r_ in range(m):
                acc += kr[i, r_] * kg[j, r_]
            po[i, j] += acc
    for i in range(n):
        for j in range(i + 1, n):
            v = 0.5 * (po[i, j] + po[j, i])
            po[i, j] = v
            po[j, i] = v
    return xo, po, nu, s, nis, True


@numba.njit(cache=True)
def guard_covariance_kernel(p, floor):
    """Symmetrised copy of ``p`` with negative diagonal entries raised to ``floor`` and their
    row and column zeroed (:func:`nav.filter.guard_covariance`)."""
    n = p.shape[0]
    out = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.5 * (p[i, j] + p[j, i])
    for i in range(n):
        if out[i, i] < floor:
            for j in range(n):
                out[i, j] = 0.0
                out[j, i] = 0.0
    for i in range(n):
        if 0.5 * (p[i, i] + p[i, i]) < floor:
            out[i, i] = floor
    return out


# ------------------------------------------------------------------------------------------
# measurement kernels (plain twins: nav.measurements.LdvBeam.predict, Nhc.window_rows,
# refer_to_epoch_end and _motion_frame)
# ------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def _quat_dcm(q0, q1, q2, q3, c):
    """c = DCM of the quaternion normalised here (nav.rotations.quat_to_mat)."""
    nq = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    w = q0 / nq
    x = q1 / nq
    y = q2 / nq
    z = q3 / nq
    c[0, 0] = w * w + x * x - y * y - z * z
    c[0, 1] = 2.0 * (x * y - w * z)
    c[0, 2] = 2.0 * (x * z + w * y)
    c[1, 0] = 2.0 * (x * y + w * z)
    c[1, 1] = w * w - x * x + y * y - z * z
    c[1, 2] = 2.0 * (y * z - w * x)
    c[2, 0] = 2.0 * (x * z - w * y)
    c[2, 1] = 2.0 * (y * z + w * x)
    c[2, 2] = w * w - x * x - y * y + z * z


@numba.njit(cache=True)
def _euler_dcm(pitch, roll, heading, m):
    """m = C_b^n of the spec's Euler angles (nav.rotations.euler_to_mat_nb)."""
    ct, st = math.cos(pitch), math.sin(pitch)
    cf, sf = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(heading), math.sin(heading)
    m[0, 0] = cp * cf + sp * st * sf
    m[0, 1] = sp * ct
    m[0, 2] = cp * sf - sp * st * cf
    m[1, 0] = -sp * cf + cp * st * sf
    m[1, 1] = cp * ct
    m[1, 2] = -sp * sf - cp * st * cf
    m[2, 0] = -ct * sf
    m[2, 1] = st
    m[2, 2] = ct * cf


@numba.njit(cache=True)
def motion_frame_kernel(yaw, pitch, hstep):
    """C_v^b of the motion frame and its central-difference derivatives w.r.t. yaw and
    pitch (step ``hstep``), as :class:`nav.measurements.Nhc` forms them."""
    cbv = np.empty((3, 3))
    a = np.empty((3, 3))
    b = np.empty((3, 3))
    d_y = np.empty((3, 3))
    d_p = np.empty((3, 3))
    _euler_dcm(pitch, 0.0, yaw, cbv)
    _euler_dcm(pitch, 0.0, yaw + hstep, a)
    _euler_dcm(pitch, 0.0, yaw - hstep, b)
    for i in range(3):
        for j in range(3):
            d_y[i, j] = (a[i, j] - b[i, j]) / (2 * hstep)
    _euler_dcm(pitch + hstep, 0.0, yaw, a)
    _euler_dcm(pitch - hstep, 0.0, yaw, b)
    for i in range(3):
        for j in range(3):
            d_p[i, j] = (a[i, j] - b[i, j]) / (2 * hstep)
    return cbv, d_y, d_p


@numba.njit(cache=True)
def _vertical_from_motion_row(v, c, up_b):
    """v[2] of motion along the motion frame's forward axis (up axis ``up_b`` in b)."""
    u0 = c[0, 0] * up_b[0] + c[0, 1] * up_b[1] + c[0, 2] * up_b[2]
    u1 = c[1, 0] * up_b[0] + c[1, 1] * up_b[1] + c[1, 2] * up_b[2]
    u2 = c[2, 0] * up_b[0] + c[2, 1] * up_b[1] + c[2, 2] * up_b[2]
    uz = u2 if abs(u2) > 1e-6 else 1e-6
    v[2] = -(u0 * v[0] + u1 * v[1]) / uz


@numba.njit(cache=True)
def beam_window_kernel(th, vh, qh, omega_b, te, speed, g, g_y, g_p, lever, k1,
                       vertical_aided, up_b):
    """Epoch means of one LDV beam's per-frame predictions (nav.measurements.LdvBeam).

    Returns ``(z, coef, a_mean, v_mean, t_mean)``: the mean residual ``pred - speed``, the
    mean Jacobian coefficients ``[dv (3), phi (3), eps (3), dK, dyaw, dpitch, dtau]`` (dtau
    0 with fewer than 3 frames), the mean dv coefficients, the mean INS velocity and the
    mean effective time.
    """
    m = te.shape[0]
    nh = th.shape[0]
    c = np.empty((3, 3))
    v = np.empty(3)
    pred = np.empty(m)
    coef = np.zeros(13)
    a_mean = np.zeros(3)
    v_mean = np.zeros(3)
    zsum = 0.0
    for j in range(m):
        t = te[j]
        # searchsorted(th, t, side="left") clipped to [1, nh - 1]
        lo, hi = 0, nh
        while lo < hi:
            mid = (lo + hi) // 2
            if th[mid] < t:
                lo = mid + 1
            else:
                hi = mid
        i = min(max(lo, 1), nh - 1)
        w = (t - th[i - 1]) / max(th[i] - th[i - 1], 1e-12)
        for k in range(3):
            v[k] = vh[i - 1, k] * (1.0 - w) + vh[i, k] * w
        q0 = qh[i - 1, 0] * (1.0 - w) + qh[i, 0] * w
        q1 = qh[i - 1, 1] * (1.0 - w) + qh[i, 1] * w
        q2 = qh[i - 1, 2] * (1.0 - w) + qh[i, 2] * w
        q3 = qh[i - 1, 3] * (1.0 - w) + qh[i, 3] * w
        nq = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        _quat_dcm(q0 / nq, q1 / nq, q2 / nq, q3 / nq, c)
        if not vertical_aided:
            _vertical_from_motion_row(v, c, up_b)
        ox, oy, oz = omega_b[i, 0], omega_b[i, 1], omega_b[i, 2]
        vl = np.empty(3)
        for k in range(3):
            vl[k] = c[0, k] * v[0] + c[1, k] * v[1] + c[2, k] * v[2]
        vl[0] += oy * lever[2] - oz * lever[1]
        vl[1] += oz * lever[0] - ox * lever[2]
        vl[2] += ox * lever[1] - oy * lever[0]
        s = vl[0] * g[0] + vl[1] * g[1] + vl[2] * g[2]
        pred[j] = k1 * s
        zsum += pred[j] - speed[j]
        a0 = k1 * (c[0, 0] * g[0] + c[0, 1] * g[1] + c[0, 2] * g[2])
        a1 = k1 * (c[1, 0] * g[0] + c[1, 1] * g[1] + c[1, 2] * g[2])
        a2 = k1 * (c[2, 0] * g[0] + c[2, 1] * g[1] + c[2, 2] * g[2])
        coef[0] += a0
        coef[1] += a1
        coef[2] += a2
        coef[3] += -(a1 * v[2] - a2 * v[1])
        coef[4] += -(a2 * v[0] - a0 * v[2])
        coef[5] += -(a0 * v[1] - a1 * v[0])
        coef[9] += s
        coef[10] += k1 * (vl[0] * g_y[0] + vl[1] * g_y[1] + vl[2] * g_y[2])
        coef[11] += k1 * (vl[0] * g_p[0] + vl[1] * g_p[1] + vl[2] * g_p[2])
        for k in range(3):
            v_mean[k] += v[k]
    for k in range(13):
        coef[k] /= m
    a_mean[0], a_mean[1], a_mean[2] = coef[0], coef[1], coef[2]
    for k in range(3):
        v_mean[k] /= m
    coef[6] = -k1 * (g[1] * lever[2] - g[2] * lever[1])
    coef[7] = -k1 * (g[2] * lever[0] - g[0] * lever[2])
    coef[8] = -k1 * (g[0] * lever[1] - g[1] * lever[0])
    if m >= 3:
        coef[12] = -np.mean(gradient_kernel(pred, te))
    return zsum / m, coef, a_mean, v_mean, np.mean(te)


@numba.njit(cache=True)
def gradient_kernel(f, x):
    """``np.gradient(f, x, edge_order=2)`` for 1-D ``f`` and coordinates ``x`` (n >= 3)."""
    n = f.shape[0]
    out = np.empty(n)
    dx = np.empty(n - 1)
    uniform = True
    for i in range(n - 1):
        dx[i] = x[i + 1] - x[i]
        if dx[i] != dx[0]:
            uniform = False
    if uniform:
        d = dx[0]
        for i in range(1, n - 1):
            out[i] = (f[i + 1] - f[i - 1]) / (2.0 * d)
        out[0] = (-1.5 / d) * f[0] + (2.0 / d) * f[1] + (-0.5 / d) * f[2]
        out[n - 1] = (0.5 / d) * f[n - 3] + (-2.0 / d) * f[n - 2] + (1.5 / d) * f[n - 1]
        return out
    for i in range(1, n - 1):
        dx1 = dx[i - 1]
        dx2 = dx[i]
        a = -dx2 / (dx1 * (dx1 + dx2))
        b = (dx2 - dx1) / (dx1 * dx2)
        c = dx1 / (dx2 * (dx1 + dx2))
        out[i] = a * f[i - 1] + b * f[i] + c * f[i + 1]
    dx1, dx2 = dx[0], dx[1]
    a = -(2.0 * dx1 + dx2) / (dx1 * (dx1 + dx2))
    b = (dx1 + dx2) / (dx1 * dx2)
    c = -dx1 / (dx2 * (dx1 + dx2))
    out[0] = a * f[0] + b * f[1] + c * f[2]
    dx1, dx2 = dx[n - 3], dx[n - 2]
    a = dx2 / (dx1 * (dx1 + dx2))
    b = -(dx2 + dx1) / (dx1 * dx2)
    c = (2.0 * dx2 + dx1) / (dx2 * (dx1 + dx2))
    out[n - 1] = a * f[n - 3] + b * f[n - 2] + c * f[n - 1]
    return out


@numba.njit(cache=True)
def nhc_window_kernel(vh, qh, cbv, d_y, d_p, vertical_aided):
    """Window means of the non-holonomic rows (nav.measurements.Nhc.window_rows) over the
    samples given (already strided).

    Returns ``(z (2,), coef (2, 8), a_mean (2, 3), v_mean (3,))`` with coefficients
    ``[dv (3), phi (3), ldv_dyaw, veh_dpitch]`` of the lateral and vertical rows.
    """
    m = vh.shape[0]
    c = np.empty((3, 3))
    v = np.empty(3)
    vb = np.empty(3)
    up_b = np.empty(3)
    for k in range(3):
        up_b[k] = cbv[k, 2]
    z = np.zeros(2)
    coef = np.zeros((2, 8))
    v_mean = np.zeros(3)
    for j in range(m):
        q0, q1, q2, q3 = qh[j, 0], qh[j, 1], qh[j, 2], qh[j, 3]
        nq = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        _quat_dcm(q0 / nq, q1 / nq, q2 / nq, q3 / nq, c)
        for k in range(3):
            v[k] = vh[j, k]
        if not vertical_aided:
            _vertical_from_motion_row(v, c, up_b)
        for k in range(3):
            vb[k] = c[0, k] * v[0] + c[1, k] * v[1] + c[2, k] * v[2]
            v_mean[k] += v[k]
        for r in range(2):
            col = 0 if r == 0 else 2
            e0, e1, e2 = cbv[0, col], cbv[1, col], cbv[2, col]
            a0 = c[0, 0] * e0 + c[0, 1] * e1 + c[0, 2] * e2
            a1 = c[1, 0] * e0 + c[1, 1] * e1 + c[1, 2] * e2
            a2 = c[2, 0] * e0 + c[2, 1] * e1 + c[2, 2] * e2
            z[r] += vb[0] * e0 + vb[1] * e1 + vb[2] * e2
            coef[r, 0] += a0
            coef[r, 1] += a1
            coef[r, 2] += a2
            coef[r, 3] += -(a1 * v[2] - a2 * v[1])
            coef[r, 4] += -(a2 * v[0] - a0 * v[2])
            coef[r, 5] += -(a0 * v[1] - a1 * v[0])
            coef[r, 6] += vb[0] * d_y[0, col] + vb[1] * d_y[1, col] + vb[2] * d_y[2, col]
            coef[r, 7] += vb[0] * d_p[0, col] + vb[1] * d_p[1, col] + vb[2] * d_p[2, col]
    for r in range(2):
        z[r] /= m
        for k in range(8):
            coef[r, k] /= m
    a_mean = coef[:, 0:3].copy()
    for k in range(3):
        v_mean[k] /= m
    return z, coef, a_mean, v_mean


@numba.njit(cache=True)
def nhc_slip_speeds(q_end, v_mean, omega_b):
    """Forward speed ``|(C^T v_mean)_y|`` at the epoch-end attitude ``q_end`` and the mean
    ``|omega_z|`` over ``omega_b[1:]`` (the sideslip allowance of nav.measurements.Nhc)."""
    c = np.empty((3, 3))
    nq = math.sqrt(q_end[0] ** 2 + q_end[1] ** 2 + q_end[2] ** 2 + q_end[3] ** 2)
    _quat_dcm(q_end[0] / nq, q_end[1] / nq, q_end[2] / nq, q_end[3] / nq, c)
    s_fwd = abs(c[0, 1] * v_mean[0] + c[1, 1] * v_mean[1] + c[2, 1] * v_mean[2])
    return s_fwd, abs(np.mean(omega_b[1:, 2]))


@numba.njit(cache=True)
def refer_kernel(h, a, dvw, lag, last_f, ia, iv):
    """Window-mean rows ``h`` (m, n) referred to the epoch end (refer_to_epoch_end):
    ``h[:, ia] -= (a x dvw)[:, :len(ia)]``, then ``h - lag h F~`` with F~ = ``last_f``
    without its ``[iv, ia]`` block."""
    m, n = h.shape
    hh = h.copy()
    for r in range(m):
        cr = np.empty(3)
        cr[0] = a[r, 1] * dvw[2] - a[r, 2] * dvw[1]
        cr[1] = a[r, 2] * dvw[0] - a[r, 0] * dvw[2]
        cr[2] = a[r, 0] * dvw[1] - a[r, 1] * dvw[0]
        for k in range(ia.shape[0]):
            hh[r, ia[k]] -= cr[k]
    fm = last_f.copy()
    for i in range(iv.shape[0]):
        for j in range(ia.shape[0]):
            fm[iv[i], ia[j]] = 0.0
    out = np.empty((m, n))
    for r in range(m):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += hh[r, k] * fm[k, j]
            out[r, j] = hh[r, j] - lag * acc
    return out


# ------------------------------------------------------------------------------------------
# per-epoch bookkeeping of the navigation run (plain twin: nav.navigate's
# _epoch_samples_reference)
# ------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def epoch_samples_kernel(hist_t, hist_q, dvc, dtheta, dt, gyro_bias, w_ie, t_start, t_a,
                         t_b, n_sub):
    """DCMs, prediction sub-steps and body rates of one epoch's strapdown history.

    Returns ``(c_all (k, 3, 3), last (s,), f_n (s, 3), dts (s,), omega_b (k + 1, 3))``:
    C_b^n per sample, the index of the last sample of each non-empty sub-step of
    ``linspace(t_a, t_b, n_sub + 1)``, the mean specific force in n over each sub-step,
    the sub-step lengths, and the bias-compensated body rate over the earth per sample
    (``dtheta / dt - gyro_bias - C^T w_ie``; row 0 repeats row 1).
    """
    k = hist_t.shape[0]
    c_all = np.empty((k, 3, 3))
    fn = np.empty((k, 3))
    om = np.empty((k + 1, 3))
    for i in range(k):
        c = c_all[i]
        _quat_dcm(hist_q[i, 0], hist_q[i, 1], hist_q[i, 2], hist_q[i, 3], c)
        for r in range(3):
            fn[i, r] = c[r, 0] * dvc[i, 0] + c[r, 1] * dvc[i, 1] + c[r, 2] * dvc[i, 2]
        for r in range(3):
            om[i + 1, r] = (dtheta[i, r] / dt[i] - gyro_bias[r]) - (
                c[0, r] * w_ie[0] + c[1, r] * w_ie[1] + c[2, r] * w_ie[2])
    for r in range(3):
        om[0, r] = om[1, r]
    # sub-step boundaries: numpy.linspace(t_a, t_b, n_sub + 1)[1:-1]
    step = (t_b - t_a) / n_sub
    starts = np.empty(n_sub, dtype=np.int64)
    ends = np.empty(n_sub, dtype=np.int64)
    prev = 0
    ns = 0
    for j in range(n_sub):
        if j < n_sub - 1:
            tb = (j + 1) * step + t_a
            # searchsorted(hist_t, tb, side="right")
            lo, hi = 0, k
            while lo < hi:
                mid = (lo + hi) // 2
                if hist_t[mid] <= tb:
                    lo = mid + 1
                else:
                    hi = mid
            end = lo
        else:
            end = k
        if end > prev:
            starts[ns] = prev
            ends[ns] = end
            ns += 1
        prev = max(prev, end)
    last = np.empty(ns, dtype=np.int64)
    f_n = np.zeros((ns, 3))
    dts = np.empty(ns)
    for j in range(ns):
        last[j] = ends[j] - 1
        tp = t_start if j == 0 else hist_t[ends[j - 1] - 1]
        dts[j] = hist_t[last[j]] - tp
        for i in range(starts[j], ends[j]):
            for r in range(3):
                f_n[j, r] += fn[i, r]
        for r in range(3):
            f_n[j, r] /= dts[j]
    return c_all, last, f_n, dts, om


@numba.njit(cache=True)
def correct_attitude_kernel(phi, q):
    """``normalize(q(phi) * q)``: the attitude feedback of ``nav.filter.correct_nominal``
    for one epoch (quat_from_rotvec, quat_mul, quat_normalize of ``nav.rotations``)."""
    a2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
    a = math.sqrt(a2)
    if a < 1e-4:
        s = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        s = math.sin(0.5 * a) / a
    pw, px, py, pz = math.cos(0.5 * a), s * phi[0], s * phi[1], s * phi[2]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    out = np.empty(4)
    out[0] = pw * qw - px * qx - py * qy - pz * qz
    out[1] = pw * qx + px * qw + py * qz - pz * qy
    out[2] = pw * qy - px * qz + py * qw + pz * qx
    out[3] = pw * qz + px * qy - py * qx + pz * qw
    nq = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3])
    for i in range(4):
        out[i] /= nq
    return out


@numba.njit(cache=True)
def beam_vector_kernel(yaw, pitch, beam_angle_rad, aft):
    """g, dg/dyaw, dg/dpitch of a beam (nav.measurements.beam_vector; ``aft`` True for the
    aft beam), as a (3, 3) array of rows."""
    sy, cy, sp, cp = math.sin(yaw), math.cos(yaw), math.sin(pitch), math.cos(pitch)
    k = math.tan(beam_angle_rad) * (1.0 if aft else -1.0)
    out = np.empty((3, 3))
    out[0, 0] = sy * cp + k * (-sy * sp)
    out[0, 1] = cy * cp + k * (-cy * sp)
    out[0, 2] = sp + k * cp
    out[1, 0] = cy * cp + k * (-cy * sp)
    out[1, 1] = -sy * cp + k * (sy * sp)
    out[1, 2] = 0.0 + k * 0.0
    out[2, 0] = -sy * sp + k * (-sy * cp)
    out[2, 1] = -cy * sp + k * (-cy * cp)
    out[2, 2] = cp + k * (-sp)
    return out


@numba.njit(cache=True)
def finish_rows_kernel(coef, cols, full_index, zero_full, a_mean, v_mean, t_mean, v_end,
                       t_b, g_mps2, last_f):
    """Window-mean coefficient rows placed into the layout and referred to the epoch end.

    ``coef`` (m, c) are the coefficients of the full states ``cols`` (c,), placed at
    ``full_index[cols]`` (dropped where -1); the full states ``zero_full`` get zero columns
    (held vertical channel); then :func:`refer_kernel` with ``dvw = v_end - v_mean`` plus
    gravity's part over ``lag = t_b - t_mean``.  The work of ``_place_coef`` and
    ``refer_to_epoch_end`` of :mod:`nav.measurements`.
    """
    m = coef.shape[0]
    n = last_f.shape[0]
    h = np.zeros((m, n))
    for r in range(m):
        for j in range(cols.shape[0]):
            i = full_index[cols[j]]
            if i >= 0:
                h[r, i] = coef[r, j]
        for j in range(zero_full.shape[0]):
            i = full_index[zero_full[j]]
            if i >= 0:
                h[r, i] = 0.0
    lag = t_b - t_mean
    dvw = np.empty(3)
    for k in range(3):
        dvw[k] = v_end[k] - v_mean[k]
    dvw[2] += g_mps2 * lag
    # layout positions of the attitude (full 0..2) and velocity (full 3..5) states carried
    na = 0
    nv = 0
    for k in range(3):
        if full_index[k] >= 0:
            na += 1
        if full_index[3 + k] >= 0:
            nv += 1
    ia = np.empty(na, dtype=np.int64)
    iv = np.empty(nv, dtype=np.int64)
    na = 0
    nv = 0
    for k in range(3):
        if full_index[k] >= 0:
            ia[na] = full_index[k]
            na += 1
        if full_index[3 + k] >= 0:
            iv[nv] = full_index[3 + k]
            nv += 1
    return refer_kernel(h, a_mean, dvw, lag, last_f, ia, iv)
