"""Parameter dataclasses: frozen, a unit on every field, loaded from YAML and validated on load.

A field declares its unit and range through :func:`param`::

    @dataclass(frozen=True)
    class Vehicle:
        mass_kg: float = param("kg", gt=0.0)

:func:`load_params` reads a YAML mapping into such a class and raises
:class:`companion.errors.ConfigError` with one line naming the file, the key and what was
expected (with its unit) for a missing key, an unknown key, a wrong type, a value out of range
or malformed YAML. Each parameter is read in one place: the dataclass.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar, cast

import yaml

from companion.errors import ConfigError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")

_MISSING = dataclasses.MISSING


def param(
    unit: str,
    *,
    default: Any = _MISSING,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: tuple[Any, ...] | None = None,
    length: int | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field with its unit (``"-"`` for dimensionless) and its valid range."""
    meta = {"unit": unit, "gt": gt, "ge": ge, "lt": lt, "le": le, "choices": choices,
            "length": length, "doc": doc}
    if default is _MISSING:
        return field(metadata=meta)
    if isinstance(default, (list, dict)):
        raise TypeError("use a tuple for a sequence default")
    return field(default=default, metadata=meta)


def describe(f: dataclasses.Field[Any], tp: Any = None) -> str:
    """Human text of what a field expects, e.g. ``a number > 0 (kg)``."""
    m = f.metadata
    base = _type_name(tp if tp is not None else f.type)
    parts = []
    for key, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if m.get(key) is not None:
            parts.append(f"{sym} {m[key]:g}")
    text = base + (" " + " and ".join(parts) if parts else "")
    if m.get("choices"):
        text = "one of " + ", ".join(repr(c) for c in m["choices"])
    if m.get("length"):
        text = f"a list of {m['length']} numbers" + (" " + " and ".join(parts) if parts else "")
    unit = m.get("unit", "-")
    return text + (f" ({unit})" if unit and unit != "-" else "")


def _type_name(tp: Any) -> str:
    tp = _resolve(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    return "a value"


def _resolve(tp: Any) -> Any:
    if isinstance(tp, str):
        return {"float": float, "int": int, "bool": bool, "str": str}.get(tp.split("|")[0].strip(), tp)
    return tp


def _convert(value: Any, f: dataclasses.Field[Any], tp: Any, where: str) -> Any:
    m = f.metadata
    hints_type = _resolve(tp)
    expected = describe(f, tp)

    def fail(reason: str = "") -> ConfigError:
        got = f"got {value!r}" if not isinstance(value, (dict, list)) or len(repr(value)) < 60 else "got a " + type(value).__name__
        return ConfigError(f"{where}: expected {expected}, {got}{reason}")

    if m.get("length"):
        if not isinstance(value, (list, tuple)) or len(value) != m["length"]:
            raise fail()
        items = tuple(_number(v, fail) for v in value)
        for v in items:
            _check_range(v, m, fail)
        return items
    if m.get("choices"):
        if value not in m["choices"]:
            raise fail()
        return value
    if hints_type is bool:
        if not isinstance(value, bool):
            raise fail()
        return value
    if hints_type is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail()
        _check_range(value, m, fail)
        return value
    if hints_type is float:
        v = _number(value, fail)
        _check_range(v, m, fail)
        return v
    if hints_type is str:
        if not isinstance(value, str):
            raise fail()
        return value
    return value


def _number(value: Any, fail: Callable[..., ConfigError]) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise fail()
    v = float(value)
    if not math.isfinite(v):
        raise fail(" (not finite)")
    return v


def _check_range(v: float, m: Mapping[str, Any], fail: Callable[..., ConfigError]) -> None:
    if m.get("gt") is not None and not v > m["gt"]:
        raise fail()
    if m.get("ge") is not None and not v >= m["ge"]:
        raise fail()
    if m.get("lt") is not None and not v < m["lt"]:
        raise fail()
    if m.get("le") is not None and not v <= m["le"]:
        raise fail()


def from_mapping(cls: type[T], data: Any, source: str = "<mapping>", prefix: str = "") -> T:
    """Build and validate ``cls`` from a mapping (nested dataclasses allowed)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: expected a mapping of {cls.__name__} parameters"
                          f"{' under ' + prefix.rstrip('.') if prefix else ''}, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(map(str, data)) - set(fields))
    if unknown:
        raise ConfigError(f"{source}: unknown key {prefix}{unknown[0]!r} "
                          f"(expected one of: {', '.join(fields)})")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        where = f"{source}: key {prefix}{name}"
        if name not in data:
            if f.default is _MISSING and f.default_factory is _MISSING:
                raise ConfigError(f"{where} is missing (expected {describe(f, hints[name])})")
            continue
        tp = hints[name]
        if dataclasses.is_dataclass(tp):
            kwargs[name] = from_mapping(cast("type[DataclassInstance]", tp), data[name], source, prefix=f"{prefix}{name}.")
        else:
            kwargs[name] = _convert(data[name], f, tp, where)
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if callable(check):
        problem = check()
        if problem:
            raise ConfigError(f"{source}: {problem}")
    return obj


def read_yaml(path: str | Path) -> Any:
    """Read a YAML file; one-line :class:`ConfigError` if it cannot be read or parsed."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: file not found (expected a YAML parameter file)") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise ConfigError(f"{p}: malformed YAML{at}: {problem} (expected a YAML mapping)") from None


