"""Bias files are staged into place without touching signal handlers, and nothing partial."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
import re
import signal

from hypothesis import given, settings, strategies as st
from imu_planar_odom.core.bias import RestBias
from imu_planar_odom.io.bias_file import read_bias_file, write_bias_file
from imu_planar_odom.io.errors import OutputError
import pytest

BIAS = RestBias(a_fwd=0.01, a_left=-0.02, w_z=0.003, a_fwd_se=1e-4, a_left_se=2e-4,
                w_z_se=3.5e-5, accel_std=(0.02, 0.02, 0.03), gyro_std=(0.002, 0.002, 0.002),
                accel_mean=(0.1, 0.2, 9.8), tilt_deg=1.5, tilt_exceeded=False, samples=100,
                start_ns=1_700_000_000_000_000_000, end_ns=1_700_000_001_000_000_000)


def test_written_without_signal_handlers_and_replaced_whole(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No handler is set (a ROS node owns them); an older file is replaced; no staging stays."""
    def refuse(*args: object) -> None:
        raise AssertionError(f'signal.signal{args} called')

    monkeypatch.setattr(signal, 'signal', refuse)
    path = tmp_path / 'new' / 'biases.yaml'
    write_bias_file(path, BIAS, '+y', BIAS.end_ns)
    path.write_text('older\n')
    write_bias_file(path, BIAS, '+y', BIAS.end_ns)
    assert read_bias_file(path, '+y').a_fwd == BIAS.a_fwd
    assert [p.name for p in path.parent.iterdir()] == ['biases.yaml']


def test_a_failed_write_leaves_nothing(tmp_path: Path) -> None:
    """A path that is a folder: OutputError with the path; the folder is left as it was."""
    path = tmp_path / 'biases.yaml'
    path.mkdir()
    with pytest.raises(OutputError, match=re.escape(f'{path}: cannot write the bias file')):
        write_bias_file(path, BIAS, '+y', BIAS.end_ns)
    assert [p.name for p in tmp_path.iterdir()] == ['biases.yaml']
    assert list(path.iterdir()) == []


@settings(deadline=None, max_examples=60)
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=7,
                max_size=7))
def test_every_finite_value_reads_back_exactly(tmp_path_factory: pytest.TempPathFactory,
                                               values: list[float]) -> None:
    """Any finite float, exponent forms such as 3e-05 or 1e+16 included, reads back as written."""
    path = tmp_path_factory.mktemp('bias') / 'biases.yaml'
    se = [abs(v) for v in values[3:6]]
    bias = replace(BIAS, a_fwd=values[0], a_left=values[1], w_z=values[2], a_fwd_se=se[0],
                   a_left_se=se[1], w_z_se=se[2], tilt_deg=abs(values[6]) % 90.0)
    write_bias_file(path, bias, '+y', BIAS.end_ns)
    back = read_bias_file(path, '+y')
    assert (back.a_fwd, back.a_left, back.w_z) == (bias.a_fwd, bias.a_left, bias.w_z)
    assert (back.a_fwd_se, back.a_left_se, back.w_z_se) == (se[0], se[1], se[2])


def test_exponent_forms_are_yaml_floats(tmp_path: Path) -> None:
    """3e-05 (no point in the mantissa) is written 3.0e-05, which YAML reads as a float."""
    path = tmp_path / 'biases.yaml'
    write_bias_file(path, replace(BIAS, w_z_se=3e-05, a_fwd=1e16), '+y', BIAS.end_ns)
    text = path.read_text()
    assert 'w_z_se: 3.0e-05' in text and 'a_fwd: 1.0e+16' in text
    back = read_bias_file(path, '+y')
    assert back.w_z_se == 3e-05 and back.a_fwd == 1e16


def test_gyro_x_y_biases_round_trip_and_default_for_older_files(tmp_path: Path) -> None:
    """The x/y gyro biases (tilt tracking) read back; a file without them reads 0 ± se(w_z)."""
    path = tmp_path / 'biases.yaml'
    bias = replace(BIAS, w_x=0.0079, w_y=-0.0012, w_x_se=2e-5, w_y_se=3e-5)
    write_bias_file(path, bias, '+y', BIAS.end_ns)
    back = read_bias_file(path, '+y')
    assert (back.w_x, back.w_y, back.w_x_se, back.w_y_se) == (0.0079, -0.0012, 2e-5, 3e-5)
    older = [line for line in path.read_text().splitlines()
             if not line.startswith(('w_x', 'w_y'))]
    path.write_text('\n'.join(older) + '\n')
    back = read_bias_file(path, '+y')
    assert (back.w_x, back.w_y) == (0.0, 0.0)
    assert back.w_x_se == back.w_y_se == BIAS.w_z_se
