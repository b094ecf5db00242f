"""
The phone's attitude on top of a planar motion, and what its sensors read of it.

Phone frame P: x to the right edge, y to the top edge, z out of the screen. The level frame L
is the phone frame turned with the motion's heading but not tilted (z up). The attitude is
``R_LP = Rx(pitch) · Ry(roll)`` (a vector v_P in P is ``R_LP · v_P`` in L): pitch > 0 lifts
the top edge, roll > 0 lowers the right edge. At rest the accelerometer reads
``g · (-sin roll · cos pitch, sin pitch, cos roll · cos pitch)``. With the heading ψ about the
vertical, ``R_WP = Rz(ψ) · Rx(pitch) · Ry(roll)`` and the gyroscope reads the exact body rate
of it (:func:`body_rate`), no small-angle approximation. The model: docs/simulator.md, *Tilt
and vibration*.
"""

from __future__ import annotations

from imu_planar_odom.sim.motion import body_to_phone, G, ideal_readings, Motion
import numpy as np


def rotation(roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Return ``R_LP`` (N, 3, 3), phone to level frame, for roll and pitch in rad."""
    roll, pitch = np.broadcast_arrays(np.asarray(roll, float), np.asarray(pitch, float))
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    zero, one = np.zeros_like(roll), np.ones_like(roll)
    rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cp, -sp], -1),
                   np.stack([zero, sp, cp], -1)], -2)
    ry = np.stack([np.stack([cr, zero, sr], -1), np.stack([zero, one, zero], -1),
                   np.stack([-sr, zero, cr], -1)], -2)
    return rx @ ry


def level_to_phone(vec_level: np.ndarray, roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Return ``R_LPᵀ · v_L`` (N, 3): vectors given in the level frame, in the phone frame."""
    x, y, z = vec_level[:, 0], vec_level[:, 1], vec_level[:, 2]
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    y1, z1 = cp * y + sp * z, -sp * y + cp * z  # Rx(pitch)ᵀ
    return np.stack([cr * x - sr * z1, y1, sr * x + cr * z1], axis=1)  # Ry(roll)ᵀ


def gravity_direction(roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Return the unit vector (N, 3) the accelerometer reads at rest, phone frame."""
    roll, pitch = np.asarray(roll, float), np.asarray(pitch, float)
    up = np.stack([np.zeros_like(roll), np.zeros_like(roll), np.ones_like(roll)], axis=1)
    return level_to_phone(up, roll, pitch)


def body_rate(yaw_rate: np.ndarray, roll: np.ndarray, pitch: np.ndarray,
              roll_rate: np.ndarray, pitch_rate: np.ndarray) -> np.ndarray:
    """
    Return the phone-frame angular rate (N, 3), rad/s, of ``Rz(ψ) · Rx(pitch) · Ry(roll)``.

    ``ω_P = Ry(roll)ᵀ · (Rx(pitch)ᵀ · ψ̇ ẑ + pitch_rate x̂) + roll_rate ŷ``, exactly.

    :param yaw_rate: ψ̇, rad/s about the vertical.
    """
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    return np.stack([cr * pitch_rate - sr * cp * yaw_rate, sp * yaw_rate + roll_rate,
                     sr * pitch_rate + cr * cp * yaw_rate], axis=1)


def _attitude(motion: Motion, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return roll and pitch (rad) at ``t`` s since the motion start (held outside)."""
    tm = np.clip(t, 0.0, motion.duration)
    zero = np.zeros_like(tm)
    return (zero if motion.roll is None else motion.roll(tm),
            zero if motion.pitch is None else motion.pitch(tm))


def ideal_accel(motion: Motion, t: np.ndarray, forward_axis: str = '+y',
                forward_shift: float = 0.0) -> np.ndarray:
    """
    Return the ideal specific force (N, 3), m/s², phone frame, at ``t`` s since motion start.

    ``R_LPᵀ · (a_L + g ẑ)``: ``a_L`` is the planar linear acceleration (:func:`ideal_readings`)
    in the level frame plus ``motion.vertical_accel``; a level motion reads
    ``(a_x, a_y, g)`` without a rotation.

    :param forward_shift: extra forward specific force from the motion start on, m/s² (it has
        no rotation: the gyroscope does not see it).
    """
    a_fwd, a_left, _ = ideal_readings(motion, t)
    a_fwd = a_fwd + np.where(t >= 0.0, forward_shift, 0.0)
    ax, ay = body_to_phone(a_fwd, a_left, forward_axis)
    if not motion.tilted:
        return np.stack([ax, ay, np.full(t.shape, G)], axis=1)
    az = np.full(t.shape, G)
    if motion.vertical_accel is not None:
        moving = (t > 0.0) & (t < motion.duration)
        az = az + np.where(moving, motion.vertical_accel(np.clip(t, 0.0, motion.duration)),
                           0.0)
    roll, pitch = _attitude(motion, t)
    return level_to_phone(np.stack([ax, ay, az], axis=1), roll, pitch)


def ideal_gyro(motion: Motion, t: np.ndarray) -> np.ndarray:
    """Return the ideal angular rate (N, 3), rad/s, phone frame, at ``t`` s since motion start."""
    _, _, w = ideal_readings(motion, t)
    if motion.roll is None:
        zeros = np.zeros(w.shape)
        return np.stack([zeros, zeros, w], axis=1)
    moving = (t > 0.0) & (t < motion.duration)
    tm = np.clip(t, 0.0, motion.duration)
    roll, pitch = _attitude(motion, t)
    return body_rate(w, roll, pitch, np.where(moving, motion.roll_rate(tm), 0.0),
                     np.where(moving, motion.pitch_rate(tm), 0.0))