def load_params(path: str | Path, cls: type[T]) -> T:
    """Load and validate a parameter file into the frozen dataclass ``cls``."""
    return from_mapping(cls, read_yaml(path), source=str(path))


def to_mapping(obj: Any) -> dict[str, Any]:
    """The inverse of :func:`from_mapping` (tuples become lists), for writing YAML."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            v = to_mapping(v)
        elif isinstance(v, tuple):
            v = list(v)
        out[f.name] = v
    return out


DATA_DIR = Path(__file__).resolve().parent / "data"
"""Parameter files shipped with the runtime (vehicle, landing profile)."""


@dataclass(frozen=True)
class VehicleParams:
    """The quadrotor of the paper's Table I, with the values the table leaves out.

    See ``companion/data/vehicle_table1.yaml`` for the chosen values and their reasons.
    """

    mass_kg: float = param("kg", gt=0.0, doc="Table I: m")
    arm_length_m: float = param("m", gt=0.0, doc="Table I: l, rotor to centre")
    inertia_kg_m2: tuple[float, float, float] = param("kg m^2", gt=0.0, length=3,
                                                      doc="Table I: Jxx, Jyy, Jzz (body FRD)")
    lift_factor_n_s2: float = param("N s^2", gt=0.0, doc="Table I: k_l, rotor thrust k_l w^2")
    drag_factor_n_m_s2: float = param("N m s^2", gt=0.0, doc="Table I: k_d, rotor torque k_d w^2")
    rotor_configuration: str = param("-", choices=("x", "plus"))
    thrust_to_weight: float = param("-", gt=1.0, doc="maximum total thrust over m g")
    rotor_speed_min_rad_s: float = param("rad/s", ge=0.0, doc="idle rotor speed when armed")
    motor_time_constant_s: float = param("s", gt=0.0, doc="first-order rotor-speed lag")
    landing_gear_height_m: float = param("m", gt=0.0, doc="centre of mass above the gear's feet")
    k_w_n_s_m: float = param("N s/m", ge=0.0, doc="eq. 34 aerodynamic coefficient K_w")
    max_tilt_deg: float = param("deg", gt=0.0, lt=90.0, doc="tilt limit of the controllers")

    @property
    def weight_n(self) -> float:
        from companion.constants import GRAVITY_M_S2

        return self.mass_kg * GRAVITY_M_S2

    @property
    def max_thrust_n(self) -> float:
        """Total thrust at the top rotor speed."""
        return self.thrust_to_weight * self.weight_n

    @property
    def rotor_speed_max_rad_s(self) -> float:
        """Top rotor speed from the thrust-to-weight ratio: T_max / 4 = k_l w_max^2."""
        return math.sqrt(self.max_thrust_n / (4.0 * self.lift_factor_n_s2))

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        return math.sqrt(self.weight_n / (4.0 * self.lift_factor_n_s2))

    @property
    def hover_thrust_norm(self) -> float:
        """Normalized thrust that hovers, for a thrust linear in the command: 1 / (T/W)."""
        return 1.0 / self.thrust_to_weight

    def validate(self) -> str | None:
        if self.rotor_speed_min_rad_s >= self.hover_rotor_speed_rad_s:
            return (f"key rotor_speed_min_rad_s: expected a number below the hover rotor speed "
                    f"{self.hover_rotor_speed_rad_s:.1f} (rad/s), got {self.rotor_speed_min_rad_s!r}")
        return None


def load_vehicle(path: str | Path | None = None) -> VehicleParams:
    """Load a vehicle file (default: the paper's Table I vehicle shipped in ``data/``)."""
    return load_params(path or DATA_DIR / "vehicle_table1.yaml", VehicleParams)
