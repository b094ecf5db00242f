"""
Bias files: the biases of a calibration as YAML, so a later run can start from them.

See docs/drift_control.md, *Start from known biases*. Frames and units: a_fwd, a_left in m/s²
along base_link +x, +y (the phone axes named by ``forward_axis``, which the file records and a
reader checks); w_z in rad/s about +z, w_x and w_y about the phone x and y axes; the noise
levels per phone axis (x, y, z).
"""

from __future__ import annotations

from datetime import datetime, timezone
import math
from pathlib import Path

from imu_planar_odom.core.bias import RestBias
from imu_planar_odom.io.errors import InputError, OutputError
from imu_planar_odom.io.signals_and_staging import StagedFiles
from imu_planar_odom.io.yaml_text import yaml_float

_SCALARS = ('a_fwd', 'a_left', 'w_z', 'a_fwd_se', 'a_left_se', 'w_z_se')
#: Written since tilt tracking; a file without them reads as 0 ± the w_z standard error.
_GYRO_XY = ('w_x', 'w_y', 'w_x_se', 'w_y_se')
_TRIPLES = ('accel_std', 'gyro_std', 'accel_mean', 'accel_lr_std', 'gyro_lr_std')

_COMMENTS = {
    'a_fwd': 'forward accelerometer bias, m/s² (base_link +x)',
    'a_left': 'leftward accelerometer bias, m/s² (base_link +y)',
    'w_z': 'gyroscope bias, rad/s about +z',
    'a_fwd_se': 'standard error of a_fwd, m/s²',
    'a_left_se': 'standard error of a_left, m/s²',
    'w_z_se': 'standard error of w_z, rad/s',
    'w_x': 'gyroscope bias, rad/s about phone +x (tilt tracking)',
    'w_y': 'gyroscope bias, rad/s about phone +y (tilt tracking)',
    'w_x_se': 'standard error of w_x, rad/s',
    'w_y_se': 'standard error of w_y, rad/s',
    'accel_std': 'per-sample accelerometer noise, m/s², phone x, y, z',
    'gyro_std': 'per-sample gyroscope noise, rad/s, phone x, y, z',
    'accel_mean': 'mean specific force at rest, m/s², phone x, y, z',
    'accel_lr_std': 'long-run accelerometer noise, m/s², phone x, y, z',
    'gyro_lr_std': 'long-run gyroscope noise, rad/s, phone x, y, z',
    'tilt_deg': 'tilt at rest, deg',
    'samples': 'samples the biases were averaged over',
    'stamp': 'when the biases were estimated, UTC epoch s',
}


def write_bias_file(path: Path, bias: RestBias, forward_axis: str, stamp_ns: int) -> None:
    """
    Write ``bias`` to ``path`` atomically (replacing an older file).

    :param forward_axis: the phone axis the body frame was built on (``+y`` ...).
    :param stamp_ns: when the biases were estimated, UTC epoch ns.
    :raises OutputError: the file cannot be written.
    """
    path = Path(path)
    when = datetime.fromtimestamp(stamp_ns // 1_000_000_000, tz=timezone.utc)
    lines = ['# imu_planar_odom biases (written by the tracker node or track; read with',
             '# use_bias_file / --use-bias-file)',
             f'stamp: {stamp_ns * 1e-9:.9f}  # UTC epoch s, {when.isoformat()}',
             f"forward_axis: '{forward_axis}'  # the phone axis base_link +x points along"]
    for name in _SCALARS + _GYRO_XY:
        lines.append(f'{name}: {yaml_float(getattr(bias, name))}  # {_COMMENTS[name]}')
    for name in _TRIPLES:
        value = getattr(bias, name)
        if value is not None:
            lines.append(f'{name}: [{", ".join(yaml_float(v) for v in value)}]  '
                         f'# {_COMMENTS[name]}')
    lines.append(f'tilt_deg: {yaml_float(bias.tilt_deg)}  # {_COMMENTS["tilt_deg"]}')
    lines.append(f'samples: {bias.samples}  # {_COMMENTS["samples"]}')
    try:
        # Staged without signal handlers: the tracker node writes from an rclpy callback.
        with StagedFiles(path.parent, handle_signals=False) as stage:
            (stage / path.name).write_text('\n'.join(lines) + '\n', encoding='utf-8')
    except OSError as err:
        raise OutputError(f'{path}: cannot write the bias file: {err}') from err


def read_bias_file(path: Path, forward_axis: str, max_tilt_deg: float = 5.0) -> RestBias:
    """
    Read a file written by :func:`write_bias_file`.

    :param forward_axis: the tracker's; the file must have been written with the same one.
    :raises InputError: unreadable, not a mapping, a missing or non-finite value, or another
        forward axis (with the file and what was expected).
    """
    import yaml
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(path, f'cannot read the bias file: {err}') from err
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        raise InputError(path, f'not YAML: {" ".join(str(err).split())}',
                         line=mark.line + 1 if mark is not None else None) from err
    if not isinstance(data, dict):
        raise InputError(path, f'expected a mapping of bias names to values, got '
                         f'{type(data).__name__}')
    if data.get('forward_axis') != forward_axis:
        raise InputError(path, f"written for forward_axis {data.get('forward_axis')!r}, but "
                         f'the tracker uses {forward_axis!r}: the body biases differ')

    def number(name: str) -> float:
        value = data.get(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise InputError(path, f'{name}: expected a finite number ({_COMMENTS[name]}), got '
                             f'{value!r}')
        return float(value)

    def triple(name: str, required: bool) -> tuple[float, float, float] | None:
        value = data.get(name)
        if value is None and not required:
            return None
        if not (isinstance(value, list) and len(value) == 3 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in value)):
            raise InputError(path, f'{name}: expected three finite numbers '
                             f'({_COMMENTS[name]}), got {value!r}')
        return (float(value[0]), float(value[1]), float(value[2]))

    values = {name: number(name) for name in _SCALARS}
    values.update({name: number(name) if name in data else (
        values['w_z_se'] if name.endswith('_se') else 0.0) for name in _GYRO_XY})
    for name in ('a_fwd_se', 'a_left_se', 'w_z_se', 'w_x_se', 'w_y_se'):
        if values[name] < 0:
            raise InputError(path, f'{name}: a standard error must be >= 0, got {values[name]}')
    for name in ('accel_std', 'gyro_std', 'accel_lr_std', 'gyro_lr_std'):
        value = triple(name, name in ('accel_std', 'gyro_std'))
        if value is not None and min(value) <= 0.0:
            raise InputError(path, f'{name}: noise levels must be > 0, got {list(value)}')
    samples = data.get('samples', 0)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise InputError(path, f'samples: expected a count >= 0, got {samples!r}')
    tilt = number('tilt_deg') if 'tilt_deg' in data else 0.0
    stamp = number('stamp')
    if stamp < 0:
        raise InputError(path, f'stamp: expected UTC epoch s >= 0, got {stamp}')
    stamp_ns = int(round(stamp * 1e9))
    return RestBias(
        **values, accel_std=triple('accel_std', True), gyro_std=triple('gyro_std', True),
        accel_mean=triple('accel_mean', False) or (0.0, 0.0, 9.80665), tilt_deg=tilt,
        tilt_exceeded=tilt > max_tilt_deg, samples=samples, start_ns=stamp_ns, end_ns=stamp_ns,
        accel_lr_std=triple('accel_lr_std', False), gyro_lr_std=triple('gyro_lr_std', False))
