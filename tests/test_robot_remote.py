"""Remote inference: actions round-trip; unauthenticated, malformed, oversized, replayed and slow traffic is
refused, and whatever the server does, the robot-side client only ever raises PolicyUnavailable."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from robot_server import remote
from robot_server.loop import PolicyUnavailable

TOKEN = "correct-horse-battery-staple-42"
RGB = np.zeros((120, 160, 3), np.uint8)
DEPTH = np.ones((192, 256), np.float32)


class EchoPolicy:
    """Stands in for policy.load(...): the action encodes what arrived, so the test sees the frames got through."""

    axis_change, gripper_threshold = "landscape", 0.4

    def __init__(self, delay: float = 0.0, action=None):
        self.delay, self.action = delay, action

    def act(self, rgb, depth=None):
        time.sleep(self.delay)
        if self.action is not None:
            return self.action
        return np.array([rgb.shape[0], rgb.shape[1], float(rgb.mean()), float(np.nanmean(depth)), 0, 0, 1.0])


@pytest.fixture
def server():
    s = remote.PolicyServer(EchoPolicy(), TOKEN).start()
    yield s
    s.close()


def test_actions_round_trip_and_the_policy_description_comes_along(server):
    host, port = server.address
    assert host == "127.0.0.1"  # localhost unless configured
    client = remote.RemotePolicy(host, port, TOKEN, timeout_s=2.0)
    assert (client.axis_change, client.gripper_threshold) == ("landscape", 0.4)
    rgb = RGB.copy()
    rgb[0, 0] = 255
    a = client.act(rgb, DEPTH * 2)
    np.testing.assert_allclose(a, [120, 160, rgb.mean(), 2.0, 0, 0, 1.0])
    assert client.act(RGB, DEPTH)[2] == 0.0 and server.served == 2
    client.close()


class RememberingPolicy(EchoPolicy):
    """A policy with a memory and a done head: progress counts the steps since its last reset."""

    done_threshold = 0.75

    def __init__(self):
        super().__init__()
        self.resets, self.steps, self.progress = 0, 0, None

    def reset(self):
        self.resets, self.steps = self.resets + 1, 0

    def act(self, rgb, depth=None):
        self.steps += 1
        self.progress = min(1.0, 0.25 * self.steps)
        return super().act(rgb, depth)


def test_a_remembering_policy_is_reset_and_its_done_head_comes_across():
    policy = RememberingPolicy()
    server = remote.PolicyServer(policy, TOKEN).start()
    try:
        client = remote.RemotePolicy(*server.address, TOKEN, timeout_s=2.0)
        assert client.done_threshold == 0.75 and policy.resets == 1  # a new session starts from nothing
        client.act(RGB, DEPTH)
        client.act(RGB, DEPTH)
        assert client.progress == 0.5
        client.reset()
        assert policy.resets == 2 and client.progress is None
        client.act(RGB, DEPTH)
        assert client.progress == 0.25  # counted from the reset
        client.close()
    finally:
        server.close()
    assert "done_threshold" not in remote.describe(EchoPolicy())
    with pytest.raises(remote.ProtocolError, match="done_threshold"):
        remote.policy_info({"axis_change": "landscape", "gripper_threshold": 0.5, "done_threshold": 2.0})


def test_a_token_is_required_and_must_be_long():
    with pytest.raises(ValueError, match="token"):
        remote.PolicyServer(EchoPolicy(), "short")
    with pytest.raises(ValueError, match="token"):
        remote.RemotePolicy("127.0.0.1", 1, token="")


def test_wrong_token_is_refused(server):
    with pytest.raises(PolicyUnavailable, match="refused|signature|closed"):
        remote.RemotePolicy(*server.address, "not-the-right-token-at-all", timeout_s=1.0)
    time.sleep(0.1)
    assert server.served == 0 and any("authenticate" in r for r in server.refused)


def _raw(server) -> socket.socket:
    sock = socket.create_connection(server.address, timeout=2.0)
    header, _ = remote.recv_message(sock)
    assert header["type"] == "hello" and len(header["nonce"]) == 32
    return sock


def _authenticated(server) -> tuple[socket.socket, remote.SessionKeys]:
    sock = socket.create_connection(server.address, timeout=2.0)
    keys, info = remote.client_handshake(sock, TOKEN, time.monotonic() + 2.0)
    assert info == {"axis_change": "landscape", "gripper_threshold": 0.4}
    return sock, keys


def _closed(sock: socket.socket) -> bool:
    try:
        return sock.recv(1) == b""
    except (ConnectionError, TimeoutError):
        return True


def test_garbage_and_oversized_frames_drop_the_connection(server):
    sock = _raw(server)
    sock.sendall(b"GET / HTTP/1.1\r\n\r\n")
    assert _closed(sock)
    sock = _raw(server)
    sock.sendall(remote.PREFIX.pack(b"DOBE", 100, 2**31, 32))  # claims 2 GB: refused before reading
    assert _closed(sock)
    sock = _raw(server)
    sock.sendall(remote.PREFIX.pack(b"DOBE", 2, 0, 7) + b"{}")  # a MAC length no key makes
    assert _closed(sock)
    time.sleep(0.1)
    refused = " | ".join(server.refused)
    assert "bad magic" in refused and "exceeds" in refused and "MAC length 7" in refused


def test_unsigned_misdirected_replayed_and_mistyped_requests_are_refused(server):
    sock, keys = _authenticated(server)
    remote.send_message(sock, {"type": "act", "seq": 1}, {"rgb": RGB, "depth": DEPTH})  # no signature
    assert _closed(sock)
    sock, keys = _authenticated(server)
    remote.send_message(sock, {"type": "act", "seq": 1}, {"rgb": RGB}, key=keys.s2c)  # the server's own key
    assert _closed(sock)
    sock, keys = _authenticated(server)
    remote.send_message(sock, {"type": "act", "seq": 5}, {"rgb": RGB, "depth": DEPTH}, key=keys.c2s)  # wrong sequence
    assert _closed(sock)
    sock, keys = _authenticated(server)
    remote.send_message(sock, {"type": "act", "seq": 1}, {"rgb": RGB.astype(np.float32), "depth": DEPTH}, key=keys.c2s)
    reply, _ = remote.recv_message(sock, key=keys.s2c)
    assert reply["type"] == "error" and reply["seq"] == 1 and "uint8" in reply["error"]
    remote.send_message(
        sock, {"type": "act", "seq": 2}, {"rgb": RGB.astype(np.int64)}, key=keys.c2s
    )  # dtype not allowed
    assert _closed(sock)
    time.sleep(0.1)
    assert server.served == 0
    refused = " | ".join(server.refused)
    assert "unsigned" in refused and "signature" in refused and "sequence 5, expected 1" in refused
    assert "dtype must be one of" in refused


def test_a_slow_policy_times_out_and_the_client_recovers():
    slow = remote.PolicyServer(EchoPolicy(delay=1.5), TOKEN).start()
    try:
        client = remote.RemotePolicy(*slow.address, TOKEN, timeout_s=0.2)
        t0 = time.monotonic()
        with pytest.raises(PolicyUnavailable, match="within 0.2 s"):
            client.act(RGB, DEPTH)
        assert time.monotonic() - t0 < 1.2  # gave up without waiting for the 1.5 s answer
        client.timeout_s = 2.0
        time.sleep(1.6)  # the server finishes the abandoned request, then sees the closed connection
        assert client.act(RGB, DEPTH).shape == (7,)  # reconnected with a fresh session
    finally:
        slow.close()


def test_a_hostile_server_can_only_make_the_client_give_up():
    """A server that answers with garbage, wrong shapes or a non-action: PolicyUnavailable, never an action."""
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    replies = [b"\x00" * 64, None]

    def serve():
        for reply in replies:
            conn, _ = listener.accept()
            with conn:
                if reply is None:  # a genuine handshake, then a 9-element "action" with a valid signature
                    info = {"axis_change": "landscape", "gripper_threshold": 0.5}
                    keys = remote.server_handshake(conn, TOKEN, info, time.monotonic() + 2.0)
                    header, _ = remote.recv_message(conn, key=keys.c2s)
                    remote.send_message(conn, {"type": "action", "seq": header["seq"], "action": [0.0] * 9},
                                        key=keys.s2c)  # fmt: skip
                    time.sleep(0.2)
                else:
                    conn.sendall(reply)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    with pytest.raises(PolicyUnavailable, match="bad magic"):
        remote.RemotePolicy("127.0.0.1", port, TOKEN, timeout_s=1.0)
    client = remote.RemotePolicy("127.0.0.1", port, TOKEN, timeout_s=1.0)
    with pytest.raises(PolicyUnavailable, match="malformed action"):
        client.act(RGB, DEPTH)
    thread.join(2)
    listener.close()
