"""Remote inference: the policy on another computer (with a GPU), the robot loop on the Stretch.

Protocol over TCP, one request/response per step. Every message is a frame::

    b"DOBE" | u32 header length | u32 payload length | u8 MAC length (0 or 32) | header (UTF-8 JSON)
            | payload (raw array bytes) | MAC

The header names each array (``{"name", "dtype", "shape"}``, dtypes uint8/float32 only) in payload order.
The MAC is HMAC-SHA256 over every byte before it (prefix, header, payload) and is checked before the header
is parsed. No pickle or other code-executing format is ever decoded; sizes, dtypes, shapes and types are
checked before anything is used, and frames over ``max_message_bytes`` are refused before they are read.

A session, where both sides contribute a fresh random nonce::

    server -> client  hello  {version, nonce: server_nonce}                               unsigned
    client -> server  auth   {version, nonce: client_nonce}                               signed c2s
    server -> client  ready  {seq: 0, policy: {axis_change, gripper_threshold}}           signed s2c
                      (or error {error: "unauthorized"}, unsigned, and the server hangs up)
    client -> server  act    {seq: n} + rgb (+ depth)                                     signed c2s
    server -> client  action {seq: n, action} or error {seq: n, error}                    signed s2c
    client -> server  bye    {seq: n + 1}                                                 signed c2s

Each direction has its own key, ``HMAC(token, "c2s|" + client_nonce + "|" + server_nonce)`` and the same with
``"s2c"``, so the token never crosses the wire, a message recorded in one session fails the check in any
other (each side's nonce is new), and one side's message cannot be reflected back to it. Sequence numbers
are signed and must follow each other, so a message cannot be repeated or reordered within a session
either. The policy description (how the robot reads every action) comes in the signed ``ready``;
a client that reconnects refuses a server whose description changed. Each message the robot waits for has
one deadline for the whole message, however the bytes arrive.

Messages are not encrypted: use it on the robot's own network or through an SSH tunnel. The server listens
on 127.0.0.1 unless told otherwise and will not start without a token. What the token protects and what it
does not: docs/real-robot.md.

The robot side (``RemotePolicy``) never trusts the answer: a timeout, a closed connection or a malformed
reply raises ``PolicyUnavailable`` (the loop holds the robot), and the action still goes through every
safety limit of ``robot_server.safety``.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import os
import re
import secrets
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stick_data.contract import ACTION_DIM

from .loop import PolicyUnavailable

MAGIC = b"DOBE"
PREFIX = struct.Struct("!4sIIB")
MAC_BYTES = 32  # HMAC-SHA256
VERSION = 2
DTYPES = {"uint8": np.uint8, "float32": np.float32}
MAX_HEADER_BYTES = 64 * 1024
MAX_MESSAGE_BYTES = 32 * 1024 * 1024  # a 1920x1440 RGB frame + depth fits with room to spare
MAX_SIDE = 4096
TOKEN_ENV = "DOBBE_POLICY_TOKEN"
NONCE = re.compile(r"[0-9a-f]{32}")  # 16 random bytes in hex: no separator can hide inside one
POLICY_NAME = re.compile(r"[A-Za-z0-9_.-]{1,32}")


class ProtocolError(ValueError):
    """A message that does not follow the protocol; the connection is dropped."""


class AuthError(ProtocolError):
    """Wrong or missing token, or a message that is not from this session's peer."""


def resolve_token(token: str | None) -> str:
    """The shared secret: given, or from ``$DOBBE_POLICY_TOKEN``. At least 16 characters."""
    token = token or os.environ.get(TOKEN_ENV, "")
    if len(token) < 16:
        raise ValueError(f"a token of at least 16 characters is required (token=... or ${TOKEN_ENV}); "
                         f"make one with: python -c 'import secrets; print(secrets.token_urlsafe(24))'")  # fmt: skip
    return token


# ---------------------------------------------------------------- frames


def _mac(key: bytes, signed: bytes) -> bytes:
    return hmac.new(key, signed, hashlib.sha256).digest()


