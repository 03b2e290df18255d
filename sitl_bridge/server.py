"""The simulator's MAVLink endpoint: the autopilot and the ship as MAVLink systems over UDP.

What the companion sees (``docs/mavlink.md`` is the contract):

* the **autopilot**, system ``sysid`` (1) component 1: HEARTBEAT (MAV_TYPE_QUADROTOR, the
  persona's autopilot id, truthful base_mode / custom_mode / system_status), the telemetry
  streams (PX4: its onboard-link defaults; ArduPilot: nothing but HEARTBEAT and STATUSTEXT until
  asked), COMMAND_ACK for every COMMAND_LONG / COMMAND_INT addressed to it, the parameter
  protocol, TIMESYNC, AUTOPILOT_VERSION and HOME_POSITION on request;
* the **ship**, its own system ``ship_sysid`` (2) component 1: HEARTBEAT as
  MAV_TYPE_SURFACE_BOAT / MAV_AUTOPILOT_INVALID and the landing pad as ODOMETRY at 50 Hz, on
  the autopilot's link or on its own (``ship_url``).

Modules, each replaceable (this one composes them and runs the loop):

* :mod:`sitl_bridge.links`, :mod:`sitl_bridge.stream`: :class:`Link` moves datagrams (UDP, or
  frames cut from a serial / TCP byte stream; :mod:`sitl_bridge.faults` wraps a Link);
* :mod:`sitl_bridge.systems`: :class:`MavSystem` is one MAVLink system's encoder and stream
  table on a link (MAVLink 2 signing plugs in here);
* :mod:`sitl_bridge.plant`: :class:`Plant` is the world and the autopilot's own controllers as
  the server needs them (:class:`WorldPlant` adapts :class:`sitl_bridge.world.World`);
* :mod:`sitl_bridge.decode` (datagrams to messages, rejections classified),
  :mod:`sitl_bridge.dispatch` (the handlers), :mod:`sitl_bridge.telemetry` (the encoders of
  what is sent), :mod:`sitl_bridge.health` (the counters);
* :mod:`sitl_bridge.endpoint`: :class:`ServerConfig` and the Protocols through which the
  dispatcher and the telemetry see the server (it passes itself in; neither imports this
  module), :mod:`sitl_bridge.inputs` (the bounded inbox: read, decode, dispatch),
  :mod:`sitl_bridge.linkloop` (the waits on the links, the wake-up pipe),
  :mod:`sitl_bridge.lockstep` (the links' view of the clock, lockstep's hold schedule);
* :class:`SitlServer` is the endpoint: it drives the persona, schedules telemetry in simulation
  time and runs the loop under a :class:`sitl_bridge.clock.SimClock`.

Nothing a peer sends stops the loop: garbage, truncated frames, unknown ids, MAVLink 1 frames,
NaN setpoints and messages for other systems are dropped and counted in :attr:`SitlServer.stats`
(logged once per kind as they first occur, in a periodic health report and in a summary at the
end), and the work input causes per loop turn is bounded
(:class:`sitl_bridge.inputs.InputPump`): a flood delays input, never telemetry.
``docs/safety.md`` lists every rejection and the health report (NAMED_VALUE_INT ``rx_bad``,
STATUSTEXT). MAVLink 2 signing: :meth:`SitlServer.setup_signing` with :mod:`companion.signing`.
Link faults: :mod:`sitl_bridge.faults`.

Scheduling (simulation time, integer microseconds): message ``m`` with interval ``I_m`` is due
at the multiples ``k I_m`` and sent at the first physics step at or after it; messages due at
the same step go out in a fixed order that ends with deck ODOMETRY, ATTITUDE_QUATERNION and
LOCAL_POSITION_NED (the lockstep frame). The autopilot's controllers run every
``1 / autopilot_rate_hz`` and whenever a setpoint or command has arrived.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from companion.errors import ConfigError
from companion.mav import mavlink2
from companion.params import VehicleParams
from companion.signing import SigningMonitor, setup_signing
from sitl_bridge.clock import ClockConfig, SimClock
from sitl_bridge.dispatch import Dispatcher
from sitl_bridge.endpoint import ServerConfig
from sitl_bridge.gcs import GcsLink
from sitl_bridge.health import WARN_COUNTERS_PREFIX, Counters, HealthReporter
from sitl_bridge.inputs import MAX_DATAGRAM_BYTES, InputPump
from sitl_bridge.linkloop import LinkWaiter
from sitl_bridge.links import Link, LinkHost, LinkWriter, UdpLink, UdpUrl
from sitl_bridge.lockstep import ClockLinkHost, HoldSchedule, peek_setpoint
from sitl_bridge.personas import AutopilotType, Persona, VehicleView, make_persona
from sitl_bridge.plant import DeckSample, Plant, WorldPlant
from sitl_bridge.stream import link_for_url
from sitl_bridge.systems import (
    ARDUPILOT_DATA_STREAMS,
    ARDUPILOT_DEFAULT_RATES_HZ,
    MIN_INTERVAL_US,
    MSG,
    PX4_DEFAULT_RATES_HZ,
    SHIP_STREAMS,
    STREAM_ORDER,
    MavSystem,
    Stream,
    ship_rates_hz,
)
from sitl_bridge.telemetry import Telemetry

log = logging.getLogger(__name__)

M = mavlink2


class SitlServer:
    """The MAVLink endpoint of the simulator (see the module docstring).

    ``plant`` is the world with the autopilot's controllers, ``persona`` the firmware; ``links``
    may be injected (``{"autopilot": Link, "ship": Link}``; the ship entry may be the same
    object), otherwise they are built from the URLs by :meth:`open`. ``recorder`` (optional)
    gets ``sample(time_s, server)`` every control period and ``close()`` at the end.
    No I/O happens before :meth:`open` (or :meth:`run`).
    """

    def __init__(self, config: ServerConfig, plant: Plant, vehicle: VehicleParams,
                 persona: Persona | None = None, clock: SimClock | None = None,
                 links: dict[str, Link] | None = None, recorder: Any = None,
                 wall: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.plant = plant
        self.vehicle = vehicle
        self.persona = persona or make_persona(config.autopilot, vehicle, config.sysid, config.compid)
        self.clock = clock or SimClock(ClockConfig(), wall=wall)
        self.recorder = recorder
        self._wall = wall
        self._links_given = links
        self.links: dict[str, Link] = {}
        self._links_cache: list[Link] | None = None  # _unique_links()
        self.ap: MavSystem | None = None
        self.ship: MavSystem | None = None
        self.gcs = GcsLink(self, None, None)  # off until open() (ServerConfig.gcs_url)
        self.counters = Counters()
        self.telemetry = Telemetry(self)
        self.dispatcher = Dispatcher(self, self.telemetry)
        self._inputs = InputPump(self.counters, self.dispatcher.dispatch, wall)
        self._step_us = int(round(plant.physics_dt_s * 1e6))
        if self._step_us <= 0 or abs(self._step_us - plant.physics_dt_s * 1e6) > 1e-6:
            raise ConfigError(f"physics step {plant.physics_dt_s!r} s: expected a whole number "
                              "of microseconds")
        self._steps = int(round(plant.time_s / plant.physics_dt_s))
        self._ctrl_us = max(self._step_us,
                            int(round(1e6 / config.autopilot_rate_hz / self._step_us)) * self._step_us)
        self._next_ctrl_us = self._steps * self._step_us
        self._dirty = True
        self._armed_applied: bool | None = None
        self.home_ned_m = np.zeros(3)
        self._stop = threading.Event()
        self._opened = False
        self._started = False
        self._last_stats_log_wall = 0.0
        self._view_cache: VehicleView | None = None
        self._signing_key: bytes | None = None
        self._allow_unsigned: Callable[[Any, int], bool] | None = None
        self._monitors: list[SigningMonitor] = []
        self._host = ClockLinkHost(self.clock, lambda: self.time_s, wall, self._setpoint_seen)
        self._frames_deferred = False
        self._hold = HoldSchedule()
        self._waiter = LinkWaiter(self._stop, wall, self._inputs.poll)
        self._sim_time_links = False
        self._health = HealthReporter(config.health_period_s, self._steps * self._step_us)

    def vehicle_view(self) -> VehicleView:
        """The plant's vehicle view, read once per state (invalidated by step and apply)."""
        v = self._view_cache
        if v is None:
            v = self._view_cache = self.plant.vehicle_view()
        return v

    def mark_dirty(self) -> None:
        """A setpoint or command arrived: run the autopilot's update at this step."""
        self._dirty = True

    # -- lifecycle -----------------------------------------------------------------------------
    @property
    def time_us(self) -> int:
        return self._steps * self._step_us

    @property
    def time_s(self) -> float:
        return self.time_us * 1e-6

    def open(self) -> None:
        """Open the links and build the MAVLink systems. Raises LinkError on a bad socket."""
        if self._opened:
            return
        cfg = self.config
        if self._links_given is not None:
            self.links = dict(self._links_given)
            self.links.pop("gcs", None)
            self.links.setdefault("ship", self.links["autopilot"])
        else:
            ap_link = link_for_url(cfg.url, name="autopilot")  # UDP, serial or TCP
            self.links = {"autopilot": ap_link,
                          "ship": link_for_url(cfg.ship_url, name="ship") if cfg.ship_url else ap_link}
        self.gcs = GcsLink.create(self, (self._links_given or {}).get("gcs"), self.links["autopilot"],
                                  self.dispatcher)
        try:
            for link in self._unique_links():
                attach = getattr(link, "attach", None)
                if attach is not None:
                    attach(self._host)
                link.open()
            self.gcs.open()
        except Exception:
            for link in self._unique_links():
                link.close()
            self.gcs.close()
            raise
        is_px4 = self.persona.autopilot_type is AutopilotType.PX4
        defaults = PX4_DEFAULT_RATES_HZ if is_px4 else ARDUPILOT_DEFAULT_RATES_HZ
        self.ap = MavSystem(self.links["autopilot"], cfg.sysid, cfg.compid, defaults, STREAM_ORDER)
        self.ship = MavSystem(self.links["ship"], cfg.ship_sysid, cfg.ship_compid,
                              ship_rates_hz(cfg.ship_odometry_rate_hz, self.plant), SHIP_STREAMS)
        for link in self._unique_links():
            self._inputs.add_link(link, cfg.sysid, cfg.compid)
        self._frames_deferred = bool(getattr(self.links["autopilot"], "defers_frames", False))
        self._sim_time_links = any(getattr(link, "defers_frames", False)
                                   for link in self._unique_links())
        if self._sim_time_links:
            disable = getattr(self.clock, "disable_hold", None)
            if disable is not None:
                disable()  # a link delivering on simulation time needs the world to move
        self.clock_frames_check()
        if self._signing_key is not None:
            self._apply_signing()
        self._waiter.open()
        self._opened = True
        log.info("sitl-bridge %s: autopilot %d/%d on %s, ship %d/%d on %s",
                 self.persona.autopilot_type.value, cfg.sysid, cfg.compid, cfg.url,
                 cfg.ship_sysid, cfg.ship_compid, cfg.ship_url or cfg.url)

    def setup_signing(self, secret_key: bytes,
                      allow_unsigned: Callable[[Any, int], bool] | None = None) -> None:
        """MAVLink 2 signing (off by default): sign every frame the autopilot and the ship send
        and accept only validly signed frames, or unsigned ones ``allow_unsigned(mav, msg_id)``
        accepts (pymavlink's ``allow_unsigned_callback``; None: nothing unsigned; the CLI passes
        PX4's rule, :func:`companion.signing.make_allow_unsigned_callback`). Rejected frames are
        counted as ``rx_bad_signature``, and by cause as ``rx_sig_<k>`` (the counters of
        :class:`companion.signing.SigningMonitor`: ``unsigned_rejected``, ``bad_wrong_key``,
        ``bad_replay``, ``bad_stale``, ...). Call before :meth:`open` or after it."""
        key = bytes(secret_key)
        if len(key) != 32:
            raise ConfigError(f"signing key of {len(key)} bytes: expected 32 bytes")
        self._signing_key = key
        self._allow_unsigned = allow_unsigned
        if self._opened:
            self._apply_signing()

    def _apply_signing(self) -> None:
        key = self._signing_key
        assert key is not None
        for sysm in (self.ap, self.ship):
            if sysm is not None:
                sysm.setup_signing(key)
        self._monitors = [setup_signing(dec.parser, key, 0, allow_unsigned=self._allow_unsigned,
                                        sign_outgoing=False)
                          for dec in self._inputs.decoders.values()]

    def _unique_links(self) -> list[Link]:
        if self._opened and self._links_cache is not None:
            return self._links_cache  # built once per opening (read-only for the callers)
        out = self._links_cache = list({id(lk): lk for lk in self.links.values()}.values())
        self._link_events = [e for e in (getattr(lk, "next_event_sim_s", None) for lk in out) if e]
        return out

    def close(self) -> None:
        """Close the links and the recorder; log the counters."""
        if self.recorder is not None:
            try:
                self.recorder.close()
            except Exception:  # noqa: BLE001 - closing must not mask the run's outcome
                log.exception("closing the record failed")
            self.recorder = None
        for link in self._unique_links():
            link.close()
        self.gcs.close()
        self._inputs.clear()
        self._waiter.close()
        if self._opened:
            log.info("sitl-bridge stopped at t=%.3f s: %s", self.time_s, self.stats)
        self._opened = False

    def request_stop(self) -> None:
        """Ask :meth:`run` to return (thread- and signal-handler-safe)."""
        self._stop.set()
        self._waiter.wake()

    @property
    def stats(self) -> dict[str, int]:
        """Every counter: rx/tx, rejections by kind, setpoint verdicts, commands, clock, links."""
        out = dict(sorted(self.counters.values.items()))
        for k, v in self.clock.stats.items():
            out[k] = v
        for name, link in self.links.items():
            if name == "ship" and link is self.links.get("autopilot"):
                continue
            for k, v in link.stats.items():
                out[f"{name}_{k}"] = v
        for k, v in self.persona.events.items():
            out[f"persona_{k}"] = v
        for mon in self._monitors:
            for k, v in mon.counts.items():
                out[f"rx_sig_{k}"] = out.get(f"rx_sig_{k}", 0) + v
        out.update(self.gcs.stats)
        return out

    # -- the loop ------------------------------------------------------------------------------
    def start(self) -> None:
        """Initial persona state and clock anchor (called by :meth:`run`)."""
        if self._started:
            return
        self.open()
        view = self.vehicle_view()
        self.persona.start(self.config.start_airborne, view, self.time_s)
        self.home_ned_m = np.array(view.pos_ned_m, dtype=float)
        self.clock.start(self.time_s)
        self._last_stats_log_wall = self._wall()
        self._started = True

    def run(self, max_iterations: int | None = None) -> dict[str, int]:
        """Run until :meth:`request_stop`, the clock's duration, or ``max_iterations``.

        Per iteration at simulation time t: send the telemetry due at t; in lockstep, after a
        LOCAL_POSITION_NED, wait for its setpoint; read the inputs; run the autopilot if due;
        step the physics to the next event; wait for the wall clock to reach it (reading inputs
        meanwhile). Returns :attr:`stats`.
        """
        self.start()
        it = 0
        try:
            while not self._stop.is_set():
                if self.clock.finished(self.time_s):
                    break
                self._iteration()
                it += 1
                if max_iterations is not None and it >= max_iterations:
                    break
        finally:
            if self.recorder is not None and self.clock.finished(self.time_s):
                self.recorder.sample(self.time_s, self)  # the state at the end of the duration
            self._log_stats(force=True)
        return self.stats

    def _iteration(self) -> None:
        now_us = self.time_us
        self._service_links()
        self._health_tick(now_us)
        frame = self.telemetry.send_due(now_us)
        self.gcs.service(now_us)  # the ground-station link: on these instants, it adds none
        if frame is not None and not self._frames_deferred:
            self.clock.begin_frame(frame)
        # (a link that defers frames begins them itself, through LinkHost.frame_delivered)
        if self.clock.holding:
            self._hold_turn(now_us)
            if self.clock.holding or self._stop.is_set():
                return  # the world stays at its start time
            self._hold.reset()
            self._dirty = True  # the start instant's control runs (and is recorded) once, now
        if self.clock.waiting:
            self._wait(self.clock.frame_deadline(), lockstep=True)
            if self.clock.waiting and not self._stop.is_set():
                self.clock.on_timeout(self.time_s)
        if not self.clock.locked or self._sim_time_links:
            # locked, inputs are handled in the frame waits only (up to the answering
            # setpoint): what the peer sends after a frame's setpoint acts at the next frame's
            # instant, whatever the wall-clock timing of its arrival. A link that delivers on
            # simulation time (faults) is read at every instant it stops the world at.
            self._inputs.poll(self._unique_links())
        if self._dirty or now_us >= self._next_ctrl_us:
            self._control(now_us)
        next_us = self._next_event_us(now_us)
        n = max(1, (next_us - now_us + self._step_us - 1) // self._step_us)
        self.plant.step(n)
        self._view_cache = None
        self._steps += n
        deadline = self.clock.wall_deadline(self.time_s)
        if deadline is not None:
            self._wait(deadline, lockstep=False)
        self._log_stats()

    def _next_event_us(self, now_us: int) -> int:
        cands = [self._next_ctrl_us]
        for sysm in (self.ap, self.ship):
            if sysm is not None:
                d = sysm.next_due_us()
                if d is not None:
                    cands.append(d)
        self._unique_links()  # (re)builds self._link_events until open
        for ev in self._link_events:
            t = ev()
            if t is not None and math.isfinite(t):
                cands.append(int(math.ceil(t * 1e6 - 1e-6)))
        dur = self.clock.config.duration_s
        if dur is not None:
            cands.append(int(round(dur * 1e6)))
        nxt = min(c for c in cands)
        return max(nxt, now_us + self._step_us)

    def _hold_turn(self, now_us: int) -> None:
        """One turn of lockstep's hold at the start (:attr:`SimClock.holding`): re-send the
        start instant's telemetry of every enabled stream at its nominal interval scaled by
        ``speedup`` on the wall clock (:class:`sitl_bridge.lockstep.HoldSchedule`), run the
        autopilot's update if a command arrived (not recorded: the record's first sample is
        taken once, when the hold ends), and read inputs until the next re-send or the first
        setpoint, which ends the hold (the inputs after it wait for the first frame)."""
        ap, ship = self.ap, self.ship
        if ap is None or ship is None:
            return
        now = self._wall()
        due_ap, due_ship, deadline = self._hold.turn(ap, ship, now_us, now,
                                                     self.clock.config.speedup)
        if due_ap or due_ship:
            self.telemetry.send_streams(due_ap, due_ship, now_us, advance=False)
            self.counters.add("lockstep_hold_resends")
        if self._dirty:
            self._control(now_us, record=False)
        # a command handled here may make a stream due at the start instant (a rate change at
        # t = 0, Stream.set_interval): return at once, so that the loop's send_due sends it at
        # t = 0 before any later input is handled. Waiting for the next re-send instant instead
        # made it a race on the wall clock: the first setpoint could end the hold first, and the
        # stream (the frame, if it is LOCAL_POSITION_NED) then went out at the first physics
        # step, an extra lockstep frame at t = 1 ms (a seeded landing then depended on the
        # machine's speed: touchdown 78.985 s on a quiet machine, 78.843 s on a loaded one)
        self._wait(max(deadline, now), lockstep=True,
                   until=lambda: not self.clock.holding or self._due_at(now_us))

    def _due_at(self, now_us: int) -> bool:
        """A stream of the autopilot or the ship is due at ``now_us`` (not yet sent there)."""
        return any(bool(sysm.due(now_us)) for sysm in (self.ap, self.ship) if sysm is not None)

    def _control(self, now_us: int, record: bool = True) -> None:
        view = self.vehicle_view()
        demand = self.persona.update(now_us * 1e-6, view)
        self.plant.apply(demand, self.persona.armed)
        self._view_cache = None
        if self.persona.armed != self._armed_applied:
            self._armed_applied = self.persona.armed
            if self.persona.armed:
                self.home_ned_m = np.array(view.pos_ned_m, dtype=float)
        for severity, text in self.persona.pop_status_texts():
            self.telemetry.send_statustext(severity, text)
            self.gcs.send_statustext(severity, text)
        if self.recorder is not None and record:
            self.recorder.sample(now_us * 1e-6, self)
        self._dirty = False
        while self._next_ctrl_us <= now_us:
            self._next_ctrl_us += self._ctrl_us

    def _wait(self, deadline_wall_s: float, lockstep: bool,
              until: Callable[[], bool] | None = None) -> None:
        """Read inputs until ``deadline_wall_s`` (or, in lockstep, until released: ``until()``,
        by default the clock no longer waits). In lockstep the inputs after the one that
        releases are left for the next wait."""
        done: Callable[[], bool] | None = None
        if lockstep:
            done = until if until is not None else (lambda: not self.clock.waiting)
        self._waiter.wait(self._unique_links(), deadline_wall_s, done)

    def _log_stats(self, force: bool = False) -> None:
        now = self._wall()
        if not force and now - self._last_stats_log_wall < self.config.stats_log_period_s:
            return
        self._last_stats_log_wall = now
        bad = self.counters.rejections()
        log.info("t=%.1f s mode=%s armed=%s rx=%d tx=%d rejected=%s", self.time_s,
                 self.persona.mode_name, self.persona.armed,
                 self.counters.get("rx_messages"),
                 self.ap.mav.total_packets_sent if self.ap else 0, bad or "none")

    # -- inputs --------------------------------------------------------------------------------
    def _service_links(self) -> None:
        now = self._wall()
        for link in self._unique_links():
            link.service(now)

    def handle_datagram(self, data: bytes, link: Link | None = None) -> None:
        """Decode one datagram and dispatch every message in it. Never raises."""
        self._inputs.handle_datagram(data, link or self.links.get("autopilot"))

    def _setpoint_seen(self, data: bytes) -> None:
        """A SET_ATTITUDE_TARGET that a fault link holds back or drops: in lockstep it still
        answers the frame (header and payload peeked, not validated; a timing hint only)."""
        peek_setpoint(data, self.config.sysid, self.counters, self.clock, self.time_s)

    # -- health ----------------------------------------------------------------------------------
    def _health_tick(self, now_us: int) -> None:
        """Every ``health_period_s`` of simulation time, once anything has been rejected: a
        NAMED_VALUE_INT ``rx_bad`` (the total of rejected inputs so far) from the autopilot and,
        if it grew in the period, a STATUSTEXT (WARNING) and a log warning naming the kinds."""
        report = self._health.poll(now_us, self.counters)
        if report is None or self.ap is None:
            return
        ms = (now_us // 1000) % 2**32
        self.ap.send(M.MAVLink_named_value_int_message(ms, b"rx_bad", min(report.total, 2**31 - 1)))
        if report.new:
            log.warning("rejected input in the last %g s: %s (total %d)",
                        self._health.period_us * 1e-6, report.new, report.total)
            self.telemetry.send_statustext(M.MAV_SEVERITY_WARNING, report.text)

    def clock_frames_check(self) -> None:
        """Lockstep needs LOCAL_POSITION_NED frames; without them it only paces."""
        set_frames = getattr(self.clock, "set_frames_enabled", None)
        if set_frames is not None and self.ap is not None:
            set_frames(self.ap.streams["LOCAL_POSITION_NED"].interval_us is not None)


__all__ = ["ARDUPILOT_DATA_STREAMS", "ARDUPILOT_DEFAULT_RATES_HZ", "DeckSample", "Link",
           "LinkHost", "LinkWriter", "MAX_DATAGRAM_BYTES", "MIN_INTERVAL_US", "MSG", "MavSystem",
           "PX4_DEFAULT_RATES_HZ", "Plant", "STREAM_ORDER", "ServerConfig", "SitlServer", "Stream",
           "UdpLink", "UdpUrl", "WARN_COUNTERS_PREFIX", "WorldPlant"]
