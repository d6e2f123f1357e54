"""The remote protocol against someone on the path, over 127.0.0.1 with the real server and client code.

A recording relay sits between a genuine robot-side client and a genuine policy server, then what it
recorded is played back: the server's side into a new client, the client's side into a new server. It also
repeats, reflects, drops and flips bytes of messages in flight, switches to a server with another policy
description, and a fake server trickles its reply a byte at a time. Each attack must end in a refusal that
says why, with nothing moving: the robot loop (with a planner that would execute anything) holds, and the
policy is never run for a message the attacker sent."""

from __future__ import annotations

import json
import socket
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import pytest

from robot_server import remote
from robot_server.interfaces import CameraFrame, MoveResult, StretchJointState
from robot_server.loop import ControlLoop, PolicyUnavailable, StepRecord
from robot_server.planner import StepPlan
from robot_server.safety import SafetyConfig

TOKEN = "correct-horse-battery-staple-42"
RGB = np.zeros((24, 32, 3), np.uint8)
DEPTH = np.ones((24, 32), np.float32)
LIMIT_S = 5.0  # every socket and join in these tests gives up after this


class CountingPolicy:
    def __init__(self, axis_change: str = "landscape", gripper_threshold: float = 0.4):
        self.axis_change, self.gripper_threshold = axis_change, gripper_threshold
        self.calls = 0

    def act(self, rgb, depth=None):
        self.calls += 1
        return np.array([0.01 * self.calls, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


# ---------------------------------------------------------------- the robot side: a loop that shows what moved


class StillRobot:
    def __init__(self):
        self.commands: list[dict] = []
        self.holds = 0

    def joints(self) -> StretchJointState:
        return StretchJointState()

    def command(self, targets: dict, timeout: float) -> MoveResult:
        self.commands.append(targets)
        return MoveResult(True, 0.0, StretchJointState())

    def hold(self) -> None:
        self.holds += 1


class FreshCamera:
    def read(self, timeout: float) -> CameraFrame:
        return CameraFrame(RGB, DEPTH, time.monotonic())


class ObedientPlanner:
    """Would execute any action it is given, so only the policy side decides whether the robot moves."""

    safety = SafetyConfig()

    def plan(self, action, joints) -> StepPlan:
        return StepPlan(np.asarray(action), {"lift": 0.6 + float(action[0])}, "ok")


def loop_step(policy) -> tuple[StepRecord, StillRobot]:
    robot = StillRobot()
    record = ControlLoop(robot, FreshCamera(), policy, ObedientPlanner(), kinematics=None).step(0)
    return record, robot


def assert_held(policy, *why: str) -> StepRecord:
    record, robot = loop_step(policy)
    assert robot.commands == [] and robot.holds == 1, record.reason
    assert record.reason.startswith("no action: ") and all(w in record.reason for w in why), record.reason
    return record


def assert_moved(policy) -> None:
    record, robot = loop_step(policy)
    assert record.reason == "ok" and len(robot.commands) == 1


# ---------------------------------------------------------------- the attacker: frames, a relay, impostors


def recv_exact(sock: socket.socket, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError("closed")
        data += chunk
    return data


def read_frame(sock: socket.socket) -> bytes:
    """One whole frame as bytes, split by its length fields only (the attacker need not believe it)."""
    prefix = recv_exact(sock, remote.PREFIX.size)
    _, header_len, payload_len, mac_len = remote.PREFIX.unpack(prefix)
    assert header_len + payload_len + mac_len < 1 << 22
    return prefix + recv_exact(sock, header_len + payload_len + mac_len)


def header_of(frame: bytes) -> dict:
    """A frame's header, read without checking anything, as an attacker would."""
    _, header_len, _, _ = remote.PREFIX.unpack(frame[: remote.PREFIX.size])
    return json.loads(frame[remote.PREFIX.size : remote.PREFIX.size + header_len])


def flip(frame: bytes, find: bytes, at: int, to: bytes) -> bytes:
    """``frame`` with one byte changed: byte ``at`` of the first ``find`` becomes ``to``."""
    i = frame.index(find) + at
    return frame[:i] + to + frame[i + 1 :]


def shut(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    sock.close()


@dataclass
class Session:
    c2s: list[bytes] = field(default_factory=list)  # as the genuine client sent them
    s2c: list[bytes] = field(default_factory=list)  # as the genuine server sent them


class Relay:
    """A recording TCP proxy on 127.0.0.1 that forwards whole frames to ``upstream``. ``tamper(direction,
    index, frame, session)`` returns what to forward instead (None: nothing); with ``impostor`` set, new
    connections are handed to it instead of forwarded."""

    def __init__(self, upstream: tuple[str, int]):
        self.upstream, self.tamper, self.impostor = upstream, None, None
        self.sessions: list[Session] = []
        self._live: list[socket.socket] = []
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self._listener = socket.create_server(("127.0.0.1", 0))
        self._listener.settimeout(0.05)
        self._spawn(self._accept)

    @property
    def address(self) -> tuple[str, int]:
        return self._listener.getsockname()[:2]

    def _spawn(self, target, *args) -> None:
        thread = threading.Thread(target=target, args=args, daemon=True)
        self._threads.append(thread)
        thread.start()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            conn.settimeout(LIMIT_S)
            self._live.append(conn)
            if self.impostor is not None:
                self._spawn(self.impostor, conn)
                continue
            server = socket.create_connection(self.upstream, timeout=LIMIT_S)
            self._live.append(server)
            session = Session()
            self.sessions.append(session)
            self._spawn(self._pump, "c2s", conn, server, session)
            self._spawn(self._pump, "s2c", server, conn, session)

    def _pump(self, direction: str, src: socket.socket, dst: socket.socket, session: Session) -> None:
        log = getattr(session, direction)
        try:
            while True:
                frame = read_frame(src)
                log.append(frame)
                out = frame if self.tamper is None else self.tamper(direction, len(log) - 1, frame, session)
                if out is not None:
                    dst.sendall(out)
        except OSError:
            pass
        finally:
            shut(src)
            shut(dst)

    def cut(self) -> None:
        """Closes every connection through the relay, so the client must reconnect."""
        for sock in self._live:
            shut(sock)
        self._live.clear()

    def close(self) -> None:
        self._stop.set()
        self._listener.close()
        self.cut()
        for thread in self._threads:
            thread.join(LIMIT_S)


def replaying_server(recorded_s2c: list[bytes], received: list[bytes]):
    """An impostor that plays a recorded server to whoever connects: the old hello, then the next recorded
    message for each message the client sends (kept in ``received``)."""

    def impostor(conn: socket.socket) -> None:
        try:
            conn.sendall(recorded_s2c[0])
            for frame in recorded_s2c[1:]:
                received.append(read_frame(conn))
                conn.sendall(frame)
        except OSError:
            pass
        finally:
            shut(conn)

    return impostor


def replay_client_side(address: tuple[str, int], recorded_c2s: list[bytes]) -> list[dict]:
    """Plays a recorded client to a server, one message per answer; the headers of what the server said."""
    answers = []
    with socket.create_connection(address, timeout=LIMIT_S) as sock:
        answers.append(header_of(read_frame(sock)))
        try:
            for frame in recorded_c2s:
                sock.sendall(frame)
                answers.append(header_of(read_frame(sock)))
        except OSError:  # the server hung up
            pass
    return answers


def eventually(condition, timeout: float = 2.0) -> None:
    t0 = time.monotonic()
    while not condition():
        assert time.monotonic() - t0 < timeout, "timed out waiting"
        time.sleep(0.01)


@pytest.fixture
def policy():
    return CountingPolicy()


@pytest.fixture
def server(policy):
    s = remote.PolicyServer(policy, TOKEN).start()
    yield s
    s.close()


@pytest.fixture
def relay(server):
    r = Relay(server.address)
    yield r
    r.close()


def record_session(relay: Relay, steps: int = 3) -> Session:
    """A genuine session through the relay: it moves the robot ``steps`` times, then says bye."""
    client = remote.RemotePolicy(*relay.address, TOKEN, timeout_s=2.0)
    for _ in range(steps):
        assert_moved(client)
    client.close()
    session = relay.sessions[-1]
    eventually(lambda: len(session.c2s) == steps + 2)  # auth, act 1..n, bye
    assert [header_of(f)["type"] for f in session.s2c] == ["hello", "ready"] + ["action"] * steps
    return session


# ---------------------------------------------------------------- replay


def test_a_recorded_session_replayed_to_a_new_client_is_refused_and_nothing_moves(policy, server, relay):
    session = record_session(relay)
    received: list[bytes] = []
    relay.impostor = replaying_server(session.s2c, received)
    with pytest.raises(PolicyUnavailable, match="ready message, which carries the policy info, failed its check"):
        remote.RemotePolicy(*relay.address, TOKEN, timeout_s=1.0)
    assert [header_of(f)["type"] for f in received] == ["auth"]  # the old hello was believed, the old ready not
    assert header_of(received[0])["nonce"] != header_of(session.c2s[0])["nonce"]

    relay.impostor = None  # a robot already running, whose connection breaks and reconnects to the impostor
    client = remote.RemotePolicy(*relay.address, TOKEN, timeout_s=1.0)
    relay.impostor = replaying_server(session.s2c, received)
    relay.cut()
    assert_held(client, "connection closed")
    assert_held(client, "failed its check", "signature does not match")
    assert policy.calls == 3  # only the genuine session's steps ever reached the policy


def test_a_recorded_session_replayed_to_a_server_is_refused_and_the_policy_never_runs(policy, server, relay):
    session = record_session(relay)
    fresh_policy = CountingPolicy()
    fresh = remote.PolicyServer(fresh_policy, TOKEN).start()
    try:
        for target in (server, fresh):
            answers = replay_client_side(target.address, session.c2s)
            assert [a["type"] for a in answers] == ["hello", "error"] and answers[1]["error"] == "unauthorized"
            assert answers[0]["nonce"] != header_of(session.s2c[0])["nonce"]  # a new session, a new nonce
            eventually(lambda t=target: any("client failed to authenticate" in r for r in t.refused))
    finally:
        fresh.close()
    assert policy.calls == 3 and server.served == 3  # the genuine steps, none replayed
    assert fresh_policy.calls == 0 and fresh.served == 0


# ---------------------------------------------------------------- relay: repeat, reflect, drop, flip


@pytest.mark.parametrize(
    ("attack", "why"),
    [
        ("repeat", "reply for step 1, expected 2"),  # step 1's genuine, signed reply again
        ("reflect", "signature does not match"),  # the client's own signed request sent back to it
        ("flip", "signature does not match"),  # one digit of the action changed
        ("drop", "within 0.5 s"),
    ],
)
def test_a_relay_cannot_repeat_reflect_alter_or_swallow_a_reply(policy, relay, attack, why):
    forwarded = []

    def tamper(direction, index, frame, session):
        if direction != "s2c" or index != 3:  # hello, ready, action 1, then action 2
            return frame
        out = {"repeat": session.s2c[2], "reflect": session.c2s[-1], "drop": None,
               "flip": flip(frame, b'"action": [0.02', 14, b"9")}[attack]  # fmt: skip
        forwarded.append(out)
        return out

    relay.tamper = tamper
    client = remote.RemotePolicy(*relay.address, TOKEN, timeout_s=0.5)
    assert_moved(client)
    assert_held(client, why)
    if attack == "flip":  # the altered reply is still well formed: only its signature gives it away
        assert header_of(forwarded[0])["action"][0] == 0.09
    relay.tamper = None
    assert_moved(client)  # a fresh session afterwards works
    assert policy.calls == 3


@pytest.mark.parametrize(
    ("find", "at", "to", "changed"),
    [
        (b'"gripper_threshold": 0.4', 23, b"9", {"gripper_threshold": 0.9}),
        (b'"axis_change": "landscape"', 16, b"L", {"axis_change": "Landscape"}),
    ],
)
def test_one_flipped_byte_of_the_policy_info_is_refused(policy, server, relay, find, at, to, changed):
    seen = []

    def tamper(direction, index, frame, session):
        if direction == "s2c" and index == 1:  # the ready message
            frame = flip(frame, find, at, to)
            seen.append(frame)
        return frame

    relay.tamper = tamper
    with pytest.raises(PolicyUnavailable, match="ready message, which carries the policy info, failed its check"):
        remote.RemotePolicy(*relay.address, TOKEN, timeout_s=1.0)
    tampered = header_of(seen[0])["policy"]  # a valid description, only not the one the server signed
    assert remote.policy_info(tampered) == {"axis_change": "landscape", "gripper_threshold": 0.4, **changed}
    eventually(lambda: len(relay.sessions[0].c2s) == 1)
    assert policy.calls == 0 and server.served == 0


def test_a_reconnect_to_a_server_with_another_policy_description_is_refused(policy, server, relay):
    other_policy = CountingPolicy("portrait", 0.6)
    other = remote.PolicyServer(other_policy, TOKEN).start()
    try:
        client = remote.RemotePolicy(*relay.address, TOKEN, timeout_s=1.0)
        assert_moved(client)
        relay.upstream = other.address
        relay.cut()
        assert_held(client, "connection closed")
        record = assert_held(client, "different policy", "portrait", "landscape", "restart robot-server")
        assert "0.6" in record.reason and (client.axis_change, client.gripper_threshold) == ("landscape", 0.4)
        assert other_policy.calls == 0
        relay.upstream = server.address
        assert_moved(client)  # the policy it started with, again
    finally:
        other.close()
    assert policy.calls == 2


# ---------------------------------------------------------------- trickle


def trickling_server(listener: socket.socket, handshake: bool, sent: list[int], stop: threading.Event) -> None:
    """A server that knows the token but sends its message one byte every 50 ms (the hello, or the action
    reply after a genuine handshake), so no single recv ever waits long."""
    conn, _ = listener.accept()
    with conn:
        try:
            if handshake:
                info = {"axis_change": "landscape", "gripper_threshold": 0.4}
                keys = remote.server_handshake(conn, TOKEN, info, time.monotonic() + LIMIT_S)
                header, _ = remote.recv_message(conn, key=keys.c2s, deadline=time.monotonic() + LIMIT_S)
                frame = remote.encode_message({"type": "action", "seq": header["seq"], "action": [0.0] * 7},
                                              key=keys.s2c)  # fmt: skip
            else:
                frame = remote.encode_message({"type": "hello", "version": remote.VERSION, "nonce": "ab" * 16})
            sent.append(len(frame))
            for i in range(len(frame)):
                if stop.wait(0.05):
                    return
                conn.sendall(frame[i : i + 1])
                sent.append(i + 1)
        except OSError:  # the client gave up and hung up
            pass


@pytest.fixture
def trickler():
    listener = socket.create_server(("127.0.0.1", 0))
    listener.settimeout(LIMIT_S)
    stop, sent, threads = threading.Event(), [], []

    def start(handshake: bool) -> tuple[str, int]:
        thread = threading.Thread(target=trickling_server, args=(listener, handshake, sent, stop), daemon=True)
        threads.append(thread)
        thread.start()
        return listener.getsockname()[:2]

    yield start, sent
    stop.set()
    for thread in threads:
        thread.join(LIMIT_S)
    listener.close()


def test_a_trickled_reply_is_abandoned_at_its_deadline_and_the_robot_holds(trickler):
    start, sent = trickler
    client = remote.RemotePolicy(*start(handshake=True), TOKEN, timeout_s=0.5)
    record = assert_held(client, "within 0.5 s", "not complete by its deadline")
    assert 0.45 <= record.seconds["act"] < 1.5  # one deadline for the reply, not one per byte (~7 s)
    length, got = sent[0], sent[-1]
    assert 3 <= got < length  # bytes kept coming, and the reply was still incomplete when the robot gave up


def test_a_trickled_hello_is_abandoned_at_the_connect_deadline(trickler):
    start, sent = trickler
    t0 = time.monotonic()
    with pytest.raises(PolicyUnavailable, match="not complete by its deadline"):
        remote.RemotePolicy(*start(handshake=False), TOKEN, connect_timeout_s=0.5)
    assert 0.45 <= time.monotonic() - t0 < 1.5 and sent[-1] < sent[0]


def test_a_client_trickling_its_handshake_cannot_hold_the_server(policy):
    server = remote.PolicyServer(policy, TOKEN, handshake_timeout_s=0.5).start()
    stop = threading.Event()

    def trickle():
        with socket.create_connection(server.address, timeout=LIMIT_S) as sock:
            read_frame(sock)
            for byte in remote.encode_message({"type": "auth", "version": remote.VERSION, "nonce": "cd" * 16}):
                if stop.wait(0.05):
                    return
                try:
                    sock.sendall(bytes([byte]))
                except OSError:
                    return

    thread = threading.Thread(target=trickle, daemon=True)
    try:
        thread.start()
        time.sleep(0.1)
        t0 = time.monotonic()
        client = remote.RemotePolicy(*server.address, TOKEN, timeout_s=1.0, connect_timeout_s=LIMIT_S)
        assert time.monotonic() - t0 < 2.0  # served once the trickler's handshake deadline passed, not after ~5 s
        assert_moved(client)
        client.close()
        assert any("not complete by its deadline" in r for r in server.refused)
    finally:
        stop.set()
        thread.join(LIMIT_S)
        server.close()
