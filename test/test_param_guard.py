"""Unknown parameters are refused with the closest known name (tracker and bridge)."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys

from imu_planar_odom.params.guard import check_overrides, ParamSources
from imu_planar_odom.ros.bridge_node import PhoneBridgeNode
from imu_planar_odom.ros.errors import StartupError
from imu_planar_odom.ros.node import TrackerNode
import pytest
from rclpy.parameter import Parameter

SHARED = """\
/**:
  ros__parameters:
    use_sim_time: false
    robot_radius: 0.3
    rest_duration: 1.5
/tracker:
  ros__parameters:
    algorithm: 1
/planner:
  ros__parameters:
    horizon: 2.0
"""


def test_argv_sources() -> None:
    s = ParamSources.from_argv(['tracker', '--ros-args', '--params-file', 'a.yaml', '-p',
                                'x:=1', '--param', 'tracker:y:=2', '-r', 'imu:=/i', '--',
                                '-p', 'not_ros:=1'])
    assert s.files == ('a.yaml',) and s.explicit == {'x', 'y'}


def test_shared_section_names(tmp_path: Path) -> None:
    f = tmp_path / 'robot.yaml'
    f.write_text(SHARED)
    s = ParamSources((str(f),), frozenset({'rest_duration'}))
    assert s.shared_only('tracker') == {'use_sim_time', 'robot_radius'}
    shared = ParamSources((str(f),)).shared_only('planner')
    assert shared == {'use_sim_time', 'robot_radius', 'rest_duration'}


def test_check_overrides() -> None:
    declared = ['rest_duration', 'algorithm', 'max_dt']
    refused, warnings = check_overrides(['rest_duraton', 'use_sim_time',
                                         'qos_overrides./imu.subscription.depth'],
                                        declared, 'tracker')
    assert refused == ("unknown parameter 'rest_duraton' for tracker: did you mean "
                       "'rest_duration'? (`tracker --help` lists them)") and warnings == []
    assert check_overrides(['algorithm'], declared, 'tracker') == (None, [])
    refused, _ = check_overrides(['b_typo', 'a_typo'], declared, 'tracker')
    assert "'a_typo'" in refused and '1 more: b_typo' in refused


@pytest.mark.parametrize('make, typo, closest', [
    (TrackerNode, 'rest_duraton', 'rest_duration'),
    (TrackerNode, 'zupt_windw', 'zupt_window'),
    (PhoneBridgeNode, 'bind_adress', 'bind_address'),
    (PhoneBridgeNode, 'tokenfile', 'token_file'),
])
def test_nodes_refuse_a_typo(ros_context: object, make: type, typo: str, closest: str) -> None:
    with pytest.raises(StartupError) as err:
        extra = [Parameter('port', value=0)] if make is PhoneBridgeNode else []
        make(context=ros_context, parameter_overrides=[Parameter(typo, value=1.0), *extra])
    text = str(err.value)
    assert f"unknown parameter '{typo}'" in text and f"did you mean '{closest}'" in text
    assert '\n' not in text


def test_what_rclpy_understands_is_accepted(ros_context: object) -> None:
    node = TrackerNode(context=ros_context, parameter_overrides=[
        Parameter('use_sim_time', value=False),
        Parameter('start_type_description_service', value=True),
        Parameter('qos_overrides./imu.subscription.reliability', value='reliable')])
    node.destroy_node()


def _run(args: list[str], env_extra: dict[str, str] | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'imu_planar_odom.cli.tracker', '--ros-args',
                             *args], env={**os.environ, **(env_extra or {})},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_typo_stops_the_tracker_process_with_one_line() -> None:
    out = subprocess.run([sys.executable, '-m', 'imu_planar_odom.cli.tracker', '--ros-args',
                          '-p', 'rest_duraton:=2.0'], capture_output=True, text=True,
                         timeout=60, check=False)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "error: unknown parameter 'rest_duraton' for tracker: did you mean 'rest_duration'? "
        '(`tracker --help` lists them)']


def test_a_shared_params_file_only_warns(tmp_path: Path) -> None:
    f = tmp_path / 'robot.yaml'
    f.write_text(SHARED)
    proc = _run(['--params-file', str(f)])
    try:
        # It starts: the calibrating line comes after the parameter checks.
        lines = []
        for line in proc.stderr:
            lines.append(line)
            if 'calibrating:' in line:
                break
        text = ''.join(lines)
        assert "parameter 'robot_radius' from a /** section" in text
        assert 'use_sim_time' not in text and 'error' not in text
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    assert proc.returncode == 0


def test_a_typo_in_the_nodes_own_section_is_refused(tmp_path: Path) -> None:
    f = tmp_path / 'robot.yaml'
    f.write_text(SHARED + '/tracker:\n  ros__parameters:\n    max_dtt: 1.0\n')
    out = subprocess.run([sys.executable, '-m', 'imu_planar_odom.cli.tracker', '--ros-args',
                          '--params-file', str(f)], capture_output=True, text=True, timeout=60,
                         check=False)
    assert out.returncode == 2 and "did you mean 'max_dt'" in out.stderr