def encode_message(header: dict, arrays: dict[str, np.ndarray] | None = None, key: bytes | None = None) -> bytes:
    """One frame's bytes; signed when ``key`` is given."""
    header = dict(header)
    payload = b""
    if arrays:
        header["arrays"] = [{"name": n, "dtype": str(a.dtype), "shape": list(a.shape)} for n, a in arrays.items()]
        payload = b"".join(np.ascontiguousarray(a).tobytes() for a in arrays.values())
    raw = json.dumps(header).encode()
    signed = PREFIX.pack(MAGIC, len(raw), len(payload), 0 if key is None else MAC_BYTES) + raw + payload
    return signed if key is None else signed + _mac(key, signed)


def _time_left(deadline: float | None, sock: socket.socket) -> None:
    """Give the next socket call only what is left of the deadline, so a whole message shares one."""
    if deadline is None:
        return
    left = deadline - time.monotonic()
    if left <= 0:
        raise TimeoutError("deadline passed")
    sock.settimeout(left)


def send_message(sock: socket.socket, header: dict, arrays: dict[str, np.ndarray] | None = None,
                 key: bytes | None = None, deadline: float | None = None) -> None:  # fmt: skip
    frame = encode_message(header, arrays, key)
    _time_left(deadline, sock)
    sock.sendall(frame)  # the socket timeout bounds the whole sendall


def _recv_exact(sock: socket.socket, n: int, deadline: float | None = None) -> bytes:
    chunks, got = [], 0
    while got < n:
        try:
            _time_left(deadline, sock)
            chunk = sock.recv(min(n - got, 1 << 20))
        except TimeoutError:
            if deadline is None:
                raise
            raise TimeoutError(f"message not complete by its deadline ({got} of {n} bytes arrived)") from None
        if not chunk:
            raise ConnectionError("connection closed")
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


@dataclass(frozen=True)
class Frame:
    """One frame as read, before anything in it is believed."""

    signed: bytes  # prefix + header + payload: what the MAC covers
    header_len: int
    mac: bytes

    @property
    def payload(self) -> bytes:
        return self.signed[PREFIX.size + self.header_len :]

    def verify(self, key: bytes) -> None:
        if not self.mac:
            raise AuthError("unsigned message where a signed one is required")
        if not hmac.compare_digest(self.mac, _mac(key, self.signed)):
            raise AuthError("message signature does not match (wrong token, or a message altered in transit, "
                            "replayed from another session or sent back the wrong way)")  # fmt: skip

    def header(self) -> dict:
        try:
            header = json.loads(self.signed[PREFIX.size : PREFIX.size + self.header_len])
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ProtocolError(f"header is not JSON ({e})") from None
        if not isinstance(header, dict) or not isinstance(header.get("type"), str):
            raise ProtocolError("header must be a JSON object with a 'type'")
        return header


def read_frame(sock: socket.socket, max_bytes: int = MAX_MESSAGE_BYTES, deadline: float | None = None) -> Frame:
    """One frame's bytes, the size limits checked before the body is read."""
    prefix = _recv_exact(sock, PREFIX.size, deadline)
    magic, header_len, payload_len, mac_len = PREFIX.unpack(prefix)
    if magic != MAGIC:
        raise ProtocolError("not a dobbe policy message (bad magic)")
    if mac_len not in (0, MAC_BYTES):
        raise ProtocolError(f"MAC length {mac_len}, expected 0 or {MAC_BYTES}")
    if header_len > MAX_HEADER_BYTES or header_len + payload_len > max_bytes:
        raise ProtocolError(f"message of {header_len + payload_len} bytes exceeds the {max_bytes}-byte limit")
    body = _recv_exact(sock, header_len + payload_len, deadline)
    return Frame(prefix + body, header_len, _recv_exact(sock, mac_len, deadline))


def recv_message(sock: socket.socket, key: bytes | None = None, max_bytes: int = MAX_MESSAGE_BYTES,
                 deadline: float | None = None) -> tuple[dict, dict[str, np.ndarray]]:  # fmt: skip
    """One frame, validated: the size limits before reading, the MAC (when ``key``) before parsing, then
    JSON and the array table. Without ``key`` only unsigned frames are accepted."""
    frame = read_frame(sock, max_bytes, deadline)
    if key is not None:
        frame.verify(key)
    elif frame.mac:
        raise ProtocolError("a signed message before the session keys exist")
    header = frame.header()
    return header, _arrays(header.get("arrays", []), frame.payload)


