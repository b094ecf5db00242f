"""
The ``track`` output: one CSV row per pose, header ``t,x,y,yaw,v,d``.

``t`` is the stamp in s (UTC epoch, exact to the ns), ``x`` and ``y`` in m in odom, ``yaw`` in
rad (unwrapped), ``v`` the speed along base_link +x in m/s (signed for Algorithm 1), ``d`` the
path length in m. The file is written beside its final name and renamed into place, so a
crash or Ctrl-C never leaves half a file.
"""

from __future__ import annotations

import os
from pathlib import Path
import tempfile

from imu_planar_odom.core.offline import Trajectory
from imu_planar_odom.io.atomic import check_output
from imu_planar_odom.io.errors import InputError, OutputError
import numpy as np

HEADER = 't,x,y,yaw,v,d'


def write_trajectory_csv(path: Path, traj: Trajectory, force: bool = False) -> None:
    """
    Write ``traj`` to ``path`` atomically.

    :raises OutputError: ``path`` exists and not ``force``, or it cannot be written.
    """
    path = Path(path)
    check_output(path, force)
    sec, nsec = np.divmod(traj.stamp_ns, 1_000_000_000)
    lines = [HEADER]
    lines.extend(f'{s}.{n:09d},{x:.9f},{y:.9f},{yaw:.9f},{v:.9f},{d:.9f}'
                 for s, n, x, y, yaw, v, d in zip(sec.tolist(), nsec.tolist(),
                                                  traj.x.tolist(), traj.y.tolist(),
                                                  traj.yaw.tolist(), traj.v.tolist(),
                                                  traj.d.tolist()))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.partial', dir=path.parent)
    except OSError as err:
        raise OutputError(f'{path}: cannot write: {err}') from err
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # as open() would, not mkstemp's 0600
        with os.fdopen(fd, 'w', encoding='utf-8', newline='\n') as f:
            f.write('\n'.join(lines) + '\n')
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError):
            raise OutputError(f'{path}: cannot write: {err}') from err
        raise


def read_trajectory_csv(path: Path) -> dict[str, np.ndarray]:
    """
    Read a file written by :func:`write_trajectory_csv`; ``t`` comes back as int64 ns.

    :raises InputError: wrong header or unparsable rows.
    """
    path = Path(path)
    with open(path, encoding='utf-8') as f:
        header = f.readline().strip()
        if header != HEADER:
            raise InputError(path, f'expected the header {HEADER!r}, got {header!r}', line=1)
        rows = [line.rstrip('\n').split(',') for line in f]
    try:
        t = np.array([int(r[0].replace('.', '')) for r in rows], dtype=np.int64)
        vals = np.array([[float(v) for v in r[1:]] for r in rows]).reshape(-1, 5)
    except (ValueError, IndexError) as err:
        raise InputError(path, f'unparsable row: {err}') from err
    out = {'t': t}
    for k, name in enumerate(HEADER.split(',')[1:]):
        out[name] = vals[:, k]
    return out
