"""The persona's thrust mapping, on a batch: SET_ATTITUDE_TARGET -> the world's inner setpoint.

Every control tick the companion's command goes through :class:`PersonaThrust`: the firmware's own
``demand_from_setpoint`` of :mod:`sitl_bridge.personas`, probed once and applied to the batch as
the affine map it is, with ArduPilot's GUID_OPTIONS bit set as the companion sets it.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, Protocol, cast

import numpy as np

from companion import frames
from companion.autopilot import AutopilotKind, profile_for
from companion.control.law import Command
from companion.control.thrust import ThrustMapping, check_hover
from companion.params import VehicleParams
from tools.campaign.spec import PERSONAS, CampaignError

if TYPE_CHECKING:
    from sitl_bridge.flight_control import InnerSetpoint
    from sitl_bridge.personas import AttitudeSetpoint, Demand, VehicleView


class _SetpointMapper(Protocol):
    """What the probes need of a persona (both :class:`sitl_bridge.personas.Persona` subclasses)."""

    def demand_from_setpoint(self, sp: AttitudeSetpoint, view: VehicleView) -> Demand: ...


class PersonaThrust:
    """SET_ATTITUDE_TARGET -> the world's :class:`InnerSetpoint`, as the persona maps it.

    The persona's own :meth:`demand_from_setpoint` is evaluated on probe setpoints (thrust 0,
    0.25, 0.5, 1, out-of-range values, body rates (1, 2, 3)) after the companion's required
    parameter bits are set (ArduPilot: GUID_OPTIONS |= 8). The mapping it implements is
    ``thrust_n = T_0 + (T_1 - T_0) clip(thrust, 0, 1)``, the angle-boost flag, and a per-axis mask
    on the body-rate feed-forward; the probes verify that form (else :class:`CampaignError`) and
    the batch then uses it without a Python loop. ``hover`` is the persona's hover parameter
    (MPC_THR_HOVER / MOT_THST_HOVER), the value the companion reads over the parameter protocol.
    """

    def __init__(self, kind: str, vehicle: VehicleParams, sysid: int = 1, hover_thrust_error: float = 0.0) -> None:
        from sitl_bridge.personas import AttitudeSetpoint, DemandKind, VehicleView, make_persona

        try:
            self.kind = AutopilotKind(kind)
        except ValueError:
            raise CampaignError(f"persona {kind!r}: expected one of {', '.join(PERSONAS)}") from None
        self.profile = ap = profile_for(self.kind)
        self.persona = persona = make_persona(kind, vehicle, sysid)
        for name, bits in ap.required_param_bits:
            persona.params.set(name, float(int(persona.params[name]) | bits))
        self.hover_true = float(persona.params[ap.hover_param])
        if hover_thrust_error != 0.0:  # the parameter differs from the true hover thrust (a real aircraft)
            want = self.hover_true * (1.0 + float(hover_thrust_error))
            if not persona.params.set(ap.hover_param, want):
                raise CampaignError(f"--hover-thrust-error {hover_thrust_error!r}: {ap.hover_param} = {want:.3f} is "
                                    f"outside the firmware's range")
        self.hover = check_hover(float(persona.params[ap.hover_param]), ap.hover_param)
        self.hover_param = ap.hover_param
        self.type_mask = ap.type_mask
        mapper = cast(_SetpointMapper, persona)

        view_kw: dict[str, Any] = {}
        for f in dataclasses.fields(VehicleView):  # a vehicle at rest, level (the mapping ignores the view)
            view_kw[f.name] = (np.array([1.0, 0.0, 0.0, 0.0]) if f.name.startswith("q") else
                               0.5 if f.name == "thrust_norm" else np.zeros(3))
        view = VehicleView(**view_kw)

        def probe(thrust: float, rates: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Demand:
            sp = AttitudeSetpoint(0, sysid, 1, ap.type_mask, (1.0, 0.0, 0.0, 0.0), *rates, thrust)
            d = mapper.demand_from_setpoint(sp, view)
            if d.kind is not DemandKind.ATTITUDE_THRUST:
                raise CampaignError(f"persona {kind}: thrust setpoints give {d.kind.value} demands, expected "
                                    f"attitude + thrust (are the companion's parameter bits set?)")
            return d

        d0, d1 = probe(0.0), probe(1.0)
        self.thrust0_n = float(d0.thrust_n)
        self.thrust_span_n = float(d1.thrust_n) - self.thrust0_n
        self.angle_boost = bool(d1.angle_boost)
        for x in (-0.5, 0.25, 0.5, 1.5):
            want = self.thrust0_n + self.thrust_span_n * min(max(x, 0.0), 1.0)
            got = float(probe(x).thrust_n)
            if abs(got - want) > 1e-9 * max(1.0, abs(want)) or bool(probe(x).angle_boost) != self.angle_boost:
                raise CampaignError(f"persona {kind}: thrust {x} maps to {got} N, not the affine {want} N")
        r = np.asarray(probe(0.5, (1.0, 2.0, 3.0)).body_rate_ff_frd_rad_s, dtype=float) / np.array([1.0, 2.0, 3.0])
        if not np.all(np.isin(np.round(r, 12), (0.0, 1.0))):
            raise CampaignError(f"persona {kind}: body rates map by {r.tolist()}, expected a 0/1 mask")
        self.rate_mask = r

    def thrust_mapping(self, mass_kg: float) -> ThrustMapping:
        """The companion's :class:`ThrustMapping` for this persona (hover read from its parameter)."""
        return ThrustMapping(self.kind, self.hover, float(mass_kg), hover_source=self.hover_param)

    def inner_setpoint(self, cmd: Command, armed: np.ndarray) -> InnerSetpoint:
        """The batch's inner setpoint for the companion's command (disarmed: level, thrust 0)."""
        from sitl_bridge.flight_control import InnerSetpoint

        q = np.asarray(cmd.q_ned_to_frd, dtype=float)
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
        rates = np.asarray(cmd.body_rates_frd_rad_s, dtype=float) * self.rate_mask
        thrust = np.clip(np.asarray(cmd.thrust, dtype=float), 0.0, 1.0)
        thrust_n = np.maximum(self.thrust0_n + self.thrust_span_n * thrust, 0.0)
        if not armed.all():
            yaw = frames.yaw_of(q)
            level = frames.quat_from_euler(np.zeros_like(yaw), np.zeros_like(yaw), yaw)
            q = np.where(armed[:, None], q, level)
            rates = np.where(armed[:, None], rates, 0.0)
            thrust_n = np.where(armed, thrust_n, 0.0)
        b = q.shape[0]
        return InnerSetpoint(np.ascontiguousarray(q), np.ascontiguousarray(rates), np.ascontiguousarray(thrust_n),
                             np.full(b, self.angle_boost))
