"""From JY901 orientation to the tail's bending angles (SPEC §4, §4a). Pure, no I/O.

Conventions
-----------
* The JY901 reports Z-Y-X Euler angles: ``R = Rz(yaw) Ry(pitch) Rx(roll)``, each a
  right-handed rotation about the named axis, R mapping the sensor's frame to the
  reference frame. Its quaternion ``(q0, q1, q2, q3) = (w, x, y, z)`` is the same R.
* With the IMU's frame aligned with the fluke frame of SPEC §2 at rest (x along the
  tail, y lateral, z up), the orientation relative to the rest pose is the R of
  eq. 4, ``Rx(phi) Rz(theta) Rx(-phi)``: a yaw bend (phi = 0) is a rotation about +z
  (yaw = +theta), a pitch bend (phi = 90 deg) a rotation about -y (pitch = -theta).
  ``theta >= 0`` and ``phi`` come from ``firmware_py.models.kinematics.joint_from_rotation``.
* **Signed angles in the bending plane.** A plane through the tail's axis at angle
  ``plane`` (an axis: ``plane`` and ``plane + 180`` are the same plane) is tracked
  from the peduncle's phi: it follows phi or phi + 180, whichever is nearer the
  previous plane, and holds still while theta is too small to define phi. In it the
  signed angle of an orientation is that of its x axis (the tail direction)
  projected on the plane: ``atan2(R10 cos(plane) + R20 sin(plane), R00)``. A swing
  through zero is then a sign change, not a jump of phi by 180 deg. For the peduncle
  it is ±theta; for the fluke it is beta, and the attack angle (seed 000, eq. 1) is
  ``alpha = 90 - |theta_signed - beta|``.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

from firmware_py.models.kinematics import Mat3, joint_from_rotation

IDENTITY: Mat3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def matrix_from_euler_deg(roll_deg: float, pitch_deg: float, yaw_deg: float) -> Mat3:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (the JY901's Z-Y-X convention)."""
    r, p, y = math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return (
        (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        (-sp, cp * sr, cp * cr),
    )


def euler_deg_from_matrix(m: Mat3) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in degrees of R, pitch in [-90, 90] (Z-Y-X)."""
    pitch = math.atan2(-m[2][0], math.hypot(m[2][1], m[2][2]))
    if math.hypot(m[0][0], m[1][0]) < 1e-12:  # gimbal lock: put it all in roll
        return math.degrees(math.atan2(-m[1][2], m[1][1])), math.degrees(pitch), 0.0
    return (math.degrees(math.atan2(m[2][1], m[2][2])), math.degrees(pitch),
            math.degrees(math.atan2(m[1][0], m[0][0])))


def matrix_from_quaternion(q0: float, q1: float, q2: float, q3: float) -> Mat3:
    """R of the (normalised) quaternion w, x, y, z; identity for a zero quaternion."""
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    if n == 0.0 or not math.isfinite(n):
        return IDENTITY
    w, x, y, z = q0 / n, q1 / n, q2 / n, q3 / n
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def quaternion_from_matrix(m: Mat3) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a rotation matrix, w >= 0 (Shepperd's method)."""
    t = m[0][0] + m[1][1] + m[2][2]
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = (0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s)
    elif m[0][0] >= m[1][1] and m[0][0] >= m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2])
        q = ((m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s)
    elif m[1][1] >= m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2])
        q = ((m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1])
        q = ((m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s)
    return q if q[0] >= 0 else (-q[0], -q[1], -q[2], -q[3])


def transpose(m: Mat3) -> Mat3:
    return ((m[0][0], m[1][0], m[2][0]), (m[0][1], m[1][1], m[2][1]), (m[0][2], m[1][2], m[2][2]))


def matmul(a: Mat3, b: Mat3) -> Mat3:
    # written out (8x faster than nested sums); "0 + ..." adds in the order sum() does, bit for bit
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = b
    return ((0 + a00 * b00 + a01 * b10 + a02 * b20, 0 + a00 * b01 + a01 * b11 + a02 * b21,
             0 + a00 * b02 + a01 * b12 + a02 * b22),
            (0 + a10 * b00 + a11 * b10 + a12 * b20, 0 + a10 * b01 + a11 * b11 + a12 * b21,
             0 + a10 * b02 + a11 * b12 + a12 * b22),
            (0 + a20 * b00 + a21 * b10 + a22 * b20, 0 + a20 * b01 + a21 * b11 + a22 * b21,
             0 + a20 * b02 + a21 * b12 + a22 * b22))


def relative(rest: Mat3, m: Mat3) -> Mat3:
    """The orientation ``m`` relative to the rest pose ``rest``: rest^T m."""
    return matmul(transpose(rest), m)


def mean_rotation(ms: Sequence[Mat3]) -> Mat3:
    """A rotation near the mean of ``ms`` (element mean, re-orthonormalised by Gram-Schmidt)."""
    if not ms:
        return IDENTITY
    k = 1.0 / len(ms)
    avg = [[sum(m[i][j] for m in ms) * k for j in range(3)] for i in range(3)]
    x = [avg[0][0], avg[1][0], avg[2][0]]
    y = [avg[0][1], avg[1][1], avg[2][1]]
    nx = math.sqrt(sum(v * v for v in x)) or 1.0
    x = [v / nx for v in x]
    d = sum(a * b for a, b in zip(x, y))
    y = [b - d * a for a, b in zip(x, y)]
    ny = math.sqrt(sum(v * v for v in y)) or 1.0
    y = [v / ny for v in y]
    z = [x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]]
    return ((x[0], y[0], z[0]), (x[1], y[1], z[1]), (x[2], y[2], z[2]))


def bend_deg(m: Mat3) -> tuple[float, float]:
    """(theta_deg >= 0, phi_deg in (-180, 180]) of an orientation relative to rest."""
    theta, phi = joint_from_rotation(m)
    return math.degrees(theta), math.degrees(phi)


def _wrap180(a: float) -> float:
    """``a`` in (-180, 180]."""
    x = math.fmod(a + 180.0, 360.0)
    if x <= 0.0:
        x += 360.0
    return x - 180.0


def track_plane_deg(prev_plane_deg: float, theta_deg: float, phi_deg: float, min_theta_deg: float) -> float:
    """The bending plane after a new (theta, phi): phi or phi + 180, the nearer to the previous
    plane (the one in (-90, 90] on a tie); unchanged while theta < ``min_theta_deg``."""
    if not theta_deg >= min_theta_deg:
        return prev_plane_deg
    a = _wrap180(phi_deg)
    b = _wrap180(phi_deg + 180.0)
    da = abs(_wrap180(a - prev_plane_deg))
    db = abs(_wrap180(b - prev_plane_deg))
    if da < db:
        return a
    if db < da:
        return b
    return a if -90.0 < a <= 90.0 else b


def signed_in_plane_deg(m: Mat3, plane_deg: float) -> float:
    """The angle of the tail direction (R's x axis) projected on the plane, signed (degrees)."""
    p = math.radians(plane_deg)
    return math.degrees(math.atan2(m[1][0] * math.cos(p) + m[2][0] * math.sin(p), m[0][0]))


def attack_angle_deg(theta_signed_deg: float, beta_deg: float) -> float:
    """alpha = 90 - |theta - beta| (seed 000, eq. 1)."""
    return 90.0 - abs(theta_signed_deg - beta_deg)
