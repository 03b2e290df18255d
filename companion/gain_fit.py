"""How well a gain file fits the vehicle it is about to fly: thrust margin, noise-driven command,
and the closed loop at the control rate with the command delay (numpy and scipy only).

:func:`gain_fit` takes a loaded :class:`companion.gainfile.GainSet`, the
:class:`companion.params.VehicleParams`, the autopilot's hover thrust (normalised: PX4
``MPC_THR_HOVER``, ArduPilot ``MOT_THST_HOVER``), the control rate (Hz) and the command delay (s)
and returns a frozen :class:`GainFit` with the numbers and a list of one-line ``failures`` (and
``warnings``). Used by ``companion --check`` (:mod:`companion.check`) and the gain-file loader.

Thrust margin
    The companion sends ``thrust = (u + g) hover / g`` at level attitude (both stacks,
    :mod:`companion.control.thrust`), and the altitude law clips the thrust to
    ``[T_min, T_max]`` with ``T_max = min(T/W m g, m g / hover)`` (the command 1.0, or the
    vehicle's top thrust) and ``T_min = 4 k_l w_min^2`` (idle rotors), as
    :class:`companion.control.law.LandingController` does. So the vertical specific force can
    go ``margin_up = g (min(T/W, 1 / hover) - 1)`` above hover and
    ``margin_down = g - T_min / m`` below it (m/s^2); in command units ``min(1, T/W hover) - hover``
    and ``hover (1 - T_min / (m g))``. The gain file's control bound ``u_max`` (eq. 27: ``|K e| <=
    u_max`` on the nominal ellipsoid) must fit under ``margin_up``, else the certified ellipsoid
    assumes thrust the vehicle does not have (a failure; ``u_max`` above ``margin_down`` only
    warns: the idle floor is a few per cent of ``g`` and a descent is never commanded at ``-g``).

Hover thrust consistency
    The hover the autopilot reports is compared with the vehicle file's ``1 / (T/W)``. A mismatch
    is a constant feed-forward error ``b = g (hover / hover_vehicle - 1)`` (m/s^2) that the heave
    loop absorbs as a steady height offset ``|b / K_1|`` (m); a relative mismatch above
    ``hover_tolerance`` (default 10 %) is a failure: either the parameter or the vehicle file is
    wrong.

Noise-driven command
    The gain file's noise model (``docs/gain-file.md``, Section III.B, :mod:`gains.noise`) is
    ``n = E w_n``, ``E = diag(noise_bound)``, ``|w_n|_2 <= 1``: an ellipse in (height, vertical
    speed). The gain turns it into the command ``u_n = K n = K E w_n``, whose largest magnitude
    over the unit ball is the 2-norm of the row ``K E``::

        u_noise = |K E|_2 = sqrt((K_1 E_1)^2 + (K_2 E_2)^2)      (m/s^2)

    It fails when it exceeds the smaller of the two margins (noise alone could saturate the
    thrust); ``u_max + u_noise`` above ``margin_up`` warns (a worst case that certifies nothing).

Closed loop at the control rate
    The heave error plant ``e_dot = A e + B a`` (:data:`companion.ellipsoid.A_HEAVE`) with the
    motor lag ``a_dot = (u - a) / T_m`` (``motor_time_constant_s``; 0 leaves it out), sampled with
    a zero-order hold at ``h = 1 / rate`` and a command delay ``tau = (l - 1) h + tau'``,
    ``0 < tau' <= h`` (Astrom and Wittenmark, *Computer-Controlled Systems*, sec. 2.3)::

        x[k+1] = Phi x[k] + Gamma_0 u[k-l+1] + Gamma_1 u[k-l],   u[k] = K e[k],
        Phi = e^{A h},  Gamma_0 = int_0^{h - tau'} e^{A s} ds B,
        Gamma_1 = e^{A (h - tau')} int_0^{tau'} e^{A s} ds B,

    on the state ``(x, u[k-1], ..., u[k-l])``, with the integrals from one matrix exponential
    (:func:`scipy.linalg.expm`). The loop is carried by the rate when the spectral radius ``rho``
    is below 1 and stays below 1 with ``max(h, tau)`` more delay (a late tick, or the delay
    doubled): ``delay_margin_s`` is the largest extra delay that keeps ``rho < 1``, found by a scan
    in steps of ``h / 4`` and a bisection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from companion import ellipsoid
from companion.constants import GRAVITY_M_S2
from companion.gainfile import GainSet
from companion.params import VehicleParams

if TYPE_CHECKING:
    from companion.estimator_loop import WorstCase
    from companion.profile import LandingProfile

Array = NDArray[np.float64]

HOVER_TOLERANCE = 0.10
"""Largest relative difference between the autopilot's hover thrust and the vehicle's 1 / (T/W)."""

DELAY_SEARCH_MAX_S = 2.0
"""The delay margin is searched up to this extra delay (s); beyond it is reported as this value."""


@dataclass(frozen=True)
class GainFit:
    """The fit of one gain file to one vehicle, hover thrust, control rate and delay.

    Units: m/s^2 for specific forces and commands, command units (0..1) for ``*_cmd``, s, Hz.
    ``failures`` and ``warnings`` are one-line strings; ``ok`` is ``not failures``.
    """

    hover_thrust: float
    hover_thrust_vehicle: float
    hover_mismatch: float
    """``hover / hover_vehicle - 1`` (-)."""
    hover_bias_m_s2: float
    """Feed-forward error ``g (hover / hover_vehicle - 1)``."""
    hover_offset_m: float
    """Steady height offset ``|hover_bias / K_1|`` the mismatch leaves without integral action."""
    margin_up_m_s2: float
    margin_down_m_s2: float
    margin_up_cmd: float
    margin_down_cmd: float
    u_max_m_s2: float
    noise_command_m_s2: float
    noise_command_fraction: float
    """``noise_command / min(margin_up, margin_down)`` (-)."""
    control_rate_hz: float
    delay_s: float
    spectral_radius: float
    delay_margin_s: float
    """Largest extra command delay the sampled loop tolerates (capped at DELAY_SEARCH_MAX_S)."""
    continuous_poles: tuple[complex, ...]
    failures: tuple[str, ...] = field(default=())
    warnings: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        return not self.failures

    def as_dict(self) -> dict[str, object]:
        """JSON-ready numbers (poles as ``[re, im]``)."""
        out: dict[str, object] = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if name == "continuous_poles":
                v = [[float(p.real), float(p.imag)] for p in v]
            elif isinstance(v, tuple):
                v = list(v)
            out[name] = v
        return out


def thrust_margins(vehicle: VehicleParams, hover_thrust: float) -> tuple[float, float, float, float]:
    """``(margin_up_m_s2, margin_down_m_s2, margin_up_cmd, margin_down_cmd)`` at ``hover_thrust``."""
    h = float(hover_thrust)
    if not 0.0 < h < 1.0:
        raise ValueError(f"hover_thrust={hover_thrust!r}: expected a normalised thrust in (0, 1)")
    g = GRAVITY_M_S2
    tw = vehicle.thrust_to_weight
    t_min_n = 4.0 * vehicle.lift_factor_n_s2 * vehicle.rotor_speed_min_rad_s ** 2
    up = g * (min(tw, 1.0 / h) - 1.0)
    down = g - t_min_n / vehicle.mass_kg
    up_cmd = min(1.0, tw * h) - h
    down_cmd = h * (1.0 - t_min_n / (vehicle.mass_kg * g))
    return up, down, up_cmd, down_cmd


def noise_command(k: ArrayLike, noise_bound: ArrayLike) -> float:
    """``|K E|_2``: the largest ``|K n|`` over the noise ellipse ``n = E w``, ``|w|_2 <= 1`` (m/s^2)."""
    ke = np.atleast_2d(np.asarray(k, dtype=float)) @ np.diag(np.asarray(noise_bound, dtype=float).ravel())
    return float(np.linalg.norm(ke, 2))


def heave_plant(motor_time_constant_s: float = 0.0) -> tuple[Array, Array, Array]:
    """``(A, B, C)`` of the heave error plant, with the motor lag state when ``T_m > 0``;
    ``C`` picks the measured errors ``(e_1, e_2)`` that ``K`` acts on."""
    if motor_time_constant_s > 0.0:
        tm = float(motor_time_constant_s)
        a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0 / tm]])
        b = np.array([[0.0], [0.0], [1.0 / tm]])
        c = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        return a, b, c
    return np.array(ellipsoid.A_HEAVE), np.array(ellipsoid.B_HEAVE), np.eye(2)


def with_integrator(a: Array, b: Array, c: Array, k_state: Array, k_integral: float) -> tuple[Array, Array, Array]:
    """``(A, B, K)`` of the plant with the integrator ``z_dot = e_1`` (``C``'s first row) appended
    and the feedback ``K_3 z`` (schema-2 gain files, :mod:`companion.control.altitude`)."""
    n = a.shape[0]
    a2 = np.zeros((n + 1, n + 1))
    a2[:n, :n] = a
    a2[n, :n] = c[0]
    b2 = np.vstack([b, [[0.0]]])
    return a2, b2, np.append(k_state, float(k_integral))


def _hold_integrals(a: Array, b: Array, t: float) -> tuple[Array, Array]:
    """``(e^{A t}, int_0^t e^{A s} ds B)`` from one matrix exponential."""
    n, m = a.shape[0], b.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a
    big[:n, n:] = b
    ex = np.asarray(expm(big * t), dtype=float)
    return ex[:n, :n], ex[:n, n:]


HoldCache = dict[int, tuple[Array, Array]]
"""Hold integrals by hold time, quantised to ``period / 2^20`` (for :func:`delay_margin`'s scan,
whose steps of ``period / 4`` revisit the same four fractional delays)."""


def _hold(a: Array, b: Array, t: float, period_s: float, cache: HoldCache | None) -> tuple[Array, Array]:
    if cache is None:
        return _hold_integrals(a, b, t)
    key = round(t / period_s * 2**20)
    got = cache.get(key)
    if got is None:
        got = cache[key] = _hold_integrals(a, b, t)
    return got


def sampled_closed_loop(a: ArrayLike, b: ArrayLike, k: ArrayLike, period_s: float, delay_s: float,
                        cache: HoldCache | None = None) -> Array:
    """The closed-loop matrix of ``x_dot = A x + B u``, ``u[k] = K x[k]`` applied ``delay_s`` late
    through a zero-order hold of period ``period_s`` (state ``(x, u[k-1], ..., u[k-l])``).
    ``cache``: reuse the hold integrals of earlier calls with the same ``A``, ``B`` and period."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float).reshape(a.shape[0], 1)
    kk = np.asarray(k, dtype=float).reshape(1, a.shape[0])
    h, tau = float(period_s), float(delay_s)
    if not h > 0.0 or not tau >= 0.0 or not math.isfinite(h) or not math.isfinite(tau):
        raise ValueError(f"period_s={period_s!r}, delay_s={delay_s!r}: expected a period > 0 and a delay >= 0")
    n = a.shape[0]
    phi, gam = _hold(a, b, h, h, cache)
    if tau == 0.0:
        out: Array = phi + gam @ kk
        return out
    l_steps = max(1, math.ceil(tau / h - 1e-12))
    tau_p = tau - (l_steps - 1) * h
    e_rest, g0 = _hold(a, b, h - tau_p, h, cache)
    _, g_tau = _hold(a, b, tau_p, h, cache)
    g1 = e_rest @ g_tau
    size = n + l_steps
    m = np.zeros((size, size))
    m[:n, :n] = phi
    # u[k-l+1] is the current command (l = 1) or the state column u[k-l+1] (l >= 2)
    if l_steps == 1:
        m[:n, :n] += g0 @ kk
    else:
        m[:n, n + l_steps - 2] += g0[:, 0]
    m[:n, n + l_steps - 1] += g1[:, 0]
    m[n, :n] = kk[0]                 # new u[k-1] <- u[k] = K x[k]
    for j in range(1, l_steps):      # new u[k-j-1] <- old u[k-j]
        m[n + j, n + j - 1] = 1.0
    return m


def spectral_radius(m: ArrayLike) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(m, dtype=float)))))


