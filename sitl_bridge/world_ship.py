"""The world's ship underway (a preset with a hull): the pad's pose over a chunk, its truth now.

Built by :class:`sitl_bridge.world.World` when ``WorldConfig.ship`` is not ``"paper"`` (the
paper's heave-only deck keeps its own code path, unchanged). The six wave motions
(:class:`sitl_bridge.ship_motion.ShipWaves`, from the deck's own seeded waves) are evaluated
exactly on the knots of a :class:`sitl_bridge.world_forcing.ForcingSeries` and interpolated
between them by the same quintic Hermite polynomial as the heave; the mean track is exact at every
physics step; :func:`sitl_bridge.ship_pad.pad_pose` makes the pad's pose and motion of them, and
:class:`sitl_bridge.ship_pad.ShipContact` the gear's contact with the tilted, moving pad.

The deck "heave" a world reports in ship mode is the pad's own vertical motion (its height above
its mean ``pad_height_m``, rate and acceleration, with the pitch and roll through the lever arm);
the sea surface is the wave elevation at the ship's centre of motion.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sitl_bridge.deck import DeckHeave
from sitl_bridge.ship import ShipPreset, ShipTrack, ship_preset
from sitl_bridge.ship_contact_pose import PoseBuffers, contact_pose
from sitl_bridge.ship_gear import OneContact, build_one_contact
from sitl_bridge.ship_motion import N_CHANNELS, ShipWaves
from sitl_bridge.ship_pad import PadPose, ShipContact, pad_pose, pad_pose_one
from sitl_bridge.ship_rao import load_rao_table, rao_table_path
from sitl_bridge.wind import Wind
from sitl_bridge.world_config import WorldConfig
from sitl_bridge.world_forcing import ForcingSeries

__all__ = ["ShipChunk", "WorldShip"]

Array = NDArray[np.float64]


class ShipChunk:
    """A chunk of physics steps k0..k0 + n: the pad at its last step, evaluated when first asked
    (:attr:`pose` K = 1; pad z (B,), velocity (B, 3), heave, rate, acceleration (B,) of the
    pad), the sea surface z there (B,) and a lower bound of the pad's highest z over the chunk
    (B,) for the contact's ``may_touch`` (both from the motions alone, without the pose)."""

    def __init__(self, ship: WorldShip, t_end_s: float, row: tuple[Array, Array, Array],
                 top_z_min: Array, sea_z: Array) -> None:
        self._ship = ship
        self._t = t_end_s
        self._row = row
        self.top_z_min = top_z_min
        self.sea_z = sea_z
        self._pose: PadPose | None = None

    @property
    def pose(self) -> PadPose:
        if self._pose is None:
            self._pose = self._ship.pose_at(self._t, self._row)
        return self._pose

    @property
    def pad_z(self) -> Array:
        out: Array = self.pose.pos_ned_m[0, 2]
        return out

    @property
    def pad_v(self) -> Array:
        out: Array = self.pose.vel_ned_m_s[0].T.copy()
        return out

    @property
    def heave(self) -> Array:
        out: Array = -self.pose.pos_ned_m[0, 2] - self._ship.preset.pad_height_m
        return out

    @property
    def rate(self) -> Array:
        out: Array = -self.pose.vel_ned_m_s[0, 2]
        return out

    @property
    def accel(self) -> Array:
        out: Array = -self.pose.accel_ned_m_s2[0, 2]
        return out


TOP_ACCEL_BOUND_M_S2 = 20.0
"""A bound of the pad's vertical acceleration (m/s^2) for the chunk's top-z bound (the presets'
pads stay under 5 m/s^2 in sea state 7; the bound only decides when the contact is evaluated)."""


