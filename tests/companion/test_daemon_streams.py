"""The option that turns off the autopilot's streams the companion does not read
(companion.daemon_streams, profile ``quiet_unused_streams``)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from companion.daemon_streams import UNUSED_STREAM_IDS, QuietStreams
from companion.link import CompanionLink, LinkConfig, Transport
from companion.link.protocol import MAV_CMD_SET_MESSAGE_INTERVAL
from companion.link.receive import AUTOPILOT_READ_IDS
from companion.mav import mavlink2
from companion.profile import load_profile


class Conn:
    """A pymavlink-like connection that keeps what is sent."""

    def __init__(self) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
        self.sent: list[Any] = []
        self.mav.send = self.sent.append  # type: ignore[method-assign]


def test_off_in_the_papers_profile() -> None:
    assert load_profile().quiet_unused_streams is False


def test_none_of_the_streams_is_one_the_link_reads() -> None:
    assert UNUSED_STREAM_IDS and not set(UNUSED_STREAM_IDS) & AUTOPILOT_READ_IDS
    assert mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED not in UNUSED_STREAM_IDS


def commands(conn: Conn) -> list[Any]:
    return [m for m in conn.sent if m.get_type() == "COMMAND_LONG"]


def test_at_frames_the_request_waits_for_a_frame_not_a_loop_iteration() -> None:
    """Frame-driven: checked at each frame (send_deferred), never at a service call."""
    conn = Conn()
    link = CompanionLink(Transport(conn), None, LinkConfig(), clock=lambda: 5.0)
    state = SimpleNamespace(done=False)
    hook = QuietStreams(link, lambda: state.done, at_frames=True)
    link.service_hooks.append(hook)
    link.send_deferred()  # a frame before the set-up: nothing, and renewed for the next frame
    state.done = True
    link.service(5.0)
    link.service(5.0)
    assert not commands(conn) and not hook.requests  # between frames: nothing
    link.send_deferred()  # the next frame
    assert len(hook.requests) == len(UNUSED_STREAM_IDS) and len(commands(conn)) == 1
    link.send_deferred()
    link.service(5.0)
    assert len(hook.requests) == len(UNUSED_STREAM_IDS) and len(commands(conn)) == 1  # once


def test_asked_once_after_the_set_up_each_stream_off() -> None:
    conn = Conn()
    link = CompanionLink(Transport(conn), None, LinkConfig(), clock=lambda: 5.0)
    state = SimpleNamespace(done=False)
    hook = QuietStreams(link, lambda: state.done)
    link.service_hooks.append(hook)
    link.service(5.0)
    assert not commands(conn)  # not before the set-up
    state.done = True
    link.service(5.0)
    link.service(5.0)
    assert len(hook.requests) == len(UNUSED_STREAM_IDS)  # once
    # the link queues commands of one id: one on the wire now, each next one when the last is answered
    for tx in hook.requests:
        cmds = [m for m in conn.sent if m.get_type() == "COMMAND_LONG"]
        last = cmds[-1]
        assert (last.command, last.target_system, last.target_component) == (MAV_CMD_SET_MESSAGE_INTERVAL, 1, 1)
        assert (int(last.param1), last.param2) == (tx.params[0], -1.0)
        link._on_command_ack(SimpleNamespace(command=MAV_CMD_SET_MESSAGE_INTERVAL, result=0, target_system=1,
                                             target_component=191))
    sent = [int(m.param1) for m in conn.sent if m.get_type() == "COMMAND_LONG"]
    assert sent == list(UNUSED_STREAM_IDS)
    assert all(tx.ok for tx in hook.requests)


def _quiet_profile(tmp_path: Any, on: bool) -> str:
    from companion.profile import PAPER_PROFILE_PATH

    path = tmp_path / "profile.yaml"
    path.write_text(PAPER_PROFILE_PATH.read_text() + f"\nquiet_unused_streams: {'true' if on else 'false'}\n")
    return str(path)


def _service_requests(monkeypatch: Any, tmp_path: Any, on: bool) -> tuple[list[Any], list[Any]]:
    """``companion --service`` as its command line wires it (companion.service_cli), on a fake
    link: the commands sent at a loop iteration before and after the service's set-up is done."""
    from companion import cli
    from companion.daemon import ExitCode
    from companion.service import LandingService
    from companion.service_cli import run_service

    args = cli.build_parser().parse_args(["--service", "--autopilot", "udpin:127.0.0.1:14550", "--no-log",
                                          "--profile", _quiet_profile(tmp_path, on)])
    loaded = cli._load(args)
    conn = Conn()
    conn.close = lambda: None  # type: ignore[attr-defined]
    link = CompanionLink(Transport(conn), None, LinkConfig(), clock=lambda: 5.0)
    monkeypatch.setattr("companion.link_open.open_link", lambda *_a, **_k: link)
    seen: list[list[Any]] = []

    def run(self: LandingService, max_wall_s: float | None = None) -> ExitCode:
        self.link.service(5.0)
        seen.append(commands(conn))
        self.prep.setup_done = True
        self.link.service(5.0)
        self.link.service(5.0)
        seen.append(commands(conn))
        return ExitCode.LANDED

    monkeypatch.setattr(LandingService, "run", run)
    import gc

    threshold = gc.get_threshold()
    try:
        assert run_service(args, loaded) == 0
    finally:  # run_service tunes the collector for its process: this one's back as it was
        gc.unfreeze()
        gc.set_threshold(*threshold)
    return seen[0], seen[1]


def test_the_service_asks_once_its_set_up_is_done(monkeypatch: Any, tmp_path: Any) -> None:
    """The service daemon honours the option as the one-shot daemon (companion.link_open)."""
    before, after = _service_requests(monkeypatch, tmp_path, on=True)
    assert not before
    assert [(m.command, int(m.param1), m.param2) for m in after] == [
        (MAV_CMD_SET_MESSAGE_INTERVAL, UNUSED_STREAM_IDS[0], -1.0)]  # the first; the rest queued behind it


def test_the_service_without_the_option_asks_nothing(monkeypatch: Any, tmp_path: Any) -> None:
    before, after = _service_requests(monkeypatch, tmp_path, on=False)
    assert not before and not after
