"""MAVLink I/O of the companion: the wire contract of ``docs/mavlink.md``, with every wait bounded.

Rooms, each importing only rooms listed above it:

* :mod:`~companion.link.protocol`: the MAVLink numbers of the contract.
* :mod:`~companion.link.config`: :class:`LinkConfig`, the link's identities and timeouts.
* :mod:`~companion.link.samples`: the typed samples (position, attitude, deck, heartbeat).
* :mod:`~companion.link.validate`: validators (:func:`parse_local_position`, ...) that turn a
  message into a typed sample or a reason for rejecting it: NaN, infinity and out-of-range values
  are rejected and counted, never raised; which MAVLink 1 / unsigned frames pass.
* :mod:`~companion.link.transport`: :class:`Transport` wraps one injected pymavlink-like
  connection: it sends, drains without blocking (a fast path for UDP), writes every frame to the
  telemetry log, counts, and carries the MAVLink 2 signing hook.
* :mod:`~companion.link.packer`: :class:`SetpointPacker`, SET_ATTITUDE_TARGET packed by hand.
* :mod:`~companion.link.transactions`: :class:`CommandTransaction` and :class:`ParamTransaction`,
  COMMAND_LONG with retries and the COMMAND_ACK check, PARAM_REQUEST_READ / PARAM_SET ->
  PARAM_VALUE with set-and-verify: non-blocking state machines serviced by
  :meth:`CompanionLink.service`, so the control loop keeps answering telemetry.
* :mod:`~companion.link.receive`: the hot path: drain, validate, dispatch by source, keep the
  latest valid samples and their ages; :class:`LinkEvent`.
* :mod:`~companion.link.health`: bad input by kind (``rx_bad``), ignored input by kind
  (``rx_ignored``: traffic not for the companion, never bad) and every counter.
* :mod:`~companion.link.core`: :class:`CompanionLink`, the companion's side: the state the
  three above share, the transports, the sends, :meth:`CompanionLink.service`, the waits.

No I/O happens in constructors: connections are injected, and nothing is sent before the first
call to :meth:`CompanionLink.service` or a ``send_*`` method. Every name is re-exported here:
``from companion.link import ...`` is the public API.
"""

from __future__ import annotations

