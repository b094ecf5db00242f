"""
SIGINT and SIGTERM as exceptions, and outputs that reach their path whole or not at all.

:func:`signals_raise` and :func:`signals_deferred` turn the signals into exceptions or hold them
back; :func:`atomic_output_dir` and :class:`StagedFiles` stage outputs and rename them into
place; :func:`exits_on_signals` and :func:`report` end an interrupted batch tool with one
``error:`` line and exit code 130 or 143. See docs/operations.md, *Exit codes and signals* and
*Staged outputs*.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import AbstractContextManager, contextmanager, ExitStack, nullcontext
import functools
import os
from pathlib import Path
import shutil
import signal
import sys
import tempfile
import threading
from types import FrameType, TracebackType
from typing import Any, TextIO, TypeVar

from imu_planar_odom.io.errors import OutputError, TerminatedError

#: What an interrupted run raises: KeyboardInterrupt (SIGINT) or TerminatedError (SIGTERM).
INTERRUPTS: tuple[type[BaseException], ...] = (KeyboardInterrupt, TerminatedError)

#: The signals handled.
SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)

_Main = TypeVar('_Main', bound=Callable[..., int])
_Handler = Callable[[int, FrameType | None], None]


# Signals.

def _in_main_thread() -> bool:
    """Return True in the main thread, the only one that may set signal handlers."""
    return threading.current_thread() is threading.main_thread()


def _raise_for(signum: int, frame: FrameType | None) -> None:
    """Signal handler: raise KeyboardInterrupt for SIGINT, else TerminatedError(signum)."""
    del frame
    raise KeyboardInterrupt() if signum == signal.SIGINT else TerminatedError(signum)


def _install(handler: _Handler, saved: dict[int, Any]) -> None:
    """Set ``handler`` for each signal not ignored, noting the previous handler in ``saved``."""
    for sig in SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            saved[sig] = signal.signal(sig, handler)


def _restore(saved: dict[int, Any]) -> None:
    """Put back the handlers ``saved`` maps signal numbers to (None: not set from Python)."""
    for sig, handler in saved.items():
        signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


@contextmanager
def signals_raise() -> Iterator[None]:
    """
    Make SIGINT and SIGTERM raise KeyboardInterrupt and TerminatedError while active.

    The previous handlers are restored at the end; an ignored signal stays ignored. A signal
    handler runs in whatever Python code is executing, a finalizer or a weakref callback too,
    and CPython only prints (``Exception ignored in ...``) what those raise: the interrupt
    would be lost and the run would go on. Such an interrupt is raised again a millisecond
    later from SIGALRM, in the code the finalizer interrupted, or at the end if that comes
    first. In the main thread only (Python delivers signals there); elsewhere it does nothing.

    :returns: a context manager.
    """
    if not _in_main_thread():
        yield
        return
    swallowed: list[BaseException] = []
    previous_hook = sys.unraisablehook

    def raise_again_soon(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, INTERRUPTS):
            swallowed[:] = [unraisable.exc_value]
            signal.setitimer(signal.ITIMER_REAL, 0.001)
        else:
            previous_hook(unraisable)

    def raise_swallowed(signum: int, frame: FrameType | None) -> None:
        del signum, frame
        if swallowed:
            raise swallowed.pop().with_traceback(None)

    saved: dict[int, Any] = {signal.SIGALRM: signal.getsignal(signal.SIGALRM)}
    try:
        signal.signal(signal.SIGALRM, raise_swallowed)
        sys.unraisablehook = raise_again_soon
        _install(_raise_for, saved)
        yield
    finally:
        if swallowed:  # its timer has not fired yet
            signal.setitimer(signal.ITIMER_REAL, 0)
        sys.unraisablehook = previous_hook
        _restore(saved)
    if swallowed:
        raise swallowed.pop().with_traceback(None)


@contextmanager
def signals_deferred() -> Iterator[None]:
    """
    Hold SIGINT and SIGTERM back while active; deliver the first that arrived afterwards.

    For steps that must not be cut in half: making, renaming and removing a staging folder,
    removing a half-written output. The held signal is raised again at the end, to the handler
    that was in place before (an enclosing :func:`signals_raise` or :func:`signals_deferred`,
    or the default). In the main thread only; elsewhere it does nothing.

    :returns: a context manager.
    """
    if not _in_main_thread():
        yield
        return
    held: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        del frame
        if not held:
            held.append(signum)

    saved: dict[int, Any] = {}
    try:
        _install(hold, saved)
        yield
    finally:
        _restore(saved)
        if held:
            signal.raise_signal(held[0])


def ignore_signals() -> None:
    """
    Ignore SIGINT and SIGTERM from now on, inside :func:`signals_raise` (which restores them).

    For the end of an interrupted run: a second Ctrl-C must not break the cleanup or the report.
    """
    if _in_main_thread():
        for sig in SIGNALS:
            signal.signal(sig, signal.SIG_IGN)


# Staged output.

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


def _missing_dirs(folder: Path) -> list[Path]:
    """Return ``folder`` and its ancestors that do not exist yet, innermost first."""
    missing = []
    path = Path(os.path.abspath(folder))
    while not _exists(path) and path != path.parent:
        missing.append(path)
        path = path.parent
    return missing


@contextmanager
def _staged(folder: Path, prefix: str, publish: Callable[[Path], None],
            handle_signals: bool = True) -> Iterator[Path]:
    """
    Yield a new hidden staging folder in ``folder``; ``publish`` it if the body succeeds.

    ``folder`` is created with its parents if missing. The staging folder is removed in any
    case; unless it was published, so are the folders made for it, if empty. With
    ``handle_signals`` the body runs under :func:`signals_raise` and making the staging folder,
    ``publish`` and the cleanup under :func:`signals_deferred` (a signal held back meanwhile is
    raised after them); without, no signal handler is touched.

    :param folder: where the staging folder is made.
    :param prefix: the start of the staging folder's name.
    :param publish: moves the finished staging folder, or what it holds, into place.
    :param handle_signals: set signal handlers while staging (the main thread of a batch tool).
    :returns: a context manager yielding the staging folder.
    :raises OSError: ``folder`` or the staging folder cannot be made.
    """
    raising = signals_raise if handle_signals else nullcontext
    deferred = signals_deferred if handle_signals else nullcontext
    created = _missing_dirs(folder)
    stage: Path | None = None
    published = False
    with raising():
        try:
            with deferred():  # no signal between making a folder and noting it
                folder.mkdir(parents=True, exist_ok=True)
                stage = Path(tempfile.mkdtemp(prefix=prefix, dir=folder))
            yield stage
            with deferred():
                publish(stage)
                published = True
        finally:
            with deferred():  # a second Ctrl-C must not cut the removal short
                if stage is not None:
                    _remove(stage)
                if not published:
                    for path in created:
                        try:
                            path.rmdir()
                        except OSError:
                            break


def _publish(staged: Path, out: Path, force: bool) -> None:
    """
    Rename ``staged`` to ``out``; with ``force`` an existing ``out`` is moved aside first.

    The old output goes to a hidden ``.OUT.old-<pid>-…`` sibling and is deleted only once the
    staged directory took its place; if that rename fails the old output is put back.

    :raises OutputError: ``out`` appeared meanwhile without ``force``, or a rename failed.
    """
    if not staged.is_dir():
        raise OutputError(f'{out}: the writer created nothing at {staged}')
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

    The staging directory is ``<parent>/.<OUT>.partial-<pid>-<random>/<OUT>``, so writers that
    name files after their directory (rosbags' ``<OUT>.mcap``) produce the right names. Signals
    and cleanup as in :func:`_staged`; the exception of a failed body propagates.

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
    with ExitStack() as stack:
        try:
            holder = stack.enter_context(_staged(
                out.parent, f'.{out.name}.partial-{os.getpid()}-',
                lambda stage: _publish(stage / out.name, out, force)))
        except OSError as err:
            raise OutputError(f'{out}: cannot create a staging directory in {out.parent}: '
                              f'{err}') from err
        staged = holder / out.name
        if create:
            staged.mkdir()
        yield staged


class StagedFiles:
    """
    A hidden staging folder ``.partial-…`` in ``folder`` whose files move into it on success.

    For files written into a folder that may hold others (``track -o``, ``--plot``,
    ``demo --out``, bias files). ``with StagedFiles(folder) as stage:`` creates ``folder`` and
    yields the staging folder; the body writes its files there (no subfolders). When the body
    succeeds the files are renamed into ``folder`` together, replacing files of the same names,
    and :attr:`done` is set, so an interrupted caller can tell whether they are in place.
    Signals and cleanup as in :func:`_staged`.

    :param folder: the output folder.
    :param handle_signals: set SIGINT and SIGTERM handlers while staging; False where another
        owns them (a ROS node's callback).
    """

    def __init__(self, folder: Path, handle_signals: bool = True) -> None:
        """Remember ``folder``; nothing is created before ``with``."""
        self.folder = Path(folder)
        self.done = False
        self._staging: AbstractContextManager[Path] = _staged(
            self.folder, '.partial-', self._move_in, handle_signals)

    def __enter__(self) -> Path:
        """Create ``folder`` and the staging folder in it, or raise OSError; return the latter."""
        return self._staging.__enter__()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> bool | None:
        """Move the files into ``folder`` if the body succeeded; remove the staging folder."""
        return self._staging.__exit__(exc_type, exc, traceback)

    def _move_in(self, stage: Path) -> None:
        """Rename the files of ``stage`` into ``folder``; set :attr:`done`."""
        for path in sorted(stage.iterdir()):
            os.replace(path, self.folder / path.name)
        self.done = True


# The end of an interrupted batch run.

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
    :returns: the shell's code, 128 + the signal number: 130 for SIGINT, 143 for SIGTERM.
    """
    forget_unhandled_interrupt()
    verb = 'interrupted' if signal_number(exc) == signal.SIGINT else 'terminated'
    print(f'error: {verb} by {signal_name(exc)}; {what}',
          file=stream if stream is not None else sys.stderr)
    return 128 + signal_number(exc)


def exits_on_signals(main: _Main) -> _Main:
    """
    Wrap a batch tool's ``main``: SIGINT and SIGTERM raise while it runs, and none escapes it.

    The command inside catches interrupts itself and names what it did not write; one that
    arrives outside it (while parsing the arguments) is reported here as ``nothing written``.

    :param main: returns the exit code.
    :returns: ``main`` returning 130 (SIGINT) or 143 (SIGTERM) with one ``error:`` line instead
        of raising.
    """
    @functools.wraps(main)
    def wrapper(*args: Any, **kwargs: Any) -> int:
        with signals_raise():
            try:
                return main(*args, **kwargs)
            except INTERRUPTS as exc:
                ignore_signals()
                return report(exc, outputs_text(()))
    return wrapper  # type: ignore[return-value]
