"""A node's parameters declared from its schema (dmp_hfpc.parameters.ParameterSpec), each with
a ParameterDescriptor: its description, its range (FloatingPointRange / IntegerRange,
which rclpy enforces at declaration and on every later set), the constraints rclpy
cannot enforce (an array's lengths and element range, a string's choices) as text, and
read_only where a change at runtime is not honoured.  A value outside its range stops
the node at start with a ValueError naming the parameter, the value and the range."""
from __future__ import annotations

import math
from typing import Any, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

from dmp_hfpc.parameters import ParameterSpec

_INT64 = (-(2 ** 63), 2 ** 63 - 1)


def descriptor(p: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of one schema entry."""
    d = ParameterDescriptor(name=p.name, description=p.description, read_only=p.read_only)
    default = p.default
    bounded = p.low != -math.inf or p.high != math.inf
    if isinstance(default, float) and bounded:
        d.floating_point_range = [FloatingPointRange(from_value=float(p.low), to_value=float(p.high), step=0.0)]
    elif isinstance(default, int) and not isinstance(default, bool) and bounded:
        lo = _INT64[0] if p.low == -math.inf else int(math.ceil(p.low))
        hi = _INT64[1] if p.high == math.inf else int(math.floor(p.high))
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    if p.choices or p.sizes or p.open_low or (isinstance(default, (list, tuple)) and bounded):
        d.additional_constraints = p.range_text()
    return d


def _default(p: ParameterSpec) -> Any:
    """The default as rclpy declares it; an empty array needs its type."""
    if isinstance(p.default, (list, tuple)):
        if not p.default:
            raise ValueError(f"parameter {p.name}: an empty default array has no type")
        return list(p.default)
    return p.default


def declare_parameters(node, schema: Sequence[ParameterSpec]) -> dict[str, Any]:
    """Declare every parameter of the schema on the node; name -> value (arrays as lists).
    ValueError: a value outside its range, naming the parameter, the value and the range."""
    values = {}
    for p in schema:
        try:
            value = node.declare_parameter(p.name, _default(p), descriptor(p)).value
        except InvalidParameterValueException as exc:
            raise ValueError(f"parameter {p.name} refused ({exc}); its range is {p.range_text()}") from None
        except InvalidParameterTypeException as exc:
            raise ValueError(f"parameter {p.name} refused: {exc} (its default is {p.default!r})") from None
        if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
            value = list(value)
        values[p.name] = p.check(value)
    return values