def _arrays(table: object, payload: bytes) -> dict[str, np.ndarray]:
    if not isinstance(table, list):
        raise ProtocolError("'arrays' must be a list")
    out, offset = {}, 0
    for entry in table:
        if not isinstance(entry, dict) or set(entry) != {"name", "dtype", "shape"}:
            raise ProtocolError(f"bad array entry {entry!r}")
        name, dtype, shape = entry["name"], entry["dtype"], entry["shape"]
        if not isinstance(name, str) or dtype not in DTYPES:
            raise ProtocolError(f"array {name!r}: dtype must be one of {sorted(DTYPES)}, got {dtype!r}")
        if (not isinstance(shape, list) or not 1 <= len(shape) <= 3
                or not all(type(s) is int and 0 < s <= MAX_SIDE for s in shape)):  # fmt: skip
            raise ProtocolError(f"array {name!r}: bad shape {shape!r}")
        n = math.prod(shape) * np.dtype(DTYPES[dtype]).itemsize
        if offset + n > len(payload):
            raise ProtocolError(f"array {name!r} runs past the payload")
        out[name] = np.frombuffer(payload, DTYPES[dtype], math.prod(shape), offset).reshape(shape)
        offset += n
    if offset != len(payload):
        raise ProtocolError(f"{len(payload) - offset} payload bytes not described by 'arrays'")
    return out


# ---------------------------------------------------------------- the handshake, shared by both sides


@dataclass(frozen=True)
class SessionKeys:
    c2s: bytes  # signs what the client (the robot) sends
    s2c: bytes  # signs what the server (the policy) sends

    @classmethod
    def derive(cls, token: str, client_nonce: str, server_nonce: str) -> SessionKeys:
        def key(direction: str) -> bytes:
            info = f"{direction}|{client_nonce}|{server_nonce}".encode()
            return hmac.new(token.encode(), info, hashlib.sha256).digest()

        return cls(key("c2s"), key("s2c"))


def _nonce(value: object, whose: str) -> str:
    if not isinstance(value, str) or not NONCE.fullmatch(value):
        raise ProtocolError(f"{whose} nonce must be 32 lowercase hex digits, got {value!r}")
    return value


def _is_seq(value: object, expected: int) -> bool:
    return type(value) is int and value == expected  # not True, not 1.0


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_probability(value: object) -> bool:
    return _is_number(value) and 0.0 <= value <= 1.0


def policy_info(info: object) -> dict:
    """The policy description the robot reads every action with, validated as opaque values: its axis change and
    gripper threshold, and the done threshold of a policy with a done head."""
    required, optional = {"axis_change", "gripper_threshold"}, {"done_threshold"}
    if not isinstance(info, dict) or not required <= set(info) <= required | optional:
        raise ProtocolError(f"policy info must have axis_change and gripper_threshold (and maybe done_threshold), "
                            f"got {info!r}")  # fmt: skip
    axis_change, threshold = info["axis_change"], info["gripper_threshold"]
    if not isinstance(axis_change, str) or not POLICY_NAME.fullmatch(axis_change):
        raise ProtocolError(f"policy info: axis_change must be a short name, got {axis_change!r}")
    if not _is_number(threshold) or not math.isfinite(threshold):
        raise ProtocolError(f"policy info: gripper_threshold must be a finite number, got {threshold!r}")
    checked = {"axis_change": axis_change, "gripper_threshold": float(threshold)}
    if "done_threshold" in info:
        if not _is_probability(info["done_threshold"]):
            raise ProtocolError(f"policy info: done_threshold must be in [0, 1], got {info['done_threshold']!r}")
        checked["done_threshold"] = float(info["done_threshold"])
    return checked


def describe(policy: object) -> dict:
    """What a server announces about ``policy`` (a ``policy.load(...)`` result)."""
    info = {"axis_change": getattr(policy, "axis_change", None),
            "gripper_threshold": getattr(policy, "gripper_threshold", None)}  # fmt: skip
    if getattr(policy, "done_threshold", None) is not None:
        info["done_threshold"] = policy.done_threshold
    return policy_info(info)


