"""Opening the companion's links from the command line's URLs: one set-up for the one-shot
daemon (:mod:`companion.cli`) and the service (:mod:`companion.service_cli`).

:func:`open_link` connects the autopilot's link and the optional ship link, binds each
``udpout:`` socket's local end (:func:`bind_outbound`), switches signing on, and builds the
:class:`companion.link.CompanionLink` with the profile's link settings; :func:`attach_profile_hooks`
adds the profile's link options (home on the pad, ``quiet_unused_streams``) to either."""
from __future__ import annotations

import argparse
import logging
import socket
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)


def _is_loopback(host: str) -> bool:
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def bind_outbound(url: str, conn: Any) -> None:
    """Bind a ``udpout:`` socket before it sends (no socket of the companion on every interface):
    to 127.0.0.1 for a loopback destination, else to the local address that routes to it. Warn
    for a ``udpin:`` on every interface (the user asked for it)."""
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    sock = getattr(conn, "port", None)
    if not isinstance(sock, socket.socket):
        return
    if scheme in ("udpin", "udp", "tcpin"):
        if host in ("0.0.0.0", "", "::"):
            log.warning("%s listens on every network interface (as asked)", url)
        return
    if scheme not in ("udpout", "udpbcast") or sock.type != socket.SOCK_DGRAM:
        return
    try:
        if sock.getsockname()[1] != 0:
            return  # already bound
        if _is_loopback(host):
            src = "127.0.0.1"
        else:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
                probe.connect((host, int(port)))  # no packet: the kernel picks the route's address
                src = probe.getsockname()[0]
        sock.bind((src, 0))
    except OSError as exc:
        log.warning("%s: cannot bind the local end (%s): the kernel binds it at the first send", url, exc)


def open_link(args: argparse.Namespace, loaded: dict[str, Any], tlog: Any = None) -> Any:
    """The :class:`companion.link.CompanionLink` over ``args.autopilot`` (and ``args.ship``).
    Raises :class:`companion.errors.LinkError` when a connection cannot be opened; the caller
    closes the link's transports (``link.transports()``-style: ``link.ap`` and ``link.ship``)."""
    from companion.link import CompanionLink, LinkConfig, Transport
    from companion.mav import MAV_COMP_ID_ONBOARD_COMPUTER, connect

    profile = loaded["profile"]
    sysid = profile.vehicle_system_id
    ap_conn = connect(args.autopilot, sysid, MAV_COMP_ID_ONBOARD_COMPUTER)
    try:
        ship_conn = connect(args.ship, sysid, MAV_COMP_ID_ONBOARD_COMPUTER) if args.ship else None
    except Exception:
        ap_conn.close()
        raise
    for url, conn in ((args.autopilot, ap_conn), (args.ship, ship_conn)):
        if conn is not None:
            bind_outbound(url, conn)
    ap = Transport(ap_conn, "autopilot", tlog=tlog)
    ship = Transport(ship_conn, "ship", tlog=tlog) if ship_conn is not None else None
    if loaded["key"] is not None:
        # link ids: 0 the autopilot's link, 1 a separate ship link (streams are per link id)
        for link_id, t in enumerate((ap, ship)):
            if t is not None:
                t.enable_signing(loaded["key"], link_id=link_id)
    return CompanionLink(ap, ship, LinkConfig(
        vehicle_system_id=sysid, ship_system_id=profile.ship_system_id,
        command_timeout_s=profile.command_timeout_s, command_retries=profile.command_retries,
        forced_kind=loaded["kind"], deck_source=profile.deck_source,
        odometry_accel_filter_s=profile.odometry_accel_filter_s))


def attach_profile_hooks(link: Any, profile: Any, *, commanding: Callable[[], bool], setup_ready: Callable[[], bool],
                         at_frames: bool) -> list[Any]:
    """The profile's link options, for the one-shot daemon and the service alike: the home on the
    pad (``home_on_pad_period_s``, :mod:`companion.tasks.home`; ``commanding``: the vehicle is the
    companion's) and the streams the companion does not read turned off (``quiet_unused_streams``,
    :mod:`companion.daemon_streams`; asked once ``setup_ready()``, at a frame if ``at_frames``).
    Returns the hooks appended to ``link.service_hooks``."""
    hooks: list[Any] = []
    if profile.home_on_pad_period_s > 0.0:  # the autopilot's Return goes to the ship (docs/safety.md)
        from companion.tasks.home import HomeOnPad

        hooks.append(HomeOnPad(link, profile.home_on_pad_period_s, commanding))
    if profile.quiet_unused_streams:  # the autopilot's streams the companion does not read, off
        from companion.daemon_streams import QuietStreams

        hooks.append(QuietStreams(link, setup_ready, at_frames))
    link.service_hooks.extend(hooks)
    return hooks


__all__ = ["attach_profile_hooks", "bind_outbound", "open_link"]
