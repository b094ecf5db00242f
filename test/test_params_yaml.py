"""config/tracker.yaml holds every declared parameter, with its default and a comment."""

from __future__ import annotations

from pathlib import Path

from imu_planar_odom.core.config import TrackerConfig
from imu_planar_odom.params.tracker import check_param, PARAMS
import yaml

YAML = Path(__file__).resolve().parents[1] / 'config' / 'tracker.yaml'


def test_yaml_keys_equal_declared_parameters() -> None:
    values = yaml.safe_load(YAML.read_text())['/**']['ros__parameters']
    assert list(values) == [p.name for p in PARAMS]
    for p in PARAMS:
        assert values[p.name] == p.default and type(values[p.name]) is type(p.default), p.name
        assert check_param(p.name, values[p.name]) is None


def test_every_key_has_a_comment_with_default_and_unit() -> None:
    lines = YAML.read_text().splitlines()
    for p in PARAMS:
        i = next(k for k, line in enumerate(lines) if line.strip().startswith(f'{p.name}:'))
        comment = []
        while lines[i - 1].strip().startswith('#'):
            i -= 1
            comment.insert(0, lines[i].strip('# '))
        text = ' '.join(comment)
        assert 'Default:' in text, p.name
        if p.unit:
            assert f'[{p.unit}]' in text, p.name


def test_core_parameters_mirror_tracker_config() -> None:
    core = {p.name: p.default for p in PARAMS if p.core}
    assert TrackerConfig(**core) == TrackerConfig()


def test_readme_documents_every_parameter() -> None:
    readme = (YAML.parents[1] / 'README.md').read_text()
    for p in PARAMS:
        assert f'| `{p.name}` |' in readme, p.name


def test_yaml_is_the_table_rendered() -> None:
    from imu_planar_odom.params.tracker import yaml_text
    assert YAML.read_text() == yaml_text()


BRIDGE_YAML = YAML.parent / 'phone_bridge.yaml'


def test_bridge_yaml_is_the_table_rendered_and_parses_to_the_defaults() -> None:
    from imu_planar_odom.params import bridge
    assert BRIDGE_YAML.read_text() == bridge.bridge_yaml_text()
    values = yaml.safe_load(BRIDGE_YAML.read_text())['/**']['ros__parameters']
    assert list(values) == [p.name for p in bridge.PARAMS]
    for p in bridge.PARAMS:
        assert values[p.name] == p.default and type(values[p.name]) is type(p.default), p.name
        assert bridge.check_param(p.name, values[p.name]) is None


def test_bridge_parameters_are_in_the_readme_and_the_help() -> None:
    from imu_planar_odom.params.bridge import bridge_help_table, PARAMS as BRIDGE
    readme = (YAML.parents[1] / 'README.md').read_text()
    table = bridge_help_table()
    for p in BRIDGE:
        assert f'| `{p.name}` |' in readme, p.name
        assert f'  {p.name} = ' in table, p.name


def test_bridge_declares_exactly_the_table(ros_context: object) -> None:
    from imu_planar_odom.ros.bridge_node import PhoneBridgeNode
    from imu_planar_odom.params.bridge import PARAMS as BRIDGE
    from rclpy.parameter import Parameter
    node = PhoneBridgeNode(context=ros_context, parameter_overrides=[Parameter('port', value=0)])
    try:
        declared = set(node._parameters) - {'use_sim_time', 'start_type_description_service'}
        assert declared == {p.name for p in BRIDGE}
        assert all(node.describe_parameter(p.name).read_only for p in BRIDGE)
    finally:
        node.destroy_node()