def server_handshake(conn: socket.socket, token: str, info: dict, deadline: float,
                     authenticated: Callable[[], None] = lambda: None) -> SessionKeys:  # fmt: skip
    """hello -> auth (checked) -> ``authenticated()`` -> signed ready carrying ``info``; the whole exchange by
    ``deadline``. What ``authenticated`` does is done before the client hears that the session is ready."""
    server_nonce = secrets.token_hex(16)
    send_message(conn, {"type": "hello", "version": VERSION, "nonce": server_nonce}, deadline=deadline)
    frame = read_frame(conn, MAX_HEADER_BYTES, deadline)
    auth = frame.header()  # read unverified only to learn the client's nonce; verified right below
    if auth.get("type") != "auth" or auth.get("version") != VERSION:
        raise ProtocolError(f"expected auth for version {VERSION}, got {auth.get('type')!r} {auth.get('version')!r}")
    keys = SessionKeys.derive(token, _nonce(auth.get("nonce"), "client"), server_nonce)
    try:
        frame.verify(keys.c2s)
    except AuthError:
        send_message(conn, {"type": "error", "error": "unauthorized"}, deadline=deadline)
        raise AuthError("client failed to authenticate") from None
    authenticated()
    send_message(conn, {"type": "ready", "seq": 0, "policy": info}, key=keys.s2c, deadline=deadline)
    return keys


def client_handshake(sock: socket.socket, token: str, deadline: float) -> tuple[SessionKeys, dict]:
    """Reads hello, sends a signed auth with a fresh nonce, and returns the keys and the signed policy info."""
    hello, _ = recv_message(sock, max_bytes=MAX_HEADER_BYTES, deadline=deadline)
    if hello.get("type") != "hello":
        raise ProtocolError(f"expected hello, got {hello.get('type')!r}")
    if hello.get("version") != VERSION:
        raise ProtocolError(f"server speaks protocol version {hello.get('version')!r}, this robot {VERSION}")
    client_nonce = secrets.token_hex(16)
    keys = SessionKeys.derive(token, client_nonce, _nonce(hello.get("nonce"), "server"))
    send_message(sock, {"type": "auth", "version": VERSION, "nonce": client_nonce}, key=keys.c2s, deadline=deadline)
    ready = _recv_ready(sock, keys.s2c, deadline)
    return keys, policy_info(ready.get("policy"))


def _recv_ready(sock: socket.socket, key: bytes, deadline: float) -> dict:
    frame = read_frame(sock, MAX_HEADER_BYTES, deadline)
    if not frame.mac and frame.header().get("type") == "error":  # unsigned, so only ever a refusal
        raise AuthError(f"server refused the connection: {frame.header().get('error')!r} (wrong token?)")
    try:
        frame.verify(key)
    except AuthError as e:
        raise AuthError(f"the server's ready message, which carries the policy info, failed its check: {e}") from None
    ready = frame.header()
    if ready.get("type") != "ready" or not _is_seq(ready.get("seq"), 0):
        raise ProtocolError(f"expected ready with seq 0, got {ready.get('type')!r} seq {ready.get('seq')!r}")
    return ready


# ---------------------------------------------------------------- server (the GPU computer)


