"""Parameters declared once: each one's type, default, description and range.

A core dataclass declares its fields with `parameter(...)`; `schema(cls)` reads them
back as `ParameterSpec`s, which the ROS nodes turn into ParameterDescriptors
(dmp_hfpc_ros.parameters) and the experiments read through the same dataclasses.
A node's own parameters are `ParameterSpec`s in its schema, next to the dataclasses'.
`ParameterSpec.check` refuses a value outside its range, naming the parameter, the
value and the range.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Sequence

INF = math.inf


@dataclass(frozen=True)
class ParameterSpec:
    name: str
    default: Any                          # bool, int, float, str, or a list of float/int/str
    description: str
    low: float = -INF                     # inclusive bounds of a number or of each array element
    high: float = INF
    choices: tuple[str, ...] = ()         # a string's (or each string element's) allowed values
    sizes: tuple[int, ...] = ()           # an array's allowed lengths; () any
    read_only: bool = True                # a change at runtime is not honoured
    open_low: bool = False                # low itself is outside the range (a positive value)

    def range_text(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        lo = "-inf" if self.low == -INF else f"{self.low:g}"
        hi = "inf" if self.high == INF else f"{self.high:g}"
        sizes = f", {' or '.join(map(str, self.sizes))} values" if self.sizes else ""
        return f"{'(' if self.open_low else '['}{lo}, {hi}]{sizes}"

    def _in_range(self, v: float) -> bool:
        """A finite number within the bounds (NaN and inf fail)."""
        return math.isfinite(v) and (self.low < v if self.open_low else self.low <= v) and v <= self.high

    def check(self, value: Any) -> Any:
        """value, or a ValueError naming the parameter, the value and the range."""
        items = list(value) if isinstance(value, (list, tuple)) else [value]
        if isinstance(value, (list, tuple)) and self.sizes and len(items) not in self.sizes:
            raise self._refused(value)
        for v in items:
            if isinstance(v, bool) or v is None:
                continue
            if isinstance(v, str):
                if self.choices and v not in self.choices:
                    raise self._refused(value)
            elif not (isinstance(v, (int, float)) and self._in_range(v)):
                raise self._refused(value)
        return value

    def _refused(self, value: Any) -> ValueError:
        return ValueError(f"parameter {self.name} = {value!r} is outside its range {self.range_text()}")


def parameter(default: Any, description: str, low: float = -INF, high: float = INF,
              choices: Sequence[str] = (), sizes: Sequence[int] = (), read_only: bool = True,
              factory: Any = None, open_low: bool = False) -> Any:
    """A dataclass field with its ParameterSpec in the metadata; factory builds a mutable
    default (an array) from `default`."""
    spec = dict(default=default, description=description, low=low, high=high, choices=tuple(choices),
                sizes=tuple(sizes), read_only=read_only, open_low=open_low)
    if factory is not None:
        return dataclasses.field(default_factory=lambda: factory(default), metadata={"parameter": spec})
    return dataclasses.field(default=default, metadata={"parameter": spec})


def schema(cls: type) -> tuple[ParameterSpec, ...]:
    """The ParameterSpecs of a dataclass's fields declared with `parameter`, in field order."""
    return tuple(ParameterSpec(name=f.name, **f.metadata["parameter"]) for f in dataclasses.fields(cls)
                 if "parameter" in f.metadata)


def check_fields(obj: Any) -> None:
    """Check each field of a dataclass instance declared with `parameter` against its
    spec (arrays element by element): a ValueError naming the first one out of range."""
    for spec in schema(type(obj)):
        value = getattr(obj, spec.name)
        spec.check(value.tolist() if hasattr(value, "tolist") else value)

