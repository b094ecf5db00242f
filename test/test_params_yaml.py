"""config/*.yaml and docs/parameters.md hold every declared parameter, with its default."""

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


#: The parameter reference: one table per node, each under a section named after the node.
DOCS = YAML.parents[1] / 'docs' / 'parameters.md'


def docs_section(node: str) -> str:
    """Return the text of the docs/parameters.md section of ``node`` (up to the next one)."""
    text = DOCS.read_text(encoding='utf-8')
    start = text.index(f'\n## `{node}`\n')
    end = text.find('\n## ', start + 1)
    return text[start:] if end < 0 else text[start:end]


def test_docs_document_every_parameter() -> None:
    table = docs_section('tracker')
    for p in PARAMS:
        assert f'| `{p.name}` |' in table, p.name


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


def test_bridge_parameters_are_in_the_docs_and_the_help() -> None:
    from imu_planar_odom.params.bridge import bridge_help_table, PARAMS as BRIDGE
    docs = docs_section('phone_bridge')
    table = bridge_help_table()
    for p in BRIDGE:
        assert f'| `{p.name}` |' in docs, p.name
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


def test_defaults_in_exponent_form_stay_floats_in_yaml() -> None:
    """A default such as 3e-05 (no point in the mantissa) is written so YAML reads a float."""
    from imu_planar_odom.params.tracker import _yaml_value
    for value in (3e-05, 1e16, -2e-300, 0.25, [1e-07, 2.0]):
        assert yaml.safe_load(_yaml_value(value)) == value
