"""Errors raised by the readers and writers in :mod:`imu_planar_odom.io`."""

from __future__ import annotations

from pathlib import Path
import signal


class IoError(Exception):
    """Base class of every error raised by :mod:`imu_planar_odom.io`."""


class InputError(IoError):
    """
    Bad input data: the message names the file, the line (1-based) and what was expected.

    :param path: the offending file.
    :param message: what is wrong and what was expected, with the value and its unit.
    :param line: 1-based line number in ``path``, or ``None`` when the whole file is at fault.
    """

    def __init__(self, path: Path | str, message: str, line: int | None = None) -> None:
        self.path = Path(path)
        self.line = line
        self.message = message
        where = f'{self.path}:{line}' if line is not None else f'{self.path}'
        super().__init__(f'{where}: {message}')


class UnknownFormatError(InputError):
    """No reader recognises the input; the message lists the headers that were seen."""


class MultipleRecordingsError(InputError):
    """A folder holds several recordings; the message lists them (pass the files of one)."""


class MissingSensorError(InputError):
    """A recording lacks the accelerometer or the gyroscope; the message names which."""


class OutputError(IoError):
    """The output cannot be written (exists without ``force``, not writable, ...)."""


class BagError(IoError):
    """A bag cannot be read: missing, not rosbag2, no Imu topic, ambiguous topic, ..."""


class TerminatedError(BaseException):
    """
    The process received SIGTERM (or another terminating signal) while writing output.

    Derives from :class:`BaseException`, like :class:`KeyboardInterrupt`, so ``except Exception``
    cleanup code does not swallow it; the handler of
    :func:`imu_planar_odom.io.signals_and_staging.signals_raise` raises it, and the staged
    output is removed before it propagates.

    :param signum: the signal number received (e.g. 15 for SIGTERM).
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        try:
            name = signal.Signals(signum).name
        except ValueError:
            name = 'signal'
        super().__init__(f'terminated by {name} (signal {signum})')


class OptionError(IoError, ValueError):
    """An argument of a reader or writer is invalid (unknown format, unit or column mapping)."""
