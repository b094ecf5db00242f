"""
SIGINT and SIGTERM end every offline executable cleanly, each run as a real process.

The batch tools (``csv2bag``, ``track``, ``simulate``, ``demo``) exit 130 or 143 with one
``error:`` line naming what was not written, leave no output and no staging file, and keep an
existing output that ``--force`` was to replace; ``replay`` stops, says how many messages it
published, and exits 0. Each process is signalled once it is busy: a line it printed or a
staging file it made, polled against a deadline.
"""

from __future__ import annotations

from collections.abc import Callable
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from imu_planar_odom.cli.simulate import main as simulate_main
from imu_planar_odom.io.trajectory_csv import TRACK_HEADER
import pytest

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / 'bags'
DEADLINE_S = 60.0
SIGNALS = [pytest.param(signal.SIGINT, id='SIGINT'), pytest.param(signal.SIGTERM, id='SIGTERM')]
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
VERBS = {signal.SIGINT: 'interrupted by SIGINT', signal.SIGTERM: 'terminated by SIGTERM'}
#: A long recording: 20 min of rest around the motion, 100 Hz (about 121 000 samples).
LONG = ('--rest', '600', '--rest-after', '600')


pytestmark = pytest.mark.usefixtures('sigint_not_ignored')


class Tool:
    """One executable run as ``python -m imu_planar_odom.cli.<name>``, its output collected."""

    def __init__(self, name: str, *args: object, cwd: Path | None = None) -> None:
        """Start it with unbuffered output; collect stdout and stderr lines in threads."""
        env = dict(os.environ, PYTHONUNBUFFERED='1')
        self.proc = subprocess.Popen(
            [sys.executable, '-m', f'imu_planar_odom.cli.{name}', *map(str, args)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=cwd)
        self.out: list[str] = []
        self.err: list[str] = []
        self._readers = [threading.Thread(target=self._read, args=(stream, lines), daemon=True)
                         for stream, lines in ((self.proc.stdout, self.out),
                                               (self.proc.stderr, self.err))]
        for reader in self._readers:
            reader.start()

    @staticmethod
    def _read(stream: object, lines: list[str]) -> None:
        for line in stream:
            lines.append(line.rstrip('\n'))

    def text(self) -> str:
        """Return everything printed so far."""
        return '\n'.join(['--- stdout', *self.out, '--- stderr', *self.err])

    def wait_for(self, condition: Callable[[], bool], what: str) -> None:
        """Poll ``condition`` until it holds; fail if the process ends first or it takes long."""
        deadline = time.monotonic() + DEADLINE_S
        while not condition():
            if self.proc.poll() is not None:
                pytest.fail(f'exited {self.proc.returncode} before {what}:\n{self.text()}')
            if time.monotonic() > deadline:
                self.proc.kill()
                pytest.fail(f'no {what} within {DEADLINE_S:g} s:\n{self.text()}')
            time.sleep(0.002)

    def printed(self, lines: list[str], start: str) -> Callable[[], bool]:
        """Return a condition: a line of ``lines`` (``self.out`` or ``self.err``) starts so."""
        return lambda: any(line.startswith(start) for line in list(lines))

    def stop(self, sig: int) -> int:
        """Send ``sig``, wait for the end; return the exit code (no traceback printed)."""
        self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout=DEADLINE_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            pytest.fail(f'still running {DEADLINE_S:g} s after {sig!r}:\n{self.text()}')
        for reader in self._readers:
            reader.join(timeout=DEADLINE_S)
        assert 'Traceback' not in self.text(), self.text()
        return code

    def check_batch_end(self, sig: int, not_written: str) -> None:
        """Stop a batch tool; check its exit code and its one line on stderr."""
        code = self.stop(sig)
        assert code == EXIT_CODES[sig], self.text()
        assert self.err[-1:] == [f'error: {VERBS[sig]}; {not_written}'], self.text()
        assert [line for line in self.err if line.startswith('error:')] == self.err[-1:]


def staging(folder: Path) -> Callable[[], bool]:
    """Return a condition: ``folder`` holds a :class:`StagedFiles` staging folder."""
    return lambda: any(p.name.startswith('.partial-') for p in folder.iterdir())


def writing_bag(folder: Path, name: str) -> Callable[[], bool]:
    """
    Return a condition: the bag ``name`` is being written in its staging folder in ``folder``.

    That is ``.NAME.partial-…/NAME/``, which the bag writer makes once ``atomic_output_dir``
    has armed its signal handlers (the staging folder itself appears a moment before).
    """
    return lambda: any((p / name).is_dir() for p in folder.glob(f'.{name}.partial-*'))


def names(folder: Path) -> list[str]:
    """Return the entries of ``folder``, hidden ones included, sorted."""
    return sorted(p.name for p in folder.iterdir())


def old_output(path: Path) -> Path:
    """Make ``path`` an existing output directory holding one marker file; return the file."""
    path.mkdir()
    marker = path / 'old.txt'
    marker.write_text('the output of an earlier run\n')
    return marker


@pytest.fixture(scope='module')
def export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return a long recording as a phyphox export folder, for ``csv2bag`` and ``track``."""
    folder = tmp_path_factory.mktemp('input') / 'long_export'
    assert simulate_main(['loop', '--format', 'phyphox', '-o', str(folder), *LONG]) == 0
    return folder


@pytest.mark.parametrize('sig', SIGNALS)
def test_csv2bag(tmp_path: Path, export: Path, sig: int) -> None:
    out = tmp_path / 'bag'
    args = []
    if sig == signal.SIGTERM:  # an existing OUT that --force was to replace stays as it was
        marker = old_output(out)
        args = ['--force']
    tool = Tool('csv2bag', export, '-o', out, *args)
    tool.wait_for(writing_bag(tmp_path, 'bag'), 'the bag being written')
    tool.check_batch_end(sig, f'nothing written to {out}')
    if sig == signal.SIGTERM:
        assert names(tmp_path) == ['bag'] and names(out) == ['old.txt']
        assert marker.read_text() == 'the output of an earlier run\n'
    else:
        assert names(tmp_path) == []


@pytest.mark.parametrize('sig', SIGNALS)
def test_simulate(tmp_path: Path, sig: int) -> None:
    out, truth = tmp_path / 'sim_bag', tmp_path / 'sim_truth.csv'
    args = []
    if sig == signal.SIGTERM:
        marker = old_output(out)
        truth.write_text('old truth\n')
        args = ['--force']
    tool = Tool('simulate', 'loop', '-o', out, '--truth', truth, *LONG, *args)
    tool.wait_for(writing_bag(tmp_path, 'sim_bag'), 'the bag being written')
    tool.check_batch_end(sig, f'nothing written to {out}, {truth}')
    if sig == signal.SIGTERM:
        assert names(tmp_path) == ['sim_bag', 'sim_truth.csv'] and names(out) == ['old.txt']
        assert marker.read_text() == 'the output of an earlier run\n'
        assert truth.read_text() == 'old truth\n'
    else:
        assert names(tmp_path) == []


def test_track_while_tracking(tmp_path: Path, export: Path) -> None:
    """SIGINT while the core runs: no CSV, no bag, no plot folder (it was made by the check)."""
    out, bag, plots = tmp_path / 'traj.csv', tmp_path / 'traj_bag', tmp_path / 'plots'
    tool = Tool('track', export, '-o', out, '--bag-out', bag, '--plot', plots)
    tool.wait_for(tool.printed(tool.out, 'input: '), "the 'input:' line")
    tool.check_batch_end(signal.SIGINT, f'nothing written to {out}, {bag}, {plots}')
    assert names(tmp_path) == []


def test_track_while_writing_the_bag(tmp_path: Path, export: Path) -> None:
    """SIGTERM while the bag is written: the CSV is whole, the bag and the plots absent."""
    out, bag, plots = tmp_path / 'traj.csv', tmp_path / 'traj_bag', tmp_path / 'plots'
    tool = Tool('track', export, '-o', out, '--bag-out', bag, '--plot', plots)
    tool.wait_for(writing_bag(tmp_path, 'traj_bag'), 'the bag being written')
    tool.check_batch_end(signal.SIGTERM, f'{out} written; nothing written to {bag}, {plots}')
    assert names(tmp_path) == ['traj.csv']
    rows = out.read_text().splitlines()
    assert rows[0] == TRACK_HEADER and len(rows) > 100_000
    assert f'wrote {out}' in tool.out


def test_demo_while_the_node_runs(tmp_path: Path) -> None:
    """SIGINT while the live node tracks the first recording: no OUT."""
    out = tmp_path / 'demo'
    tool = Tool('demo', '--bags', BAGS, '--out', out)
    tool.wait_for(tool.printed(tool.err, '[INFO]'), 'the node logging')
    tool.check_batch_end(signal.SIGINT, f'nothing written to {out}')
    assert names(tmp_path) == []


def test_demo_while_drawing(tmp_path: Path) -> None:
    """SIGTERM while the figures are drawn: an existing OUT keeps its old files only."""
    out = tmp_path / 'demo'
    marker = old_output(out)
    (out / 'accuracy.md').write_text('old table\n')
    tool = Tool('demo', '--bags', BAGS, '--out', out, '--no-node')
    tool.wait_for(staging(out), 'staging folder')
    tool.check_batch_end(signal.SIGTERM, f'nothing written to {out}')
    assert names(tmp_path) == ['demo'] and names(out) == ['accuracy.md', 'old.txt']
    assert (out / 'accuracy.md').read_text() == 'old table\n' and marker.exists()


@pytest.mark.parametrize('sig', SIGNALS)
def test_replay(sig: int) -> None:
    """Stopping a timed replay is a normal end: exit 0 and how many messages went out."""
    topic = f'/test_signals_{os.getpid()}/imu'  # heard by no other process in the domain
    tool = Tool('replay', BAGS / 'demo_loop', '--rate', '1', '--wait', '0', '--ros-args', '-r',
                f'imu:={topic}')
    tool.wait_for(tool.printed(tool.err, 'warning: no subscriber'), 'playback')
    assert tool.stop(sig) == 0, tool.text()
    name = signal.Signals(sig).name
    assert len(tool.out) == 1 and tool.out[0].startswith(f'replay: stopped by {name} after '
                                                         'publishing '), tool.text()
    sent = int(tool.out[0].split()[-4])
    assert 0 <= sent < 2099 and tool.out[0].endswith(f'{sent} of 2099 messages')
    assert tool.err == [f'warning: no subscriber on {topic} after 0 s; publishing anyway']


class _SignalsInItsFinalizer:
    """An object whose finalizer raises ``sig`` and runs on, so its handler fires inside it."""

    def __init__(self, sig: int) -> None:
        self.sig = sig

    def __del__(self) -> None:
        signal.raise_signal(self.sig)
        for _ in range(1000):
            pass


@pytest.mark.parametrize('sig', SIGNALS)
def test_a_signal_in_a_finalizer_is_not_lost(sig: int,
                                             capfd: pytest.CaptureFixture[str]) -> None:
    """An interrupt raised in a finalizer, which CPython swallows, is raised again after it."""
    from imu_planar_odom.io.errors import TerminatedError
    from imu_planar_odom.io.signals_and_staging import signals_raise
    with pytest.raises(TerminatedError if sig == signal.SIGTERM else KeyboardInterrupt):
        with signals_raise():
            obj = _SignalsInItsFinalizer(sig)
            del obj
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                pass
    assert 'Exception ignored' not in capfd.readouterr().err
