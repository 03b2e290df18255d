"""Firmware parameters: :class:`ParamSpec` (one parameter) and :class:`ParamStore` (a persona's
table, in PARAM_VALUE.param_index order, with PX4's bytewise or ArduPilot's C-cast encoding of
integer parameters)."""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass

from sitl_bridge.personas.constants import MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True)
class ParamSpec:
    """One firmware parameter: name (<= 16 chars), default, MAV_PARAM_TYPE, range, meaning."""

    name: str
    default: float
    mav_type: int
    minimum: float = -math.inf
    maximum: float = math.inf
    doc: str = ""

    @property
    def is_integer(self) -> bool:
        return self.mav_type != MAV_PARAM_TYPE_REAL32


class ParamStore:
    """The persona's parameters, in a fixed order (PARAM_VALUE.param_index).

    ``bytewise`` selects PX4's encoding of integer parameters in the float field of
    PARAM_VALUE / PARAM_SET (the int32's bytes, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE);
    otherwise ArduPilot's C cast (the value as a float).
    """

    def __init__(self, specs: list[ParamSpec], bytewise: bool) -> None:
        self._specs = {s.name: s for s in specs}
        self._order = [s.name for s in specs]
        self._values = {s.name: float(s.default) for s in specs}
        self.bytewise = bytewise

    def __contains__(self, name: str) -> bool:
        return name in self._specs

    def __len__(self) -> int:
        return len(self._order)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def names(self) -> list[str]:
        return list(self._order)

    def index(self, name: str) -> int:
        return self._order.index(name)

    def name_at(self, index: int) -> str | None:
        return self._order[index] if 0 <= index < len(self._order) else None

    def spec(self, name: str) -> ParamSpec:
        return self._specs[name]

    def set(self, name: str, value: float) -> bool:
        """Set a value (rounded for an integer type); False if unknown, not finite or out of range."""
        spec = self._specs.get(name)
        if spec is None or not math.isfinite(value):
            return False
        if spec.is_integer:
            value = float(round(value))
        if not spec.minimum <= value <= spec.maximum:
            return False
        self._values[name] = float(value)
        return True

    def encode(self, name: str) -> tuple[float, int]:
        """(param_value field, param_type) for a PARAM_VALUE."""
        spec = self._specs[name]
        v = self._values[name]
        if spec.is_integer and self.bytewise:
            return struct.unpack("<f", struct.pack("<i", int(v)))[0], spec.mav_type
        return v, spec.mav_type

    def decode(self, name: str, wire_value: float) -> float:
        """The value a PARAM_SET's float field carries for this parameter."""
        spec = self._specs[name]
        if spec.is_integer and self.bytewise:
            return float(struct.unpack("<i", struct.pack("<f", wire_value))[0])
        return float(wire_value)

    def items(self) -> Iterator[tuple[str, float]]:
        for n in self._order:
            yield n, self._values[n]
