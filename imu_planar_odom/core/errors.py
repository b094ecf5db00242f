"""Errors raised by :mod:`imu_planar_odom.core`."""


class CoreError(Exception):
    """Base class of every error raised by the core."""


class ConfigError(CoreError, ValueError):
    """A configuration value is out of range; the message names the key, value and unit."""


class FaceDownError(CoreError):
    """
    The rest window shows the phone face-down (mean a_z < 0).

    The equations assume the screen faces up (+z up): integrating a face-down phone would mirror
    every turn. The estimator discards the window and waits for a face-up rest.
    """


class NoGravityError(FaceDownError):
    """A rest window without gravity (all-zero messages, or linear acceleration): refused."""