@dataclass
class PolicyServer:
    """Serves ``policy.act`` to authenticated clients, one connection at a time."""

    policy: object  # policy.load(...) result
    token: str
    host: str = "127.0.0.1"
    port: int = 0  # 0: any free port (see ``address`` after ``start``)
    idle_timeout_s: float = 60.0  # the most a request, all of it, may take to arrive
    max_message_bytes: int = MAX_MESSAGE_BYTES
    handshake_timeout_s: float = 5.0  # the whole handshake; a silent or trickling peer is dropped after it

    def __post_init__(self) -> None:
        self.token = resolve_token(self.token)
        try:
            describe(self.policy)
        except ProtocolError as e:
            raise ValueError(f"cannot serve this policy: {e}") from None
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._conn: socket.socket | None = None
        self._stop = threading.Event()
        self.served = 0
        self.refused: list[str] = []  # why connections were dropped, for logs and tests

    @property
    def address(self) -> tuple[str, int]:
        assert self._sock is not None, "start() first"
        return self._sock.getsockname()[:2]

    def start(self) -> PolicyServer:
        self._sock = socket.create_server((self.host, self.port))
        self._sock.settimeout(0.2)
        self._thread = threading.Thread(target=self.serve_forever, daemon=True)
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                break
            with conn:
                self._conn = conn
                try:
                    self._serve(conn)
                except (ValueError, OSError) as e:  # ProtocolError, ConnectionError and TimeoutError among them
                    if not self._stop.is_set():
                        self.refused.append(f"{type(e).__name__}: {e}")
                finally:
                    self._conn = None

    def _serve(self, conn: socket.socket) -> None:
        deadline = time.monotonic() + self.handshake_timeout_s
        # a new session is a new robot run: no memory of the last one's frames, and only for a client with the token
        keys = server_handshake(conn, self.token, describe(self.policy), deadline, authenticated=self._reset_policy)
        expected = 1
        while not self._stop.is_set():
            deadline = time.monotonic() + self.idle_timeout_s
            header, arrays = recv_message(conn, key=keys.c2s, max_bytes=self.max_message_bytes, deadline=deadline)
            if not _is_seq(header.get("seq"), expected):
                raise ProtocolError(f"sequence {header.get('seq')!r}, expected {expected} (replayed or lost message)")
            expected += 1
            if header["type"] == "bye":
                return
            if header["type"] == "reset":
                self._reset_policy()
                reply = {"type": "reset", "seq": header["seq"]}
            elif header["type"] == "act":
                reply = self._answer(header["seq"], arrays)
            else:
                raise ProtocolError(f"unknown request type {header['type']!r}")
            send_message(conn, reply, key=keys.s2c, deadline=time.monotonic() + self.idle_timeout_s)

    def _answer(self, seq: int, arrays: dict[str, np.ndarray]) -> dict:
        rgb, depth = arrays.get("rgb"), arrays.get("depth")
        problem = _check_observation(rgb, depth)
        if problem:
            return {"type": "error", "seq": seq, "error": problem}
        try:
            action = np.asarray(self.policy.act(rgb, depth), dtype=np.float64)
        except Exception as e:  # a bad observation must not take the server down
            return {"type": "error", "seq": seq, "error": f"policy failed: {e}"}
        self.served += 1
        reply = {"type": "action", "seq": seq, "action": action.tolist()}
        progress = getattr(self.policy, "progress", None)
        if progress is not None:
            reply["progress"] = float(progress)
        return reply

    def _reset_policy(self) -> None:
        reset = getattr(self.policy, "reset", None)
        if reset is not None:
            reset()

    def close(self) -> None:
        self._stop.set()
        if self._sock is not None:
            self._sock.close()
        conn = self._conn
        if conn is not None:  # wakes the connection's thread from its wait for the next request
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        if self._thread is not None:
            self._thread.join(timeout=2.0)


def _check_observation(rgb: np.ndarray | None, depth: np.ndarray | None) -> str | None:
    if rgb is None or rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        return "rgb must be a uint8 (h, w, 3) array"
    if depth is not None and (depth.dtype != np.float32 or depth.ndim != 2):
        return "depth must be a float32 (h, w) array"
    return None


# ---------------------------------------------------------------- client (the robot)