from companion.autopilot import MAV_AUTOPILOT_INVALID as MAV_AUTOPILOT_INVALID
from companion.autopilot import AutopilotKind as AutopilotKind
from companion.errors import ConfigError as ConfigError
from companion.errors import LinkError as LinkError
from companion.link.config import LinkConfig as LinkConfig
from companion.link.core import CompanionLink as CompanionLink
from companion.link.packer import SetpointPacker as SetpointPacker
from companion.link.protocol import MAV_CMD_COMPONENT_ARM_DISARM as MAV_CMD_COMPONENT_ARM_DISARM
from companion.link.protocol import MAV_CMD_DO_SET_MODE as MAV_CMD_DO_SET_MODE
from companion.link.protocol import MAV_CMD_SET_MESSAGE_INTERVAL as MAV_CMD_SET_MESSAGE_INTERVAL
from companion.link.protocol import MAV_COMP_ID_AUTOPILOT1 as MAV_COMP_ID_AUTOPILOT1
from companion.link.protocol import MAV_COMP_ID_ONBOARD_COMPUTER as MAV_COMP_ID_ONBOARD_COMPUTER
from companion.link.protocol import MAV_FRAME_LOCAL_NED as MAV_FRAME_LOCAL_NED
from companion.link.protocol import MAV_LANDED_STATE_ON_GROUND as MAV_LANDED_STATE_ON_GROUND
from companion.link.protocol import MAV_PARAM_TYPE_REAL32 as MAV_PARAM_TYPE_REAL32
from companion.link.protocol import MAV_RESULT_ACCEPTED as MAV_RESULT_ACCEPTED
from companion.link.protocol import MAV_RESULT_IN_PROGRESS as MAV_RESULT_IN_PROGRESS
from companion.link.protocol import MAV_RESULT_NAMES as MAV_RESULT_NAMES
from companion.link.protocol import MAV_SEVERITY_CRITICAL as MAV_SEVERITY_CRITICAL
from companion.link.protocol import MAV_SEVERITY_INFO as MAV_SEVERITY_INFO
from companion.link.protocol import MAV_SEVERITY_WARNING as MAV_SEVERITY_WARNING
from companion.link.protocol import MAV_STATE_ACTIVE as MAV_STATE_ACTIVE
from companion.link.protocol import MAV_TYPE_GCS as MAV_TYPE_GCS
from companion.link.protocol import MAV_TYPE_ONBOARD_CONTROLLER as MAV_TYPE_ONBOARD_CONTROLLER
from companion.link.protocol import MSG_ADSB_VEHICLE as MSG_ADSB_VEHICLE
from companion.link.protocol import MSG_COLLISION as MSG_COLLISION
from companion.link.protocol import MSG_HEARTBEAT as MSG_HEARTBEAT
from companion.link.protocol import MSG_ID as MSG_ID
from companion.link.protocol import MSG_RADIO_STATUS as MSG_RADIO_STATUS
from companion.link.receive import LinkEvent as LinkEvent
from companion.link.samples import AttitudeSample as AttitudeSample
from companion.link.samples import DeckSample as DeckSample
from companion.link.samples import HeartbeatInfo as HeartbeatInfo
from companion.link.samples import PositionSample as PositionSample
from companion.link.transactions import CommandTransaction as CommandTransaction
from companion.link.transactions import ParamTransaction as ParamTransaction
from companion.link.transactions import TxState as TxState
from companion.link.transactions import _Transaction as _Transaction
from companion.link.transactions import decode_param_value as decode_param_value
from companion.link.transactions import encode_param_value as encode_param_value
from companion.link.transport import RX_BUDGET_FRAMES as RX_BUDGET_FRAMES
from companion.link.transport import Transport as Transport
from companion.link.transport import log as log
from companion.link.validate import BAD_DATA_REASONS as BAD_DATA_REASONS
from companion.link.validate import IGNORED_KINDS as IGNORED_KINDS
from companion.link.validate import MAVLINK1_ACCEPTED_IDS as MAVLINK1_ACCEPTED_IDS
from companion.link.validate import MAX_ASSIGNED_MSG_ID as MAX_ASSIGNED_MSG_ID
from companion.link.validate import MAX_POSITION_M as MAX_POSITION_M
from companion.link.validate import MAX_RATE_RAD_S as MAX_RATE_RAD_S
from companion.link.validate import MAX_SPEED_M_S as MAX_SPEED_M_S
from companion.link.validate import QUAT_NORM_TOLERANCE as QUAT_NORM_TOLERANCE
from companion.link.validate import TIME_RESET_BACKWARDS_S as TIME_RESET_BACKWARDS_S
from companion.link.validate import UNSIGNED_ACCEPTED_IDS as UNSIGNED_ACCEPTED_IDS
from companion.link.validate import Rejected as Rejected
from companion.link.validate import _finite as _finite
from companion.link.validate import _max_abs as _max_abs
from companion.link.validate import frame_msg_id as frame_msg_id
from companion.link.validate import parse_attitude_quaternion as parse_attitude_quaternion
from companion.link.validate import parse_heartbeat as parse_heartbeat
from companion.link.validate import parse_local_position as parse_local_position
from companion.link.validate import parse_odometry as parse_odometry
from companion.link.validate import px4_allow_unsigned as px4_allow_unsigned
from companion.signing import PX4_UNSIGNED_ALLOWED as PX4_UNSIGNED_ALLOWED
from companion.signing import SigningMonitor as SigningMonitor
from companion.signing import load_signing_key as load_signing_key
from companion.signing import setup_signing as setup_signing

__all__ = [
    "AttitudeSample", "CommandTransaction", "CompanionLink", "DeckSample", "HeartbeatInfo", "LinkConfig",
    "LinkEvent", "ParamTransaction", "PositionSample", "Rejected", "Transport", "TxState",
    "decode_param_value", "encode_param_value", "load_signing_key", "parse_attitude_quaternion",
    "parse_heartbeat", "parse_local_position", "parse_odometry", "px4_allow_unsigned",
]
