import rclpy
import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter

from omni_common.params import ParameterError, ParamSpec, declare_parameters

SPECS = [
    ParamSpec('lens_height', 0.88, 'lens height above the floor (m)', 0.05, 5.0),
    ParamSpec('particles', 500, 'particles per filter', 10, 100000),
    ParamSpec('beacon_a.position', [0.0, 0.0, 2.43], 'beacon A map position (m)', -100.0, 100.0),
    ParamSpec('name', 'a', 'beacon name'),
]


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()


def make_node(context, overrides):
    return rclpy.create_node('param_test', context=context, parameter_overrides=overrides)


def test_defaults_descriptions_and_ranges(context):
    node = make_node(context, [])
    values = declare_parameters(node, SPECS)
    assert values.lens_height == 0.88 and values.beacon_a_position == [0.0, 0.0, 2.43]
    descriptor = node.describe_parameter('lens_height')
    assert 'lens height' in descriptor.description and descriptor.read_only
    assert descriptor.floating_point_range[0].to_value == 5.0
    assert node.describe_parameter('particles').integer_range[0].from_value == 10
    node.destroy_node()


def test_integer_given_for_float_is_accepted(context):
    node = make_node(context, [Parameter('lens_height', Parameter.Type.INTEGER, 1)])
    assert declare_parameters(node, SPECS).lens_height == 1.0
    node.destroy_node()


@pytest.mark.parametrize('override, message', [
    (Parameter('lens_height', Parameter.Type.DOUBLE, 9.0), "'lens_height'"),
    (Parameter('particles', Parameter.Type.INTEGER, 1), "'particles'"),
    (Parameter('beacon_a.position', Parameter.Type.DOUBLE_ARRAY, [0.0, 0.0, 1e6]),
     'above its maximum'),
    (Parameter('lens_height', Parameter.Type.STRING, 'high'), 'wrong type'),
    (Parameter('lens_height', Parameter.Type.DOUBLE, float('nan')), 'lens_height'),
])
def test_bad_values_are_refused_clearly(context, override, message):
    node = make_node(context, [override])
    with pytest.raises(ParameterError, match=message):
        declare_parameters(node, SPECS)
    node.destroy_node()
