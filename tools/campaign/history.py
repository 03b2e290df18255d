"""What one batch records per control tick: the truth the metrics need (a
:class:`tools.landing_metrics.LandingSeries`) and, on request, the series of a run's plots."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from companion import frames
from companion.control.law import Command, Reference
from tools.landing_metrics import LandingSeries

if TYPE_CHECKING:
    from sitl_bridge.world import DeckTruth, VehicleTruth

EXTRA_SERIES: tuple[str, ...] = (
    "h_m", "heave_m", "ref_h_m", "thrust_n", "e1_meas_m", "e2_meas_m_s", "x_m", "y_m", "vx_m_s", "vy_m_s", "yaw_rad",
)
"""The series kept with ``keep_series`` beyond the metrics' own."""


class TickHistory:
    """Preallocated (ticks, B) arrays, filled tick by tick by :meth:`record`."""

    def __init__(self, n_ticks: int, batch: int, keep_series: bool = False, ship: bool = False) -> None:
        b = int(batch)
        self.t = np.empty(n_ticks)
        self.phase = np.empty((n_ticks, b), dtype=np.int8)
        self.e1 = np.empty((n_ticks, b))
        self.e2 = np.empty((n_ticks, b))
        self.pitch = np.empty((n_ticks, b), dtype=np.float32)
        self.roll = np.empty((n_ticks, b), dtype=np.float32)
        self.lateral = np.empty((n_ticks, b), dtype=np.float32)
        self.saturated = np.empty((n_ticks, b), dtype=bool)
        self.extra: dict[str, np.ndarray] = {}
        self.ship: dict[str, np.ndarray] = {}
        if ship:  # the ship underway: the deck's tilt, the distance from the lateral reference
            for name in ("deck_roll_rad", "deck_pitch_rad", "target_m"):
                self.ship[name] = np.empty((n_ticks, b), dtype=np.float32)
            self.ship["over_pad"] = np.empty((n_ticks, b), dtype=bool)
        if keep_series:
            for name in EXTRA_SERIES:
                self.extra[name] = np.empty((n_ticks, b))

    def record(self, k: int, t: float, codes: np.ndarray, tr: VehicleTruth, dk: DeckTruth, ref: Reference,
               cmd: Command, pad_center_ne_m: np.ndarray) -> None:
        """Tick ``k`` at ``t``: the phases, the true heave error against the reference, the true
        attitude and distance from the pad's centre, the saturation flag (and the extra series)."""
        pad_c = pad_center_ne_m
        self.t[k] = t
        self.phase[k] = codes
        self.e1[k] = -tr.pos_ned_m[:, 2] - dk.heave_m - ref.height_m
        self.e2[k] = -tr.vel_ned_m_s[:, 2] - dk.heave_rate_m_s - ref.height_rate_m_s
        roll, pitch, yaw = frames.euler_from_quat(tr.q_ned_to_frd)
        self.pitch[k] = pitch
        self.roll[k] = roll
        self.lateral[k] = np.hypot(tr.pos_ned_m[:, 0] - pad_c[:, 0], tr.pos_ned_m[:, 1] - pad_c[:, 1])
        self.saturated[k] = np.asarray(cmd.thrust_saturated, dtype=bool)
        extra = self.extra
        if extra:
            extra["h_m"][k] = -tr.pos_ned_m[:, 2]
            extra["heave_m"][k] = dk.heave_m
            extra["ref_h_m"][k] = ref.height_m
            extra["thrust_n"][k] = cmd.thrust_n
            extra["e1_meas_m"][k] = cmd.e1_m
            extra["e2_meas_m_s"][k] = cmd.e2_m_s
            extra["x_m"][k] = tr.pos_ned_m[:, 0]
            extra["y_m"][k] = tr.pos_ned_m[:, 1]
            extra["vx_m_s"][k] = tr.vel_ned_m_s[:, 0]
            extra["vy_m_s"][k] = tr.vel_ned_m_s[:, 1]
            extra["yaw_rad"][k] = yaw

    def record_ship(self, k: int, tr: VehicleTruth, dk: DeckTruth, ref: Reference, pad_above_deck_m: float) -> None:
        """Tick ``k`` of a ship underway, after :meth:`record`: the true heave error against the
        pad (the world's ship "heave" is the pad's motion about its mean height, the controller's
        deck ``d_s`` the pad's height less the profile's ``pad_above_deck_m``), the deck's roll and
        pitch, the distance of the centre of mass from the lateral reference (the pad plus the
        reference's offset) and whether that offset is zero (over the pad)."""
        b = self.e1.shape[1]
        self.e1[k] = -tr.pos_ned_m[:, 2] - (-dk.pad_pos_ned_m[:, 2] - pad_above_deck_m) - ref.height_m
        self.e2[k] = -tr.vel_ned_m_s[:, 2] + dk.pad_vel_ned_m_s[:, 2] - ref.height_rate_m_s
        roll, pitch, _ = frames.euler_from_quat(np.asarray(dk.q_ned_to_deck))
        self.ship["deck_roll_rad"][k] = roll
        self.ship["deck_pitch_rad"][k] = pitch
        off = np.broadcast_to(np.asarray(ref.lateral_offset_ned_m, dtype=float), (b, 2))
        d = tr.pos_ned_m[:, 0:2] - dk.pad_pos_ned_m[:, 0:2] - off
        self.ship["target_m"][k] = np.hypot(d[:, 0], d[:, 1])
        self.ship["over_pad"][k] = ~np.any(np.abs(off) > 1e-9, axis=1)

    def ship_series(self, n: int) -> dict[str, np.ndarray]:
        """The first ``n`` ticks of :meth:`record_ship`'s series (float64; empty without ``ship``)."""
        return {name: (v[:n] if v.dtype == bool else v[:n].astype(float)) for name, v in self.ship.items()}

    def series(self, n: int) -> LandingSeries:
        """The first ``n`` ticks as the metrics' input (attitudes and distances back to float64)."""
        return LandingSeries(self.t[:n], self.phase[:n], self.e1[:n], self.e2[:n], self.pitch[:n].astype(float),
                             self.roll[:n].astype(float), self.lateral[:n].astype(float), self.saturated[:n])

    def extra_series(self, n: int) -> dict[str, np.ndarray]:
        """The first ``n`` ticks of the extra series (empty without ``keep_series``)."""
        return {name: v[:n] for name, v in self.extra.items()}
