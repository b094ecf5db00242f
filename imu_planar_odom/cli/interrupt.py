"""
SIGINT and SIGTERM in the offline executables: a clean end, never a traceback or half a file.

Python turns SIGINT into KeyboardInterrupt, but its default SIGTERM ends the process at once,
without running ``finally`` blocks, so staged outputs would stay behind. While
:func:`sigterm_raises` is active, SIGTERM raises :class:`~imu_planar_odom.io.errors.
TerminatedError` instead, which unwinds like KeyboardInterrupt: the writers' staging files are
removed (:func:`~imu_planar_odom.io.atomic.atomic_output_dir` does it on either). A signal that
the process inherited as ignored (``nohup``, background jobs) stays ignored.

The batch tools (``csv2bag``, ``track``, ``simulate``, ``demo``) wrap their ``main`` in
:func:`exits_on_signals` and end an interrupted run with one ``error: interrupted by SIGINT;
nothing written to OUT`` line (:func:`report`) and exit code 128 + the signal number: 130 for
SIGINT, 143 for SIGTERM, so scripts and ``make`` do not take an interrupted conversion for a
success. ``replay`` uses :func:`sigterm_raises` alone and stops like a node, with exit code 0.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
import functools
import os
from pathlib import Path
import shutil
import signal
import sys
import tempfile
import threading
from types import FrameType
from typing import Any, TextIO, TypeVar

from imu_planar_odom.io.errors import TerminatedError

#: What an interrupted run raises: KeyboardInterrupt (SIGINT) or TerminatedError (SIGTERM).
INTERRUPTS: tuple[type[BaseException], ...] = (KeyboardInterrupt, TerminatedError)

#: The signals handled.
SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)

_Main = TypeVar('_Main', bound=Callable[..., int])


def signal_number(exc: BaseException) -> int:
    """Return the signal behind an interrupt: SIGTERM's number for TerminatedError, else SIGINT."""
    return exc.signum if isinstance(exc, TerminatedError) else int(signal.SIGINT)


def signal_name(exc: BaseException) -> str:
    """Return the name of the signal behind an interrupt, e.g. ``'SIGINT'``."""
    number = signal_number(exc)
    try:
        return signal.Signals(number).name
    except ValueError:
        return f'signal {number}'


def exit_code(exc: BaseException) -> int:
    """Return the shell's exit code for an interrupt: 128 + signal number (130, 143)."""
    return 128 + signal_number(exc)


def outputs_text(pending: Sequence[Path | str], written: Sequence[Path | str] = ()) -> str:
    """
    Say which outputs an interrupted run did and did not write.

    :param pending: the outputs not written (each is absent, or as it was before the run).
    :param written: the outputs already written in full.
    :returns: e.g. ``'nothing written to a_bag, a.csv'`` or ``'a.csv written; nothing written
        to a_bag'``.
    """
    parts = []
    if written:
        parts.append(f'{", ".join(str(p) for p in written)} written')
    if pending or not written:
        parts.append(f'nothing written to {", ".join(str(p) for p in pending)}'
                     if pending else 'nothing written')
    return '; '.join(parts)


def forget_unhandled_interrupt() -> None:
    """
    Clear CPython's note of a KeyboardInterrupt that left code run from a string, once caught.

    CPython (3.11, 3.12) notes a KeyboardInterrupt that escapes code evaluated from a string
    (rosbags generates its serializers with ``exec``, dataclasses their methods) even when it
    is caught further up, and ``python -m`` then kills itself with SIGINT at exit instead of
    returning the exit code chosen. Every evaluation of a string clears the note first.
    """
    exec('')


def report(exc: BaseException, what: str, stream: TextIO | None = None) -> int:
    """
    Print the one line of an interrupted batch run and return its exit code.

    :param exc: the KeyboardInterrupt or TerminatedError caught.
    :param what: what was (not) written, e.g. from :func:`outputs_text`.
    :param stream: where the line goes (default sys.stderr).
    :returns: 130 for SIGINT, 143 for SIGTERM.
    """
    forget_unhandled_interrupt()
    verb = 'interrupted' if signal_number(exc) == signal.SIGINT else 'terminated'
    print(f'error: {verb} by {signal_name(exc)}; {what}',
          file=stream if stream is not None else sys.stderr)
    return exit_code(exc)


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    """Signal handler: raise TerminatedError for ``signum``."""
    del frame
    raise TerminatedError(signum)


def _in_main_thread() -> bool:
    """Return True in the main thread, the only one that may set signal handlers."""
    return threading.current_thread() is threading.main_thread()


def _restore(saved: dict[int, Any]) -> None:
    """Put back the handlers ``saved`` maps signal numbers to (None: not set from Python)."""
    for sig, handler in saved.items():
        signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


def ignore_signals() -> None:
    """
    Ignore SIGINT and SIGTERM from now on, inside :func:`sigterm_raises` (which restores them).

    For the end of an interrupted run: a second Ctrl-C must not break the cleanup or the report.
    """
    if _in_main_thread():
        for sig in SIGNALS:
            signal.signal(sig, signal.SIG_IGN)


