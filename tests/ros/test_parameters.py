"""Parameters declared from a schema (dmp_hfpc_ros.parameters) on a real rclpy node, no
process: the descriptors carry the description, the range and read_only; a value
outside its range, a bad choice or a wrong length is refused, naming all three."""
from __future__ import annotations

import math

import pytest

rclpy = pytest.importorskip("rclpy")

from dmp_hfpc.parameters import ParameterSpec  # noqa: E402

SCHEMA = (
    ParameterSpec("gain", 2.0, "a gain", 0.0, 10.0),
    ParameterSpec("count", 5, "a count", 1, 100),
    ParameterSpec("mode", "a", "a choice", choices=("a", "b")),
    ParameterSpec("vector", [0.0] * 3, "a vector", -1.0, 1.0, sizes=(3,)),
    ParameterSpec("open", 1.0, "bounded below only", 0.0),
    ParameterSpec("free", "x", "any string"),
)


@pytest.fixture(scope="module")
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


def _node(context, **overrides):
    from rclpy.node import Node
    from rclpy.parameter import Parameter as RosParameter
    return Node("schema_test", context=context,
                parameter_overrides=[RosParameter(k, value=v) for k, v in overrides.items()])


def test_the_schema_is_declared_with_descriptors_and_the_defaults(context):
    from dmp_hfpc_ros.parameters import declare_parameters
    node = _node(context)
    try:
        values = declare_parameters(node, SCHEMA)
        assert values == {"gain": 2.0, "count": 5, "mode": "a", "vector": [0.0] * 3, "open": 1.0, "free": "x"}
        gain, count, mode, vector, open_, free = node.describe_parameters([p.name for p in SCHEMA])
        assert gain.description == "a gain" and gain.read_only
        assert (gain.floating_point_range[0].from_value, gain.floating_point_range[0].to_value) == (0.0, 10.0)
        assert (count.integer_range[0].from_value, count.integer_range[0].to_value) == (1, 100)
        assert mode.additional_constraints == "one of a, b"
        assert vector.additional_constraints == "[-1, 1], 3 values"
        assert open_.floating_point_range[0].from_value == 0.0 and math.isinf(open_.floating_point_range[0].to_value)
        assert not free.floating_point_range and not free.additional_constraints
        # read_only: a change at runtime is refused, not silently ignored
        from rclpy.parameter import Parameter as RosParameter
        assert not node.set_parameters([RosParameter("gain", value=3.0)])[0].successful
    finally:
        node.destroy_node()


@pytest.mark.parametrize("name, value, shown", [
    ("gain", 10.5, "Min: 0.0, Max: 10.0, value: 10.5"), ("gain", -1.0, "value: -1.0"), ("count", 0, "0"),
    ("mode", "c", "'c'"), ("vector", [0.0, 0.0], "[0.0, 0.0]"), ("vector", [0.0, 2.0, 0.0], "2.0"),
    ("open", -0.5, "-0.5")])
def test_a_value_outside_its_range_is_refused_naming_the_parameter_the_value_and_the_range(
        context, name, value, shown):
    from dmp_hfpc_ros.parameters import declare_parameters
    node = _node(context, **{name: value})
    try:
        with pytest.raises(ValueError) as refused:
            declare_parameters(node, SCHEMA)
        text = str(refused.value)
        spec = next(p for p in SCHEMA if p.name == name)
        assert f"parameter {name}" in text and shown in text and spec.range_text() in text, text
    finally:
        node.destroy_node()


def test_the_edges_of_a_range_are_inside_it(context):
    from dmp_hfpc_ros.parameters import declare_parameters
    node = _node(context, gain=10.0, count=1, vector=[-1.0, 1.0, 0.0])
    try:
        values = declare_parameters(node, SCHEMA)
        assert (values["gain"], values["count"], values["vector"]) == (10.0, 1, [-1.0, 1.0, 0.0])
    finally:
        node.destroy_node()


def test_a_value_of_another_type_is_refused_by_name(context):
    from dmp_hfpc_ros.parameters import declare_parameters
    node = _node(context, gain="fast")
    try:
        with pytest.raises(ValueError, match="parameter gain refused.*its default is 2.0"):
            declare_parameters(node, SCHEMA)
    finally:
        node.destroy_node()
