"""
The paper's experiments as named scenarios, each with the fixed biases of its phone.

A scenario is a motion (:mod:`.motion`) and a :class:`~.phone.PhoneModel` whose biases are
fixed (listed in :data:`SCENARIOS` and in ``simulate --help``); the noise, jitter and drops
come from the seed. A scenario may tilt and vibrate the phone (:mod:`.perturb`: ``handpush``
does, the others only when a :class:`~.phone.Sampling` asks). :func:`simulate_scenario` merges
the two sensor streams onto the gyroscope's stamps exactly as ``csv2bag`` merges a phone
export, and returns the ground truth at those stamps.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from imu_planar_odom.io.phone_csv.merge import build_recording, Stream
from imu_planar_odom.io.recording import ImuRecording
from imu_planar_odom.sim.handpush import handpush, HANDPUSH_PERTURBATION
from imu_planar_odom.sim.motion import (figure8, lego_inner, loop, Motion, stop_and_go,
                                        straight, Truth, truth_at, wheel)
from imu_planar_odom.sim.perturb import perturb, Perturbation
from imu_planar_odom.sim.phone import MG, PhoneModel, PhoneStreams, read_motion, Sampling


@dataclass(frozen=True)
class Scenario:
    """
    One experiment.

    :param description: one line for ``--help``.
    :param motion: builds the motion.
    :param accel_bias_mg: a_x, a_y, a_z bias, mg (phone frame; Table 1: within ±20 mg).
    :param gyro_bias: w_x, w_y, w_z bias, rad/s.
    :param perturbation: its tilt and vibration (none by default; a
        :class:`~.phone.Sampling` may override them).
    """

    description: str
    motion: Callable[[], Motion]
    accel_bias_mg: tuple[float, float, float]
    gyro_bias: tuple[float, float, float]
    perturbation: Perturbation = field(default_factory=Perturbation)

    @property
    def model(self) -> PhoneModel:
        """Return the phone's error model with this scenario's biases (m/s², rad/s)."""
        return PhoneModel(accel_bias=tuple(b * MG for b in self.accel_bias_mg),
                          gyro_bias=self.gyro_bias)


#: Gyroscope bias of every scenario, rad/s: the paper measured 5e-3 rad/s about z.
_GYRO_BIAS = (0.002, -0.001, 0.005)

SCENARIOS: dict[str, Scenario] = {
    'loop': Scenario('closed rounded square, 1 m straight sides, four left turns, 0.4 m/s '
                     '(6.4 m)', lambda: loop(1.0, 0.4), (4.0, -6.0, 12.0), _GYRO_BIAS),
    'straight': Scenario('2 m straight run at 0.5 m/s', lambda: straight(0.5, 1.0, 3.0),
                         (3.0, -5.0, 10.0), _GYRO_BIAS),
    'wheel': Scenario("the paper's bicycle wheel (fig. 2): r = 22 cm, spun up over 90 deg, "
                      'ten free turns at 1 m/s, braked over 270 deg to the start angle',
                      wheel, (-4.0, 5.5, 8.0), _GYRO_BIAS),
    'lego-inner': Scenario("the paper's inner LEGO track (fig. 1): straights and R = 0.4 m "
                           'curves turning left and right around an inward waist, 7.08 m, '
                           'one lap at 0.3 m/s from rest to rest at the start',
                           lego_inner, (3.5, 4.2, -9.0), _GYRO_BIAS),
    'figure8': Scenario('figure of eight: a left and a right loop of r = 0.5 m, one lap at '
                        '0.35 m/s (6.28 m)', figure8, (-5.0, -3.0, 15.0), _GYRO_BIAS),
    'stopgo': Scenario('5 m straight line in five 1 m pushes (0.5 m/s peak) with four stops '
                       'of 1.5 s', stop_and_go, (2.5, 6.0, -7.0), _GYRO_BIAS),
    'handpush': Scenario('a phone pushed about a table by hand, without turning: 0.5 m '
                         'forward, 0.3 m sideways, 0.5 m back, a slow 0.4 m ramp (peak '
                         '0.09 m/s^2), a 0.4 m out-and-back, 0.2 m sideways, stops of '
                         '1.5-1.8 s; tilt 0.3-1.5 deg per push, vibration while moving',
                         handpush, (-3.0, 4.5, -11.0), _GYRO_BIAS, HANDPUSH_PERTURBATION),
}


@dataclass(frozen=True)
class SimulatedRun:
    """
    A simulated recording.

    :param streams: the two sensors on their own clocks (what a phone export holds).
    :param recording: both merged onto the gyroscope's stamps (what ``csv2bag`` makes).
    :param truth: the ground truth at the recording's stamps: every gyroscope sample but those
        the merge drops in a hole of the accelerometer (``drop``).
    :param motion: the motion read, with its tilt and vibration.
    """

    streams: PhoneStreams
    recording: ImuRecording
    truth: Truth
    motion: Motion | None = None


def merge_streams(streams: PhoneStreams, label: str) -> ImuRecording:
    """Return the streams merged onto the gyroscope's stamps, as ``csv2bag`` merges them."""
    accel = Stream('accelerometer', f'{label} accelerometer', streams.accel_ns, streams.accel)
    gyro = Stream('gyroscope', f'{label} gyroscope', streams.gyro_ns, streams.gyro)
    return build_recording('simulated', accel, gyro,
                           f'simulated phone clocks ({label})', (label,))


def simulate_scenario(name: str, sampling: Sampling | None = None) -> SimulatedRun:
    """
    Return scenario ``name`` read by its phone under ``sampling`` (defaults: 100 Hz, 2 s rest).

    :raises KeyError: unknown scenario.
    """
    sampling = sampling or Sampling()
    scenario = SCENARIOS[name]
    motion = scenario_motion(name, sampling)
    streams = read_motion(motion, scenario.model, sampling)
    recording = merge_streams(streams, f'simulate {name}')
    truth = truth_at(motion, recording.stamp_ns, sampling.motion_start_ns)
    return SimulatedRun(streams, recording, truth, motion)


def scenario_motion(name: str, sampling: Sampling | None = None) -> Motion:
    """
    Return the motion of scenario ``name`` with its tilt and vibration under ``sampling``.

    The scenario's :class:`~.perturb.Perturbation`, overridden by the sampling's fields,
    drawn from ``sampling.seed``; without tilt and vibration, the scenario's plain motion.

    :raises KeyError: unknown scenario.
    """
    sampling = sampling or Sampling()
    scenario = SCENARIOS[name]
    return perturb(scenario.motion(), sampling.perturbation(scenario.perturbation),
                   sampling.seed, sampling.forward_axis)
