"""
``demo``: the paper's experiments, tracked and scored against ground truth (``make demo``).

The simulated recordings the project carries in ``bags/`` (iPhone 4 sensor errors; see
``simulate --help`` and ``bags/README.md``): the inner LEGO track, the 22 cm bicycle wheel, a
rounded square, and the LEGO track tilted once moving. Each is published over DDS to a real
``tracker`` node in this process (Algorithm 1) and tracked offline with both algorithms; the
demo prints and writes ``accuracy.md`` (position RMSE, end-point, path-length and heading
errors, the wheel's circles, the biases, and the paper's numbers beside ours) and draws the
paper's figures 4-9 for our data.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
import math
from pathlib import Path
import sys
import time
from typing import TYPE_CHECKING

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.sim.experiments import Experiment, EXPERIMENTS

if TYPE_CHECKING:
    from imu_planar_odom.core.offline import OfflineResult
    from imu_planar_odom.io.recording import ImuRecording
    from imu_planar_odom.ros.loopback import NodeRun
    from imu_planar_odom.viz.accuracy import ExperimentScores
    from imu_planar_odom.viz.plots import Track
    import numpy as np

DEMO_BAGS = Path('bags')

#: The paper's method, pinned: biases from the first rest window only, nothing else.
PAPER_CONFIG = TrackerConfig()


@dataclass(frozen=True)
class Result:
    """
    One experiment, tracked.

    :param experiment: what was run.
    :param recording: the samples (phone frame, m/s², rad/s).
    :param truth: the ground truth columns ``t`` (UTC ns), ``x``, ``y`` (m, odom), ``yaw``
        (rad), ``v`` (m/s), ``d`` (m).
    :param node: what the live node published (Algorithm 1), or ``None`` with ``--no-node``.
    :param offline: algorithm number -> the offline result.
    :param node_gap_m: largest distance between the node's and offline Algorithm 1's poses, m.
    """

    experiment: Experiment
    recording: ImuRecording
    truth: dict[str, np.ndarray]
    node: NodeRun | None
    offline: dict[int, OfflineResult]
    node_gap_m: float


def _load(exp: Experiment, root: Path) -> tuple[ImuRecording, dict[str, np.ndarray], str]:
    """Return the experiment's recording, truth columns and where they came from."""
    from imu_planar_odom.io.bag_reader import read_imu_bag
    from imu_planar_odom.io.trajectory_csv import read_trajectory_csv
    bag, truth = exp.bag(root), exp.truth(root)
    if bag.exists() and truth.exists():
        return read_imu_bag(bag).recording, read_trajectory_csv(truth), str(bag)
    from imu_planar_odom.sim.scenarios import simulate_scenario
    run = simulate_scenario(exp.scenario, exp.sampling)
    t = run.truth
    cols = {'t': t.stamp_ns, 'x': t.x, 'y': t.y, 'yaw': t.yaw, 'v': t.v, 'd': t.d}
    return run.recording, cols, f'simulated in memory ({bag} not found)'


def _track(exp: Experiment, root: Path, node: bool) -> Result:
    """Run the node (Algorithm 1) and both algorithms offline on one experiment."""
    import numpy as np

    from imu_planar_odom.core.offline import track_arrays
    rec, truth, where = _load(exp, root)
    print(f'{exp.key}: {exp.title}: {len(rec)} samples at {rec.rate_hz:.0f} Hz over '
          f'{rec.duration_s:.1f} s, from {where}')
    offline = {alg: track_arrays(rec.stamp_ns, rec.accel, rec.gyro,
                                 replace(PAPER_CONFIG, algorithm=alg)) for alg in (1, 2)}
    run, gap = None, math.nan
    if node:
        from imu_planar_odom.ros.loopback import run_node_on_recording
        run = run_node_on_recording(rec, {'algorithm': 1})
        tr = offline[1].trajectory
        if run.bias is None or run.stamp_ns.shape != tr.stamp_ns.shape:
            raise RuntimeError(f'{exp.key}: the node published {run.stamp_ns.shape[0]} poses, '
                               f'offline Algorithm 1 {tr.stamp_ns.shape[0]}')
        gap = float(np.hypot(run.x - tr.x, run.y - tr.y).max())
        print(f'  node: final pose x={run.x[-1]:+.3f} m, y={run.y[-1]:+.3f} m, path length '
              f'{run.d:.3f} m; {run.stamp_ns.shape[0]} Odometry messages; equals offline '
              f'Algorithm 1 to {gap:.1e} m')
    return Result(exp, rec, truth, run, offline, gap)


def _scores(results: list[Result]) -> list[ExperimentScores]:
    """Return the :class:`ExperimentScores` of each result."""
    from imu_planar_odom.core.frames import axis_map
    from imu_planar_odom.core.scoring import fit_turns, Reference, score_track
    from imu_planar_odom.sim.motion import G
    from imu_planar_odom.sim.scenarios import SCENARIOS
    from imu_planar_odom.viz.accuracy import ExperimentScores
    out = []
    amap = axis_map(PAPER_CONFIG.forward_axis)
    for r in results:
        t = r.truth
        ref = Reference(t['t'], t['x'], t['y'], t['yaw'], t['d'])
        scores = {alg: score_track(ref, o.trajectory.stamp_ns, o.trajectory.x,
                                   o.trajectory.y, o.trajectory.yaw, o.trajectory.d)
                  for alg, o in r.offline.items()}
        model = SCENARIOS[r.experiment.scenario].model
        a_fwd, a_left = amap.to_body(model.accel_bias[0], model.accel_bias[1])
        circles = None
        if r.experiment.scenario == 'wheel':
            tr = r.offline[1].trajectory
            circles = fit_turns(tr.x, tr.y, tr.yaw, 0.95 * float(abs(t['v']).max()), tr.v)
        out.append(ExperimentScores(
            r.experiment.title, scores, r.offline[1].biases[0],
            (a_fwd, a_left, model.gyro_bias[2]),
            a_fwd + r.experiment.sampling.tilt_shift_g * G, circles))
    return out


