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

    def range_text(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        lo = "-inf" if self.low == -INF else f"{self.low:g}"
        hi = "inf" if self.high == INF else f"{self.high:g}"
        sizes = f", {' or '.join(map(str, self.sizes))} values" if self.sizes else ""
        return f"[{lo}, {hi}]{sizes}"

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
            elif not (isinstance(v, (int, float)) and self.low <= v <= self.high):   # NaN fails too
                raise self._refused(value)
        return value

    def _refused(self, value: Any) -> ValueError:
        return ValueError(f"parameter {self.name} = {value!r} is outside its range {self.range_text()}")


def parameter(default: Any, description: str, low: float = -INF, high: float = INF,
              choices: Sequence[str] = (), sizes: Sequence[int] = (), read_only: bool = True,
              factory: Any = None) -> Any:
    """A dataclass field with its ParameterSpec in the metadata; factory builds a mutable
    default (an array) from `default`."""
    spec = dict(default=default, description=description, low=low, high=high, choices=tuple(choices),
                sizes=tuple(sizes), read_only=read_only)
    if factory is not None:
        return dataclasses.field(default_factory=lambda: factory(default), metadata={"parameter": spec})
    return dataclasses.field(default=default, metadata={"parameter": spec})


def schema(cls: type) -> tuple[ParameterSpec, ...]:
    """The ParameterSpecs of a dataclass's fields declared with `parameter`, in field order."""
    return tuple(ParameterSpec(name=f.name, **f.metadata["parameter"]) for f in dataclasses.fields(cls)
                 if "parameter" in f.metadata)