class RemotePolicy:
    """``act`` over the network, with the same interface as ``policy.load(...)``; reconnects after failures,
    but only to a server that describes the same policy as the first one did."""

    def __init__(self, host: str, port: int, token: str | None = None, timeout_s: float = 1.0,
                 connect_timeout_s: float = 5.0):  # fmt: skip
        self.host, self.port, self.token = host, int(port), resolve_token(token)
        self.timeout_s, self.connect_timeout_s = timeout_s, connect_timeout_s
        self._sock: socket.socket | None = None
        self._keys: SessionKeys | None = None
        self._seq = 0
        self._info: dict | None = None  # the policy description of the first session; every later one must match
        self.progress: float | None = None  # the server's done probability for the last action
        self.axis_change, self.gripper_threshold = self._connect()
        self.done_threshold = self._info.get("done_threshold")  # None: the policy has no done head

    @property
    def _where(self) -> str:
        return f"{self.host}:{self.port}"

    def _connect(self) -> tuple[str, float]:
        """A new session (one deadline for the whole handshake); ``PolicyUnavailable`` if there is none."""
        self._drop()
        deadline = time.monotonic() + self.connect_timeout_s
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout_s)
        except OSError as e:
            raise PolicyUnavailable(f"policy server {self._where}: {e}") from e
        try:
            keys, info = client_handshake(sock, self.token, deadline)
            self._same_policy(info)
        except (OSError, ValueError) as e:  # ProtocolError among them
            sock.close()
            raise PolicyUnavailable(f"policy server {self._where}: {e}") from e
        sock.settimeout(self.timeout_s)
        self._sock, self._keys, self._seq, self._info = sock, keys, 0, info
        return info["axis_change"], info["gripper_threshold"]

    def _same_policy(self, info: dict) -> None:
        if self._info is not None and info != self._info:
            raise ProtocolError(f"the server now describes a different policy ({info}, this robot started with "
                                f"{self._info}); refused, because every action would be read the wrong way: "
                                f"restart robot-server to use the new policy")  # fmt: skip

    def reset(self) -> None:
        """Ask the server to forget the last episode's frames. Without an answer the session is dropped: the next
        ``act`` opens a new one, and the server resets its policy for every new session."""
        self.progress = None
        if self._sock is None:
            return
        self._seq += 1
        deadline = time.monotonic() + self.timeout_s
        try:
            send_message(self._sock, {"type": "reset", "seq": self._seq}, key=self._keys.c2s, deadline=deadline)
            reply, _ = recv_message(self._sock, key=self._keys.s2c, max_bytes=MAX_HEADER_BYTES, deadline=deadline)
        except (OSError, ProtocolError):  # TimeoutError among them
            self._drop()
            return
        if reply.get("type") != "reset" or not _is_seq(reply.get("seq"), self._seq):
            self._drop()

    def act(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
        if self._sock is None:
            self._connect()
        self._seq += 1
        arrays = {"rgb": np.ascontiguousarray(rgb, dtype=np.uint8)}
        if depth is not None:
            arrays["depth"] = np.ascontiguousarray(depth, dtype=np.float32)
        deadline = time.monotonic() + self.timeout_s  # for the request and the whole reply together
        try:
            send_message(self._sock, {"type": "act", "seq": self._seq}, arrays, key=self._keys.c2s, deadline=deadline)
            reply, _ = recv_message(self._sock, key=self._keys.s2c, max_bytes=MAX_HEADER_BYTES, deadline=deadline)
        except TimeoutError as e:
            self._drop()
            raise PolicyUnavailable(f"no action from {self._where} within {self.timeout_s} s ({e})") from e
        except (OSError, ProtocolError) as e:
            self._drop()
            raise PolicyUnavailable(f"no action from {self._where}: {e}") from e
        return self._action(reply)

    def _action(self, reply: dict) -> np.ndarray:
        if not _is_seq(reply.get("seq"), self._seq):
            self._drop()
            raise PolicyUnavailable(f"reply for step {reply.get('seq')!r}, expected {self._seq}")
        if reply.get("type") == "error":
            raise PolicyUnavailable(f"policy server error: {reply.get('error')!r}")
        if reply.get("type") != "action":
            self._drop()
            raise PolicyUnavailable(f"unexpected reply {reply.get('type')!r}")
        action = reply.get("action")
        if not isinstance(action, list) or len(action) != ACTION_DIM or not all(map(_is_number, action)):
            raise PolicyUnavailable(f"malformed action {action!r}")
        progress = reply.get("progress")
        if progress is not None and not _is_probability(progress):
            raise PolicyUnavailable(f"malformed done probability {progress!r}")
        self.progress = None if progress is None else float(progress)
        return np.asarray(action, dtype=np.float64)  # still checked by the safety layer (finite, size)

    def _drop(self) -> None:
        if self._sock is not None:
            try:
                self._sock.close()
            finally:
                self._sock, self._keys = None, None

    def close(self) -> None:
        if self._sock is not None:
            try:
                self._seq += 1
                deadline = time.monotonic() + min(self.timeout_s, 1.0)
                send_message(self._sock, {"type": "bye", "seq": self._seq}, key=self._keys.c2s, deadline=deadline)
            except OSError:
                pass
        self._drop()
