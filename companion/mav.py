"""The one door to pymavlink: MAVLink 2 is forced here, before pymavlink is imported.

pymavlink's ``mavutil`` speaks MAVLink 1 unless the environment variable ``MAVLINK20=1`` is set
before the module is first imported (see ../shared/docs/flight-stacks.md). Every module of the
project imports pymavlink through this module, so no caller can forget.

    from companion.mav import mavutil, mavlink2
"""

from __future__ import annotations

import os
import sys
from typing import Any, Protocol, cast

if "pymavlink.mavutil" in sys.modules and os.environ.get("MAVLINK20") != "1":  # pragma: no cover
    raise ImportError(
        "pymavlink was imported before companion.mav with MAVLINK20 unset: "
        "import pymavlink only through companion.mav (expected MAVLink 2)"
    )
os.environ["MAVLINK20"] = "1"
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

mavutil.set_dialect(os.environ["MAVLINK_DIALECT"])

MAV_COMP_ID_AUTOPILOT1 = mavlink2.MAV_COMP_ID_AUTOPILOT1
MAV_COMP_ID_ONBOARD_COMPUTER = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER

# The names this module exports (pymavlink's modules included: import them from here).
__all__ = ["MAV_COMP_ID_AUTOPILOT1", "MAV_COMP_ID_ONBOARD_COMPUTER", "MavConnection", "connect",
           "mavlink2", "mavutil"]


class MavConnection(Protocol):
    """The part of a pymavlink ``mavfile`` (what :func:`connect` returns) that the project uses;
    pymavlink ships no types, so this is the typed face of its connection objects."""

    mav: Any
    """The connection's generated MAVLink 2 codec (``send``, ``*_send``, ``parse_buffer``,
    ``WIRE_PROTOCOL_VERSION``); its generated methods are untyped."""

    def recv_match(self, condition: str | None = None, type: str | list[str] | None = None,
                   blocking: bool = False, timeout: float | None = None) -> Any:
        """The next message (a ``MAVLink_message``), or None when none is ready."""
        ...

    def write(self, buf: bytes) -> Any:
        """Write one encoded frame to the link."""
        ...

    def close(self) -> None:
        """Close the link's file or socket."""
        ...


def connect(url: str, source_system: int, source_component: int, **kwargs: Any) -> MavConnection:
    """Open a pymavlink connection that speaks MAVLink 2.

    ``url`` is a pymavlink connection string (``udpin:127.0.0.1:14540``, ``udpout:...``,
    ``tcp:...``, a serial device). Opening a UDP socket does not block. Raises
    :class:`companion.errors.LinkError` with a one-line message if the string is invalid or
    the device cannot be opened.
    """
    from companion.errors import LinkError

    try:
        conn = mavutil.mavlink_connection(
            url,
            source_system=source_system,
            source_component=source_component,
            autoreconnect=False,
            **kwargs,
        )
    except Exception as exc:  # pymavlink raises many kinds for a bad string or device
        raise LinkError(
            f"cannot open MAVLink connection {url!r}: {exc} "
            "(expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial device)"
        ) from None
    conn.mav.WIRE_PROTOCOL_VERSION = "2.0"
    return cast(MavConnection, conn)