def delay_margin(a: ArrayLike, b: ArrayLike, k: ArrayLike, period_s: float, delay_s: float,
                 search_max_s: float = DELAY_SEARCH_MAX_S) -> float:
    """The largest extra delay ``d`` with ``rho(delay_s + d) < 1`` (0 if unstable at ``delay_s``;
    ``search_max_s`` if none is found up to it). Scan in steps of ``period_s / 4``, then bisect
    to ``period_s / 2^26`` (the hold times are quantised to ``period_s / 2^20`` for the cache)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float).reshape(a.shape[0], 1)
    cache: HoldCache = {}

    def stable(extra: float) -> bool:
        return spectral_radius(sampled_closed_loop(a, b, k, period_s, delay_s + extra, cache)) < 1.0

    if not stable(0.0):
        return 0.0
    step = period_s / 4.0
    lo = 0.0
    while lo + step <= search_max_s:
        if not stable(lo + step):
            hi = lo + step
            for _ in range(24):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if stable(mid) else (lo, mid)
            return lo
        lo += step
    return float(search_max_s)


def gain_fit(
    gains: GainSet,
    vehicle: VehicleParams,
    hover_thrust: float,
    control_rate_hz: float,
    delay_s: float,
    *,
    hover_tolerance: float = HOVER_TOLERANCE,
    include_motor_lag: bool = True,
) -> GainFit:
    """The fit of ``gains`` to ``vehicle`` flown at ``hover_thrust`` (see the module docstring)."""
    if not control_rate_hz > 0.0 or not math.isfinite(control_rate_hz):
        raise ValueError(f"control_rate_hz={control_rate_hz!r}: expected a rate > 0 (Hz)")
    if not delay_s >= 0.0 or not math.isfinite(delay_s):
        raise ValueError(f"delay_s={delay_s!r}: expected a delay >= 0 (s)")
    failures: list[str] = []
    warnings: list[str] = []
    h = float(hover_thrust)
    up, down, up_cmd, down_cmd = thrust_margins(vehicle, h)
    k = np.asarray(gains.k, dtype=float).ravel()
    h_veh = vehicle.hover_thrust_norm
    mismatch = h / h_veh - 1.0
    bias = GRAVITY_M_S2 * mismatch
    offset = abs(bias / k[0])
    if abs(mismatch) > hover_tolerance:
        failures.append(f"hover thrust {h:.3f} is {100 * mismatch:+.0f} % from the vehicle's 1/(T/W) = {h_veh:.3f} "
                        f"(tolerance {100 * hover_tolerance:.0f} %): a {bias:+.2f} m/s^2 feed-forward error, "
                        f"{offset:.3f} m of steady height offset")
    u_max = float(gains.u_max_m_s2)
    if gains.control_bound != "none":
        if u_max > up * (1.0 + 1e-9):
            failures.append(f"the gain file's control bound u_max {u_max:.2f} m/s^2 exceeds the thrust margin "
                            f"{up:.2f} m/s^2 above hover at hover thrust {h:.3f}")
        elif u_max > down * (1.0 + 1e-9):
            warnings.append(f"u_max {u_max:.2f} m/s^2 exceeds the margin below hover {down:.2f} m/s^2 (idle floor)")
    u_noise = noise_command(k, gains.noise_bound)
    small = min(up, down)
    frac = u_noise / small if small > 0.0 else math.inf
    if u_noise > small:
        failures.append(f"the noise-driven command |K E| = {u_noise:.2f} m/s^2 exceeds the thrust margin "
                        f"{small:.2f} m/s^2")
    elif gains.control_bound != "none" and u_max + u_noise > up:
        warnings.append(f"u_max + |K E| = {u_max + u_noise:.2f} m/s^2 exceeds the margin above hover {up:.2f} m/s^2")
    tm = vehicle.motor_time_constant_s if include_motor_lag else 0.0
    a, b, c = heave_plant(tm)
    k_state = (k.reshape(1, 2) @ c).ravel()
    k_int = float(getattr(gains, "k_integral", 0.0))
    if k_int != 0.0:  # a schema-2 file: the integrator z_dot = e_1 is one more state of the loop
        a, b, k_state = with_integrator(a, b, c, k_state, k_int)
    period = 1.0 / float(control_rate_hz)
    rho = spectral_radius(sampled_closed_loop(a, b, k_state, period, delay_s))
    need = max(period, float(delay_s))
    dm = delay_margin(a, b, k_state, period, delay_s) if rho < 1.0 else 0.0
    if rho >= 1.0:
        failures.append(f"the closed loop is unstable at {control_rate_hz:g} Hz with {1e3 * delay_s:.0f} ms delay "
                        f"(spectral radius {rho:.3f})")
    elif dm < need:
        failures.append(f"the closed loop at {control_rate_hz:g} Hz with {1e3 * delay_s:.0f} ms delay tolerates only "
                        f"{1e3 * dm:.1f} ms more delay (expected >= {1e3 * need:.1f} ms: one period or the delay again)")
    poles = tuple(complex(p) for p in np.linalg.eigvals(ellipsoid.closed_loop(k)))
    return GainFit(
        hover_thrust=h, hover_thrust_vehicle=h_veh, hover_mismatch=mismatch, hover_bias_m_s2=bias,
        hover_offset_m=offset, margin_up_m_s2=up, margin_down_m_s2=down, margin_up_cmd=up_cmd,
        margin_down_cmd=down_cmd, u_max_m_s2=u_max, noise_command_m_s2=u_noise,
        noise_command_fraction=frac, control_rate_hz=float(control_rate_hz), delay_s=float(delay_s),
        spectral_radius=rho, delay_margin_s=dm, continuous_poles=poles,
        failures=tuple(failures), warnings=tuple(warnings),
    )


ASSUMED_COMMAND_DELAY_S = 0.02
"""The command delay the loader checks a gain file with when the file names none (s): one period
at 50 Hz (companion.check's assumed delay; schema-2 files carry their own ``command_delay_s``)."""

OVERRIDE_OPTION = "--accept-gains-outside-limits"


def limits_refusal(gains: GainSet, vehicle: VehicleParams, control_rate_hz: float,
                   delay_s: float | None = None) -> str | None:
    """None when the gain file fits the vehicle at its own hover thrust (``1 / (T/W)``) and the
    control rate; else one line naming the numbers: the closed loop the rate cannot carry (spectral
    radius, delay margin) or the noise-driven command above the thrust margin (the loader's refusal,
    :func:`check_gain_limits`). ``delay_s`` None: the file's ``command_delay_s``, else the assumed."""
    d = delay_s if delay_s is not None else (gains.command_delay_s if gains.command_delay_s is not None
                                              else ASSUMED_COMMAND_DELAY_S)
    fit = gain_fit(gains, vehicle, vehicle.hover_thrust_norm, control_rate_hz, d)
    fails = [f for f in fit.failures if not f.startswith("hover thrust")]
    if not fails:
        return None
    return f"{gains.path.name}: {fails[0]} (K = {[round(float(x), 4) for x in gains.k]}; {OVERRIDE_OPTION} flies it anyway)"


def check_gain_limits(gains: GainSet, vehicle: VehicleParams, control_rate_hz: float, *,
                      accept_outside_limits: bool = False, delay_s: float | None = None) -> GainSet:
    """The loader's refusal: :class:`companion.errors.GainFileError` with :func:`limits_refusal`'s
    line unless ``accept_outside_limits`` (the expert override, logged as a warning)."""
    import logging

    from companion.errors import GainFileError

    why = limits_refusal(gains, vehicle, control_rate_hz, delay_s)
    if why is not None:
        if not accept_outside_limits:
            raise GainFileError(why)
        logging.getLogger(__name__).warning("flying a gain file outside the limits: %s", why)
    return gains


# -- the certificate of what is flown: the loop with the relative-state estimator inside ----------

def estimator_loop_worst_case(gains: GainSet, profile: LandingProfile) -> WorstCase | None:
    """None when the profile flies the raw data (``relative_estimator`` off: the file's own
    certificate is of that loop); else the exact worst case of the flown loop (plant, integrator,
    the profile's estimator, the file's gain; :mod:`companion.estimator_loop`) driven by the file's
    bounded inputs (``Delta_1``, ``Delta_2``, ``E``), against the file's ``P_noise`` on ``e``."""
    from companion.control.estimator import EstimatorParams
    from companion.estimator_loop import closed_loop, worst_case

    if getattr(profile, "relative_estimator", False) is not True:
        return None
    loop = closed_loop(gains.k, gains.k_integral, (gains.delta_ship_m_s2, gains.delta_wind_m_s2,
                                                   float(gains.noise_bound[0]), float(gains.noise_bound[1])),
                       profile.control_period_s, EstimatorParams.from_profile(profile))
    return worst_case(loop, gains.p_noise)


def estimator_loop_refusal(gains: GainSet, profile: LandingProfile) -> str | None:
    """None when the flown loop's worst case stays in the file's certified ``P_noise`` (or the
    estimator is off) and, for a file whose control bound counts the noise the estimator leaves
    (schema 2.1, ``command_noise_bound``), the profile's estimator leaves at most that; else one
    line naming the numbers (the loader's refusal)."""
    e_c = gains.command_noise_bound
    if e_c is not None:
        on = getattr(profile, "relative_estimator", False) is True
        if not on:
            return (f"{gains.path.name}: its control bound counts the noise the relative estimator leaves "
                    f"(E_c = {[round(float(v), 4) for v in e_c]}), but the profile flies the raw data "
                    f"(relative_estimator off; expected on; {OVERRIDE_OPTION} flies it anyway)")
        from companion.control.estimator import EstimatorParams
        from companion.estimator_loop import filtered_noise_3sigma

        need = filtered_noise_3sigma(EstimatorParams.from_profile(profile), profile.control_period_s,
                                     np.asarray(gains.noise_bound, dtype=float) / 3.0)
        if np.any(need > np.asarray(e_c) * (1.0 + 1e-6)):
            return (f"{gains.path.name}: its control bound counts E_c = {[round(float(v), 4) for v in e_c]} of noise, "
                    f"but the profile's estimator (estimator_deck {[float(v) for v in profile.estimator_deck]}) leaves "
                    f"{[round(float(v), 4) for v in need]} (expected at most E_c; {OVERRIDE_OPTION} flies it anyway)")
    wc = estimator_loop_worst_case(gains, profile)
    if wc is None or wc.ratio <= 1.0:
        return None
    deck = [float(v) for v in profile.estimator_deck]
    return (f"{gains.path.name}: with the relative estimator (estimator_deck {deck}) the worst-case heave error "
            f"reaches V = {wc.v_max:.3f} of its P_noise, outside the certified ellipsoid (expected <= 1; "
            f"docs/control.md section 7 lists certified deck filters; {OVERRIDE_OPTION} flies it anyway)")


def check_estimator_loop(gains: GainSet, profile: LandingProfile, *, accept_outside_limits: bool = False) -> GainSet:
    """:func:`estimator_loop_refusal` as :func:`check_gain_limits` does it: a
    :class:`companion.errors.GainFileError` unless ``accept_outside_limits`` (then a warning)."""
    import logging

    from companion.errors import GainFileError

    why = estimator_loop_refusal(gains, profile)
    if why is not None:
        if not accept_outside_limits:
            raise GainFileError(why)
        logging.getLogger(__name__).warning("flying a gain file outside its certificate: %s", why)
    return gains