@contextmanager
def sigterm_raises() -> Iterator[None]:
    """
    Make SIGTERM raise TerminatedError while active; restore the SIGINT and SIGTERM handlers.

    In the main thread only (Python delivers signals there); elsewhere it does nothing. An
    ignored SIGTERM stays ignored.

    :returns: a context manager.
    """
    if not _in_main_thread():
        yield
        return
    saved = {sig: signal.getsignal(sig) for sig in SIGNALS}
    if saved[signal.SIGTERM] is not signal.SIG_IGN:
        signal.signal(signal.SIGTERM, _raise_terminated)
    # A signal handler runs in whatever Python code is executing, a finalizer or a weakref
    # callback too, and CPython only prints ("Exception ignored in ...") what those raise:
    # the interrupt would be lost and the run would go on. Such an interrupt is raised again
    # a millisecond later from SIGALRM, in the code the finalizer interrupted.
    swallowed: list[BaseException] = []
    previous_hook = sys.unraisablehook

    def raise_again_soon(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, (KeyboardInterrupt, TerminatedError)):
            swallowed[:] = [unraisable.exc_value]
            signal.setitimer(signal.ITIMER_REAL, 0.001)
        else:
            previous_hook(unraisable)

    def raise_swallowed(signum: int, frame: FrameType | None) -> None:
        del signum, frame
        if swallowed:
            raise swallowed.pop().with_traceback(None)

    saved_alarm = signal.signal(signal.SIGALRM, raise_swallowed)
    sys.unraisablehook = raise_again_soon
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        sys.unraisablehook = previous_hook
        signal.signal(signal.SIGALRM, saved_alarm if saved_alarm is not None else signal.SIG_DFL)
        _restore(saved)


@contextmanager
def signals_deferred() -> Iterator[None]:
    """
    Hold SIGINT and SIGTERM back while active; deliver one that arrived afterwards.

    For steps that must not be cut in half: the renames that put several finished files in
    place, the removal of a half-written output. The held signal is raised again on exit, to
    the handler that was in place before (KeyboardInterrupt, TerminatedError, or the default).

    :returns: a context manager.
    """
    if not _in_main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        del frame
        if not pending:
            pending.append(signum)

    saved = {}
    for sig in SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            saved[sig] = signal.signal(sig, hold)
    try:
        yield
    finally:
        _restore(saved)
        if pending:
            signal.raise_signal(pending[0])


def _missing_dirs(folder: Path) -> list[Path]:
    """Return ``folder`` and its ancestors that do not exist yet, innermost first."""
    missing = []
    path = Path(os.path.abspath(folder))
    while not (path.exists() or path.is_symlink()) and path != path.parent:
        missing.append(path)
        path = path.parent
    return missing


class StagedFiles:
    """
    A hidden staging folder inside ``folder`` whose files move into ``folder`` on success.

    For outputs that are several files in a folder that may hold others (``demo --out``,
    ``track --plot``). ``with StagedFiles(folder) as stage:`` creates ``folder`` (and its
    parents) and yields the staging folder; the body writes its files there (no subfolders).
    When the body finishes without an exception the files are renamed into ``folder``
    together, with signals held back, replacing files of the same names, and :attr:`done` is
    set; a signal held back meanwhile is raised after that, so an interrupted caller checks
    :attr:`done` to tell whether the files are in place. On any exception, KeyboardInterrupt
    or TerminatedError in the body the staging folder is removed, and so are ``folder`` and
    the parents this created, if empty: nothing of the run is left.

    :param folder: the output folder.
    """

    def __init__(self, folder: Path) -> None:
        """Remember ``folder``; nothing is created before ``with``."""
        self.folder = Path(folder)
        self.done = False
        self._created: list[Path] = []
        self._stage: Path | None = None

    def __enter__(self) -> Path:
        """
        Create ``folder`` and the staging folder in it; return the staging folder.

        :raises OSError: ``folder`` cannot be created or written.
        """
        self._created = _missing_dirs(self.folder)
        try:
            with signals_deferred():  # no signal between making a folder and noting it
                self.folder.mkdir(parents=True, exist_ok=True)
                self._stage = Path(tempfile.mkdtemp(prefix='.partial-', dir=self.folder))
        except BaseException:
            self._clean_up()
            raise
        return self._stage

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        """Move the files into ``folder`` if the body succeeded; remove the staging folder."""
        try:
            if exc_type is None:
                with signals_deferred():
                    for path in sorted(self._stage.iterdir()):
                        os.replace(path, self.folder / path.name)
                    self.done = True
        finally:
            self._clean_up()

    def _clean_up(self) -> None:
        """Remove the staging folder and, unless done, the empty folders this created."""
        with signals_deferred():
            if self._stage is not None:
                shutil.rmtree(self._stage, ignore_errors=True)
            if not self.done:
                for path in self._created:
                    try:
                        path.rmdir()
                    except OSError:
                        break


def exits_on_signals(main: _Main) -> _Main:
    """
    Wrap a batch tool's ``main``: SIGTERM raises while it runs, and no interrupt escapes it.

    The command inside catches interrupts itself and names what it did not write; one that
    arrives outside it (while parsing the arguments) is reported here as ``nothing written``.

    :param main: returns the exit code.
    :returns: ``main`` returning 130 (SIGINT) or 143 (SIGTERM) with one ``error:`` line instead
        of raising.
    """
    @functools.wraps(main)
    def wrapper(*args: Any, **kwargs: Any) -> int:
        with sigterm_raises():
            try:
                return main(*args, **kwargs)
            except INTERRUPTS as exc:
                ignore_signals()
                return report(exc, outputs_text(()))
    return wrapper  # type: ignore[return-value]
