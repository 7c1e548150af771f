"""Rotations: DCMs, quaternions (scalar first), rotation vectors and the spec's Euler angles.

Frames (``shared/spec/formats.md``): navigation n = East-North-Up, body b = Right-
Forward-Up.  ``mat_nb`` is C_b^n: it takes b-frame vectors to n (``v_n = mat_nb @ v_b``);
the quaternion ``quat_nb`` represents the same rotation (``quat_to_mat(quat_nb) ==
mat_nb``), Hamilton product, scalar first ``[w, x, y, z]``.

The Euler angles of the spec
----------------------------
pitch theta (nose up positive), roll phi (right side down positive), heading psi
(clockwise from true north, [0, 2 pi)).  With ``R_x, R_y, R_z`` the right-handed
(active) elementary rotations about the axes,

    C_b^n = R_z(-psi) R_x(theta) R_y(phi)

i.e. starting from a level body with y north: turn by heading about up in the negative
(clockwise seen from above) sense, then pitch about the body x (right) axis, then roll
about the body y (forward) axis.  Written out (c = cos, s = sin)::

    C_b^n = [[ cH cR + sH sP sR,  sH cP,  cH sR - sH sP cR],
             [-sH cR + cH sP sR,  cH cP, -sH sR - cH sP cR],
             [-cP sR,             sP,     cP cR]]

with H = heading psi, P = pitch theta, R = roll phi.

Checks of the spec: level with psi = 90 deg, body y (column 1) = [1, 0, 0] = East;
nose up (theta > 0) gives body y an Up component sin(theta) > 0; right side down
(phi > 0) gives body x (column 0) an Up component -cos(theta) sin(phi) < 0.
This is the "heading-pitch-roll" (3-1-2) sequence common in land INS with an ENU/RFU
convention (e.g. Yan Gongmin, "Strapdown Inertial Navigation Algorithm and Integrated
Navigation Principles", NWPU Press 2016, sec. 2.5, with yaw = -heading).

Rotation vectors: Rodrigues' formula (Savage, "Strapdown Analytics", 2000, eq. 3.2.2.1-3).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "skew", "euler_to_mat_nb", "mat_nb_to_euler", "rotvec_to_mat", "mat_to_rotvec",
    "quat_to_mat", "mat_to_quat", "quat_mul", "quat_conj", "quat_normalize", "quat_rotate",
    "quat_from_rotvec", "quat_to_rotvec", "euler_to_quat_nb", "quat_nb_to_euler",
    "orthonormalize",
]


def skew(v):
    """Skew-symmetric cross-product matrix: ``skew(a) @ b == cross(a, b)``; (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1),
                     np.stack([w, z, -x], -1),
                     np.stack([-y, x, z], -1)], -2)


def euler_to_mat_nb(pitch, roll, heading):
    """C_b^n from the spec's Euler angles (rad).

    Parameters
    ----------
    pitch, roll, heading : float or array_like
        Pitch (nose up +), roll (right side down +), heading (clockwise from north), rad;
        broadcast together.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        ``R_z(-heading) R_x(pitch) R_y(roll)`` (see the module docstring).
    """
    th, ph, ps = np.broadcast_arrays(np.asarray(pitch, dtype=float),
                                     np.asarray(roll, dtype=float),
                                     np.asarray(heading, dtype=float))
    ct, st = np.cos(th), np.sin(th)
    cf, sf = np.cos(ph), np.sin(ph)
    cp, sp = np.cos(ps), np.sin(ps)
    m = np.empty(th.shape + (3, 3))
    m[..., 0, 0] = cp * cf + sp * st * sf
    m[..., 0, 1] = sp * ct
    m[..., 0, 2] = cp * sf - sp * st * cf
    m[..., 1, 0] = -sp * cf + cp * st * sf
    m[..., 1, 1] = cp * ct
    m[..., 1, 2] = -sp * sf - cp * st * cf
    m[..., 2, 0] = -ct * sf
    m[..., 2, 1] = st
    m[..., 2, 2] = ct * cf
    return m


def mat_nb_to_euler(mat_nb):
    """Spec Euler angles ``[pitch, roll, heading]`` (rad) from C_b^n.

    Parameters
    ----------
    mat_nb : array_like, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 3)
        pitch in [-pi/2, pi/2], roll in (-pi, pi], heading in [0, 2 pi).
    """
    m = np.asarray(mat_nb, dtype=float)
    pitch = np.arcsin(np.clip(m[..., 2, 1], -1.0, 1.0))
    roll = np.arctan2(-m[..., 2, 0], m[..., 2, 2])
    heading = np.mod(np.arctan2(m[..., 0, 1], m[..., 1, 1]), 2.0 * np.pi)
    heading = np.where(heading >= 2.0 * np.pi, 0.0, heading)
    return np.stack([pitch, roll, heading], axis=-1)


def rotvec_to_mat(rotvec):
    """DCM of a rotation vector (Rodrigues), shape (..., 3, 3).

    ``I + sin(a)/a [v x] + (1 - cos a)/a^2 [v x]^2`` with series for small angles.
    """
    v = np.asarray(rotvec, dtype=float)
    a2 = np.sum(v * v, axis=-1)
    a = np.sqrt(a2)
    small = a < 1e-4
    a_safe = np.where(small, 1.0, a)
    s1 = np.where(small, 1.0 - a2 / 6.0 + a2 * a2 / 120.0, np.sin(a_safe) / a_safe)
    s2 = np.where(small, 0.5 - a2 / 24.0 + a2 * a2 / 720.0,
                  (1.0 - np.cos(a_safe)) / (a_safe * a_safe))
    k = skew(v)
    return np.eye(3) + s1[..., None, None] * k + s2[..., None, None] * (k @ k)