def _figures(results: list[Result], scores: list[ExperimentScores], out: Path) -> list[Path]:
    """Draw the paper's figures 4-9 for our data."""
    from imu_planar_odom.core.offline import integrate_with_bias
    from imu_planar_odom.viz import plots
    import numpy as np
    lego, wheel = results[0], results[1]

    def tracks(r: Result) -> list[Track]:
        t = r.truth
        out_ = [plots.Track('ground truth', t['t'], t['x'], t['y'], yaw=t['yaw'], v=t['v'],
                            d=t['d'], style='k:')]
        for alg, style in ((1, '-'), (2, '--')):
            tr = r.offline[alg].trajectory
            label = {1: 'Algorithm 1 (accel + gyro; node)', 2: 'Algorithm 2 (accel only)'}[alg]
            out_.append(plots.Track(label, tr.stamp_ns, tr.x, tr.y, yaw=tr.yaw, v=tr.v,
                                    d=tr.d, style=style))
        return out_

    lego_tracks = tracks(lego)
    title = lego.experiment.title
    rec, bias = lego.recording, lego.offline[1].biases[0]
    start = int(np.searchsorted(rec.stamp_ns, bias.end_ns))
    speeds = []
    for k, label in ((1, 'a_y bias compensated (v1)'), (0, 'not compensated (v2)'),
                     (2, 'double offset (v3)')):
        tr = integrate_with_bias(rec.stamp_ns[start:], rec.accel[start:], rec.gyro[start:],
                                 PAPER_CONFIG, replace(bias, a_fwd=k * bias.a_fwd))
        speeds.append((label, tr.v))
    files = [
        plots.plot_bias_speed(tr.stamp_ns, speeds, out / 'fig4_bias_speed.png',
                              f'{title}: forward speed v_y and the a_y bias'),
        plots.plot_speed(lego_tracks, out / 'fig5_speed.png', f'{title}: speed'),
        plots.plot_heading(lego_tracks, out / 'fig6_heading.png', f'{title}: heading'),
        plots.plot_path_length(lego_tracks, out / 'fig7_path_length.png',
                               f'{title}: path length'),
        plots.plot_trajectory(lego_tracks, out / 'fig8_lego_trajectories.png',
                              f'{title}: trajectories'),
    ]
    w = tracks(wheel)
    circles = scores[1].circles
    files.append(plots.plot_wheel(w[1], w[0], out / 'fig9_wheel.png',
                                  f'{wheel.experiment.title}: Algorithm 1',
                                  circle=circles.overall if circles else None))
    return files


def run(root: Path, out: Path, plot: bool = True, node: bool = True) -> int:
    """Run the demo; return an exit code."""
    from imu_planar_odom.io.errors import IoError
    from imu_planar_odom.sim.experiments import PAPER_ZERO_DRIFT_OFFSET_G
    from imu_planar_odom.sim.motion import G
    from imu_planar_odom.viz.accuracy import render_markdown
    started = time.monotonic()
    try:
        results = [_track(exp, root, node) for exp in EXPERIMENTS]
    except IoError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    scores = _scores(results)
    preamble = (
        'Made by `make demo` from the simulated recordings in `bags/` (iPhone 4 sensor errors '
        "of the paper's Table 1, fixed biases, seed 2026; `simulate --help`). The paper's "
        f'method only: biases averaged over the first {PAPER_CONFIG.rest_duration:g} s of '
        'rest, no other correction. Algorithm 1 ran in the live `tracker` node and offline, '
        'with identical results; Algorithm 2 offline. Errors are of the pose at each stamp '
        'against the truth there; the path length error is the final d minus the true one.')
    table = render_markdown(scores, PAPER_ZERO_DRIFT_OFFSET_G, G, preamble)
    print()
    print(table)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / 'accuracy.md').write_text(table, encoding='utf-8')
    except OSError as err:
        print(f'error: {out}: cannot write accuracy.md: {err}', file=sys.stderr)
        return 2
    print(f'wrote {out / "accuracy.md"}')
    if plot:
        for f in _figures(results, scores, out):
            print(f'wrote {f}')
    print(f'demo: done in {time.monotonic() - started:.1f} s')
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the demo."""
    parser = argparse.ArgumentParser(
        prog='demo', description=__doc__.split('\n\n')[1].replace('\n', ' '),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--bags', type=Path, default=DEMO_BAGS,
                        help='folder of the carried bags (each simulated in memory when absent)')
    parser.add_argument('--out', type=Path, default=Path('out/demo'),
                        help='folder for accuracy.md and the figures')
    parser.add_argument('--no-plot', action='store_true', help='skip the figures')
    parser.add_argument('--no-node', action='store_true',
                        help='offline only: do not run the tracker node over DDS')
    args = parser.parse_args(argv)
    return run(args.bags, args.out, not args.no_plot, not args.no_node)


if __name__ == '__main__':
    sys.exit(main())
