"""MAVSDK's standard offboard flow against ``sitl-bridge``, run as its own process by
``tests/integration/test_mavsdk.py`` (so that MAVSDK's native threads and sockets end with it).

``python mavsdk_client.py PORT`` listens on ``udpin://127.0.0.1:PORT`` (the port sitl-bridge
sends to, as PX4 SITL's onboard link 14540), waits for the autopilot, arms, sets one attitude
setpoint, starts offboard, climbs a few seconds, stops offboard and disarms (or lands). Every
wait is bounded. It prints one JSON line of what happened (``{"step": ..., ...}``) and exits 0
once the flow has run to its end, whatever the autopilot answered (the test judges the answers);
exit 3 when MAVSDK cannot load on this platform, 2 on a timeout or an unexpected error.

MAVSDK >= 4 (the ``mavsdk`` package) is the native binding (libcmavsdk, in process: no
``mavsdk_server``); its asyncio API is ``mavsdk.asyncio``.
"""

from __future__ import annotations

import asyncio
import json
import logging
import sys
from typing import Any

log = logging.getLogger("mavsdk_client")

CONNECT_TIMEOUT_S = 60.0
"""The autopilot's first HEARTBEAT: sitl-bridge's start (imports, the world) took over 15 s on a
loaded machine; the wait ends at the first HEARTBEAT."""
CALL_TIMEOUT_S = 20.0
CLIMB_S = 4.0


def _result(err: BaseException) -> str:
    res = getattr(err, "_result", None) or getattr(err, "result", None)
    code = getattr(res, "result", None)
    return str(code if code is not None else err)


async def _position_down_m(telemetry: Any) -> float | None:
    async def first() -> float:
        async for pv in telemetry.subscribe_position_velocity_ned():
            return float(pv.position.down_m)
        raise RuntimeError("position stream ended")

    try:
        return await asyncio.wait_for(first(), CALL_TIMEOUT_S)
    except (asyncio.TimeoutError, RuntimeError):
        return None


async def fly(port: int, out: dict[str, Any]) -> None:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        out["mavsdk_version"] = await mavsdk.version()
        await asyncio.wait_for(mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}"),
                               CALL_TIMEOUT_S)
        out["step"] = "connecting"
        system = await asyncio.wait_for(mavsdk.first_autopilot(timeout_s=CONNECT_TIMEOUT_S),
                                        CONNECT_TIMEOUT_S + 5)
        if system is None:
            out["error"] = "no autopilot within the timeout"
            return
        out["connected"] = True
        out["sysid"] = await system.get_system_id()
        out["autopilot"] = str(await system.autopilot_type())
        action, offboard = ActionAsync(system), OffboardAsync(system)
        telemetry = TelemetryAsync(system)
        out["down_start_m"] = await _position_down_m(telemetry)
        out["step"] = "arming"
        try:
            await asyncio.wait_for(action.arm(), CALL_TIMEOUT_S)
            out["armed"] = True
        except Exception as err:  # noqa: BLE001 - the answer is the result
            out["arm_error"] = _result(err)
            return
        await asyncio.wait_for(offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.6)), CALL_TIMEOUT_S)
        out["step"] = "offboard_start"
        try:
            await asyncio.wait_for(offboard.start(), CALL_TIMEOUT_S)
            out["offboard_started"] = True
        except Exception as err:  # noqa: BLE001
            out["offboard_error"] = _result(err)
        if out.get("offboard_started"):
            await asyncio.sleep(CLIMB_S)  # MAVSDK re-sends the setpoint at 20 Hz meanwhile
            out["down_climb_m"] = await _position_down_m(telemetry)
            out["step"] = "offboard_stop"
            try:
                await asyncio.wait_for(offboard.stop(), CALL_TIMEOUT_S)
                out["offboard_stopped"] = True
            except Exception as err:  # noqa: BLE001
                out["offboard_stop_error"] = _result(err)
            try:
                await asyncio.wait_for(action.land(), CALL_TIMEOUT_S)
                out["land"] = True
            except Exception as err:  # noqa: BLE001
                out["land_error"] = _result(err)
        else:
            try:
                await asyncio.wait_for(action.disarm(), CALL_TIMEOUT_S)
                out["disarmed"] = True
            except Exception as err:  # noqa: BLE001
                out["disarm_error"] = _result(err)
        out["step"] = "done"


def main(argv: list[str]) -> int:
    logging.basicConfig(level=logging.INFO, stream=sys.stderr)
    port = int(argv[0])
    out: dict[str, Any] = {"step": "start"}
    try:
        import mavsdk.asyncio  # noqa: F401
    except (ImportError, OSError) as err:  # the native library does not load here
        out["unavailable"] = f"{type(err).__name__}: {err}"
        sys.stdout.write(json.dumps(out) + "\n")
        return 3
    rc = 0
    try:
        asyncio.run(asyncio.wait_for(fly(port, out), 200.0))
    except asyncio.TimeoutError:
        out["error"] = f"timeout at step {out['step']}"
        rc = 2
    except Exception as err:  # noqa: BLE001 - reported to the test
        out["error"] = f"{type(err).__name__}: {err}"
        rc = 2
    sys.stdout.write(json.dumps(out) + "\n")
    sys.stdout.flush()
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