def quat_from_rotvec(rotvec):
    """Quaternion ``[cos(a/2), sin(a/2) v/a]`` of a rotation vector, shape (..., 4)."""
    v = np.asarray(rotvec, dtype=float)
    a2 = np.sum(v * v, axis=-1)
    a = np.sqrt(a2)
    small = a < 1e-4
    a_safe = np.where(small, 1.0, a)
    s = np.where(small, 0.5 - a2 / 48.0 + a2 * a2 / 3840.0, np.sin(0.5 * a_safe) / a_safe)
    return np.concatenate([np.cos(0.5 * a)[..., None], s[..., None] * v], axis=-1)


def quat_to_rotvec(quat):
    """Rotation vector (rad) of a quaternion, angle in [0, pi], shape (..., 3)."""
    q = np.asarray(quat, dtype=float)
    q = np.where(q[..., :1] < 0, -q, q)
    w = q[..., 0]
    xyz = q[..., 1:]
    s = np.sqrt(np.sum(xyz * xyz, axis=-1))
    ang = 2.0 * np.arctan2(s, w)
    small = s < 1e-8
    fac = np.where(small, 2.0 / np.where(w == 0, 1.0, w), ang / np.where(small, 1.0, s))
    return fac[..., None] * xyz


def quat_to_mat(quat):
    """DCM of a (normalised here) scalar-first quaternion, shape (..., 3, 3)."""
    q = quat_normalize(quat)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = w * w + x * x - y * y - z * z
    m[..., 0, 1] = 2.0 * (x * y - w * z)
    m[..., 0, 2] = 2.0 * (x * z + w * y)
    m[..., 1, 0] = 2.0 * (x * y + w * z)
    m[..., 1, 1] = w * w - x * x + y * y - z * z
    m[..., 1, 2] = 2.0 * (y * z - w * x)
    m[..., 2, 0] = 2.0 * (x * z - w * y)
    m[..., 2, 1] = 2.0 * (y * z + w * x)
    m[..., 2, 2] = w * w - x * x - y * y + z * z
    return m


def mat_to_quat(mat):
    """Scalar-first quaternion (w >= 0) of a DCM (Shepperd's method), shape (..., 4).

    S. W. Shepperd, "Quaternion from rotation matrix", J. Guidance Control 1(3), 1978.
    """
    m = np.asarray(mat, dtype=float)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cands = np.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], axis=-1)
    k = np.argmax(cands, axis=-1)
    q = np.empty(m.shape[:-2] + (4,))
    # case 0: w largest
    w0 = np.sqrt(np.maximum(1.0 + tr, 0.0)) * 0.5
    x1 = np.sqrt(np.maximum(1.0 + 2 * m[..., 0, 0] - tr, 0.0)) * 0.5
    y2 = np.sqrt(np.maximum(1.0 + 2 * m[..., 1, 1] - tr, 0.0)) * 0.5
    z3 = np.sqrt(np.maximum(1.0 + 2 * m[..., 2, 2] - tr, 0.0)) * 0.5
    d21 = m[..., 2, 1] - m[..., 1, 2]
    d02 = m[..., 0, 2] - m[..., 2, 0]
    d10 = m[..., 1, 0] - m[..., 0, 1]
    s01 = m[..., 0, 1] + m[..., 1, 0]
    s02 = m[..., 0, 2] + m[..., 2, 0]
    s12 = m[..., 1, 2] + m[..., 2, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        c0 = np.stack([w0, d21 / (4 * w0), d02 / (4 * w0), d10 / (4 * w0)], -1)
        c1 = np.stack([d21 / (4 * x1), x1, s01 / (4 * x1), s02 / (4 * x1)], -1)
        c2 = np.stack([d02 / (4 * y2), s01 / (4 * y2), y2, s12 / (4 * y2)], -1)
        c3 = np.stack([d10 / (4 * z3), s02 / (4 * z3), s12 / (4 * z3), z3], -1)
    q = np.where((k == 0)[..., None], c0,
                 np.where((k == 1)[..., None], c1, np.where((k == 2)[..., None], c2, c3)))
    q = np.where(q[..., :1] < 0, -q, q)
    return quat_normalize(q)


def quat_mul(p, q):
    """Hamilton product ``p * q`` of scalar-first quaternions, shape (..., 4).

    For rotations: ``quat_to_mat(quat_mul(p, q)) == quat_to_mat(p) @ quat_to_mat(q)``.
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ], axis=-1)


def quat_conj(q):
    """Conjugate (inverse of a unit quaternion), shape (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q):
    """Unit quaternion ``q / |q|``, shape (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_rotate(q, v):
    """Rotate vectors: ``quat_to_mat(q) @ v``, shapes (..., 4), (..., 3) -> (..., 3)."""
    return np.einsum("...ij,...j->...i", quat_to_mat(q), np.asarray(v, dtype=float))


def mat_to_rotvec(mat):
    """Rotation vector (rad) of a DCM, angle in [0, pi], shape (..., 3)."""
    return quat_to_rotvec(mat_to_quat(mat))


def euler_to_quat_nb(pitch, roll, heading):
    """Quaternion of C_b^n from the spec's Euler angles (rad), shape (..., 4)."""
    return mat_to_quat(euler_to_mat_nb(pitch, roll, heading))


def quat_nb_to_euler(quat_nb):
    """Spec Euler angles ``[pitch, roll, heading]`` (rad) of a quaternion, shape (..., 3)."""
    return mat_nb_to_euler(quat_to_mat(quat_nb))


def orthonormalize(mat):
    """Nearest orthonormal matrix (polar decomposition via SVD), shape (..., 3, 3)."""
    u, _, vt = np.linalg.svd(np.asarray(mat, dtype=float))
    return u @ vt
