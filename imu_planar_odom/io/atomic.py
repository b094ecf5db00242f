"""
All-or-nothing output directories: nothing half-written is ever left at the output path.

The writer works in a hidden staging directory beside the output (same parent, so the final
``rename`` is atomic on POSIX and never crosses a filesystem). The staging directory is renamed
to the output only when the ``with`` body finishes without an exception; on any exception, and
on SIGINT or SIGTERM (turned into exceptions for the duration), it is removed.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
import os
from pathlib import Path
import shutil
import signal
import tempfile
import threading
from types import FrameType
from typing import Any

from imu_planar_odom.io.errors import OutputError, TerminatedError

#: Signals turned into exceptions while an output directory is being written.
HANDLED_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)


class _SignalGuard:
    """
    Raise KeyboardInterrupt (SIGINT) or TerminatedError (other signals) while armed.

    While disarmed (during cleanup and the final rename) a signal is only remembered, and
    :meth:`reraise_pending` raises it once the cleanup is done, so a second Ctrl-C cannot
    interrupt the removal of the staging directory.
    """

    def __init__(self) -> None:
        """Start disarmed, with no handlers installed and no signal pending."""
        self.armed = False
        self.pending: int | None = None
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        """Raise for ``signum`` when armed, else remember it."""
        del frame
        if not self.armed:
            if self.pending is None:
                self.pending = signum
            return
        self.armed = False
        raise _exception_for(signum)

    def install(self) -> None:
        """Install the handlers (main thread only: Python delivers signals there) and arm."""
        if threading.current_thread() is threading.main_thread():
            for sig in HANDLED_SIGNALS:
                self._old[sig] = signal.signal(sig, self._handler)
        self.armed = True

    def restore(self) -> None:
        """Disarm and put the previous handlers back."""
        self.armed = False
        for sig, old in self._old.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)
        self._old.clear()

    def reraise_pending(self) -> None:
        """Raise the exception for a signal that arrived while disarmed, if any."""
        if self.pending is not None:
            signum, self.pending = self.pending, None
            raise _exception_for(signum)


def _exception_for(signum: int) -> BaseException:
    """Return KeyboardInterrupt for SIGINT, else TerminatedError(signum)."""
    if signum == signal.SIGINT:
        return KeyboardInterrupt()
    return TerminatedError(signum)


def _exists(path: Path) -> bool:
    """Return True if ``path`` exists, counting a dangling symlink as existing."""
    return path.exists() or path.is_symlink()


def check_output(out: Path | str, force: bool, inputs: Sequence[Path | str] = ()) -> None:
    """
    Refuse an output path before any work: it exists without ``force``, or it is an input.

    :param out: the file or directory to be written.
    :param force: an existing ``out`` may be replaced.
    :param inputs: paths that will be read; ``out`` must not be one or contain one, since
        replacing it would delete the recording.
    :raises OutputError: with the path and what to do.
    """
    out = Path(out)
    if _exists(out) and not force:
        raise OutputError(f'{out}: already exists; pass --force to replace it')
    target = out.resolve()
    for item in inputs:
        path = Path(item).resolve()
        if path == target or target in path.parents:
            raise OutputError(f'{out}: is or contains the input {item}; choose another output '
                              'path')


def _remove(path: Path) -> None:
    """Remove a file, symlink or directory tree at ``path``; ignore it if already gone."""
    if path.is_symlink() or path.is_file():
        path.unlink(missing_ok=True)
    elif path.is_dir():
        shutil.rmtree(path, ignore_errors=True)


def _publish(staged: Path, out: Path, force: bool) -> None:
    """
    Rename ``staged`` to ``out``, moving an existing ``out`` aside first when ``force``.

    The old output is renamed to a hidden ``.OUT.old-<pid>-…`` sibling, the staged directory
    takes its place, and only then is the old one deleted; if the second rename fails the old
    output is put back.

    :param staged: the finished staging directory.
    :param out: the output path.
    :param force: replace an existing ``out``.
    :raises OutputError: ``out`` appeared meanwhile without ``force``, or a rename failed.
    """
    old: Path | None = None
    if _exists(out):
        if not force:
            raise OutputError(f'{out}: appeared while writing; not replacing it without force '
                              '(--force)')
        old = Path(tempfile.mkdtemp(prefix=f'.{out.name}.old-{os.getpid()}-', dir=out.parent))
        old.rmdir()
        try:
            os.replace(out, old)
        except OSError as err:
            raise OutputError(f'{out}: cannot move the existing output aside: {err}') from err
    try:
        os.replace(staged, out)
    except OSError as err:
        if old is not None:
            os.replace(old, out)
        raise OutputError(f'{out}: cannot rename {staged.name} into place: {err}') from err
    if old is not None:
        _remove(old)


@contextmanager
def atomic_output_dir(out: Path, force: bool = False, create: bool = True) -> Iterator[Path]:
    """
    Yield a staging directory that becomes ``out`` only if the ``with`` body succeeds.

    The staging directory is ``<parent>/.<OUT>.partial-<pid>-<random>/<OUT>``: its hidden
    parent sits beside ``out`` and the yielded directory already carries the final base name, so
    writers that name files after their directory (rosbags' ``<OUT>.mcap``) produce the right
    names. On success it is renamed to ``out`` (replacing ``out`` when ``force``); on any
    exception, KeyboardInterrupt (SIGINT) or :class:`TerminatedError` (SIGTERM) the hidden
    parent is removed and the exception propagates. Signal handlers are installed only in the
    main thread and the previous handlers are restored on exit.

    :param out: the output directory to create.
    :param force: replace an existing ``out`` instead of refusing it.
    :param create: create the yielded directory (``True``) or leave it to the body, for writers
        such as ``rosbags.rosbag2.Writer`` that refuse an existing path (``False``).
    :returns: a context manager yielding the staging directory path.
    :raises OutputError: ``out`` exists and ``force`` is false, the parent cannot be created,
        or the body created nothing at the yielded path.
    """
    out = Path(out)
    check_output(out, force)
    if out.name in ('', '.', '..'):
        raise OutputError(f'{out}: not a usable output directory name')
    parent = out.parent
    guard = _SignalGuard()
    guard.install()
    guard.armed = False  # a signal while the staging directory is made waits: nothing leaks
    holder: Path | None = None
    try:
        try:
            parent.mkdir(parents=True, exist_ok=True)
            holder = Path(tempfile.mkdtemp(prefix=f'.{out.name}.partial-{os.getpid()}-',
                                           dir=parent))
        except OSError as err:
            raise OutputError(f'{out}: cannot create a staging directory in {parent}: '
                              f'{err}') from err
        staged = holder / out.name
        if create:
            staged.mkdir()
        guard.armed = True
        guard.reraise_pending()
        yield staged
        guard.armed = False
        if not staged.is_dir():
            raise OutputError(f'{out}: the writer created nothing at {staged}')
        _publish(staged, out, force)
    finally:
        # Keep the handlers installed but disarmed while cleaning up, so a second Ctrl-C cannot
        # interrupt the removal; a signal received meanwhile is raised afterwards.
        guard.armed = False
        if holder is not None:
            _remove(holder)
        guard.restore()
    guard.reraise_pending()