class WorldShip:
    """The ship of a world (module docstring)."""

    def __init__(self, cfg: WorldConfig, deck: DeckHeave, wind: Wind, batch: int,
                 contact_params: object) -> None:
        self.preset: ShipPreset = ship_preset(cfg.ship)
        assert self.preset.rao_table is not None
        self.table = load_rao_table(rao_table_path(self.preset.rao_table), self.preset.name)
        self.track = ShipTrack.make(cfg.ship_speed_kn, cfg.ship_course_deg, cfg.ship_turn_rate_deg_s,
                                    cfg.pad_center_ne_m, self.preset)
        self.z_g_m = float(self.table.meta.get("z_g_m", 0.0))
        p = self.preset
        self.lever_frd_m = np.array([p.pad_lever_x_m, p.pad_lever_y_m, -(p.pad_height_m - self.z_g_m)])
        wave_to = math.radians(cfg.wave_from_deg) + math.pi
        self.waves = ShipWaves(deck.omega_rad_s, deck.amplitude_m, deck.phase_rad, self.table,
                               self.track, wave_to, batch)
        self.batch = batch
        self.dt_s = cfg.dt_s
        self.radius_m = cfg.pad_radius_m
        self._series = ForcingSeries(self.waves, wind, N_CHANNELS * batch, cfg.dt_s,
                                     cfg.physics_rate_hz, cfg.vehicle.k_w_n_s_m)
        # the gear's stick-slip friction on the ship (sitl_bridge.ship_gear): a vehicle at rest on
        # the deck stays put under side forces below mu_s N
        self.contact = ShipContact(cfg.vehicle, contact_params, batch, stick_dt_s=cfg.dt_s)  # type: ignore[arg-type]
        self._lever_t = (float(self.lever_frd_m[0]), float(self.lever_frd_m[1]), float(self.lever_frd_m[2]))
        self._one: OneContact | None = None
        if batch == 1:  # one vehicle: the pad's frame, the transform and the gear in one function
            self._one = build_one_contact(cfg.vehicle, contact_params, self.contact.gear.feet_frd_m,  # type: ignore[arg-type]
                                          self.track, self._lever_t, self.z_g_m, cfg.dt_s)
        self._pending: tuple[float, int, tuple[Array, Array, Array]] | None = None
        # the contact's pose of a chunk, remade into the same arrays at each activate (the contact
        # reads only the pose of the chunk it runs)
        self._pose_buffers = PoseBuffers()
        self._prev: tuple[Array, Array] | None = None  # (top z, |pad vz| + r |w|) at the last end
        self._prev_one: tuple[float, float] | None = None  # the same for one ship, floats

    def _pose(self, t: Array, val: Array, der: Array, dd: Array, accelerations: bool = True) -> PadPose:
        shape = (t.size, N_CHANNELS, self.batch)
        return pad_pose(self.track, t, (val.reshape(shape), der.reshape(shape), dd.reshape(shape)),
                        self.lever_frd_m, self.z_g_m, accelerations)

    def pose_at(self, t_s: float, row: tuple[Array, Array, Array]) -> PadPose:
        """The pad's pose (K = 1) at ``t_s`` from the motions' row there (values, rates, accelerations)."""
        val, der, dd = row
        if self.batch == 1:  # plain floats for one ship (the same formulas)
            return pad_pose_one(self.track, t_s, val[0].tolist(), der[0].tolist(), dd[0].tolist(),
                                self._lever_t, self.z_g_m)
        return self._pose(np.array([t_s]), val, der, dd)

    def _top(self, row: tuple[Array, Array, Array]) -> tuple[Array, Array]:
        """The pad disc's highest z (B,) and a bound of its vertical speed (B,) from the heave,
        roll and pitch alone (the third row of the rotation: what the height depends on)."""
        if self.batch == 1:  # plain floats for one ship (the same formulas)
            return self._top_one(row)
        val, der, _ = (r.reshape(N_CHANNELS, self.batch) for r in row)
        hv, ph, th = val[2], val[3], val[4]
        hvd, phd, thd = der[2], der[3], der[4]
        lx, ly, lz = (float(v) for v in self.lever_frd_m)
        cf, sf, ct, st = np.cos(ph), np.sin(ph), np.cos(th), np.sin(th)
        r20, r21, r22 = -st, ct * sf, ct * cf
        z = -self.z_g_m - hv + r20 * lx + r21 * ly + r22 * lz
        vz = -hvd - ct * thd * lx + (ct * cf * phd - st * sf * thd) * ly - (st * cf * thd + ct * sf * phd) * lz
        speed = np.abs(vz) + self.radius_m * (np.abs(phd) + np.abs(thd))
        return z - self.radius_m * np.sqrt(r20 * r20 + r21 * r21), speed

    def _top_one(self, row: tuple[Array, Array, Array]) -> tuple[Array, Array]:
        z, speed = self._top_floats(row)
        return np.array([z]), np.array([speed])

    def _top_floats(self, row: tuple[Array, Array, Array]) -> tuple[float, float]:
        v, d = row[0][0].tolist(), row[1][0].tolist()
        hv, ph, th, hvd, phd, thd = v[2], v[3], v[4], d[2], d[3], d[4]
        lx, ly, lz = self._lever_t
        cf, sf, ct, st = math.cos(ph), math.sin(ph), math.cos(th), math.sin(th)
        r20, r21, r22 = -st, ct * sf, ct * cf
        z = -self.z_g_m - hv + r20 * lx + r21 * ly + r22 * lz
        vz = -hvd - ct * thd * lx + (ct * cf * phd - st * sf * thd) * ly - (st * cf * thd + ct * sf * phd) * lz
        speed = abs(vz) + self.radius_m * (abs(phd) + abs(thd))
        return z - self.radius_m * math.sqrt(r20 * r20 + r21 * r21), speed

    def chunk(self, k0: int, t0: float, n: int) -> ShipChunk:
        """The pad at the chunk's last step k0 + n (t0 = k0 dt, evaluated when asked) and its
        top-z bound over the chunk; :meth:`activate` then hands the contact the pose at every step."""
        t_end = t0 + n * self.dt_s
        series = self._series.deck_series(k0, t0, n)  # (n + 1, 7 B): kept for activate
        row = (series[0][n:], series[1][n:], series[2][n:])
        self._pending = (t0, n, series)
        big_t = n * self.dt_s
        if self.batch == 1:  # plain floats for one ship (the same formulas)
            return self._chunk_one(t_end, row, big_t)
        top, speed = self._top(row)
        if self._prev is None:
            self._prev = (top, speed)
        top_prev, speed_prev = self._prev
        margin = np.maximum(speed, speed_prev) * big_t + 0.5 * TOP_ACCEL_BOUND_M_S2 * big_t**2 + 0.01
        self._prev = (top, speed)
        sea_z = -row[0][0, (N_CHANNELS - 1) * self.batch:]
        return ShipChunk(self, t_end, row, np.minimum(top, top_prev) - margin, sea_z)

    def _chunk_one(self, t_end: float, row: tuple[Array, Array, Array], big_t: float) -> ShipChunk:
        """:meth:`chunk`'s bound for one ship on floats (the same operations)."""
        top, speed = self._top_floats(row)
        prev = self._prev_one if self._prev_one is not None else (top, speed)
        margin = max(speed, prev[1]) * big_t + 0.5 * TOP_ACCEL_BOUND_M_S2 * big_t**2 + 0.01
        self._prev_one = (top, speed)
        sea_z = -row[0][0, N_CHANNELS - 1:]
        return ShipChunk(self, t_end, row, np.array([min(top, prev[0]) - margin]), sea_z)

    def activate(self) -> None:
        """The pad's pose at every step of the chunk of the last :meth:`chunk`, for the contact."""
        assert self._pending is not None
        t0, n, (val, der, dd) = self._pending
        def make_pose() -> PadPose:
            t: Array = t0 + self.dt_s * np.arange(n + 1, dtype=float)
            if self.batch == 1:  # B = 1 runs self._one; this pose only for the float reference
                return self._pose(t, val, der, dd)
            # what the batch contact reads: the lean pose (no acceleration, no quaternion) at
            # the steps it runs, 0..n - 1 (the chunk's end n is the next chunk's step 0)
            shape = (n, N_CHANNELS, self.batch)
            return contact_pose(self.track, t[:n], (val[:n].reshape(shape), der[:n].reshape(shape)),
                                self.lever_frd_m, self.z_g_m, self._pose_buffers)

        self.contact.set_source(make_pose)
        if self._one is not None:  # one vehicle: the generated contact on the motions at steps 0..n - 1
            self.contact.set_one(self._one, t0, self.dt_s, val[:n], der[:n])

    def at(self, t_s: float) -> PadPose:
        """The pad's pose at one time (K = 1), exact (no interpolation)."""
        t = np.array([t_s])
        val, der, dd = self.waves.evaluate(t)
        return self._pose(t, val, der, dd)
