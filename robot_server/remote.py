"""Remote inference: the policy on another computer (with a GPU), the robot loop on the Stretch.

Protocol over TCP, one request/response per step. Every message is a frame::

    b"DOBE" | u32 header length | u32 payload length | header (UTF-8 JSON) | payload (raw array bytes)

The header names each array (``{"name", "dtype", "shape"}``, dtypes uint8/float32 only) in payload order
and carries ``seq`` and ``mac``. No pickle or other code-executing format is ever decoded; sizes, dtypes,
shapes and types are checked before anything is used, and frames over ``max_message_bytes`` are refused
before they are read.

Authentication: the server opens with ``{"type": "hello", "nonce"}``; the client answers with
``HMAC-SHA256(token, nonce)``; both then sign every message with the session key
``HMAC(token, "session" + nonce)``, so the token never crosses the wire and a message cannot be forged or
replayed into another session. Messages are not encrypted: use it on the robot's own network or through an
SSH tunnel. The server listens on 127.0.0.1 unless told otherwise and will not start without a token.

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
import secrets
import socket
import struct
import threading
from dataclasses import dataclass

import numpy as np

from stick_data.contract import ACTION_DIM

from .loop import PolicyUnavailable

MAGIC = b"DOBE"
PREFIX = struct.Struct("!4sII")
VERSION = 1
DTYPES = {"uint8": np.uint8, "float32": np.float32}
MAX_HEADER_BYTES = 64 * 1024
MAX_MESSAGE_BYTES = 32 * 1024 * 1024  # a 1920x1440 RGB frame + depth fits with room to spare
MAX_SIDE = 4096
TOKEN_ENV = "DOBBE_POLICY_TOKEN"


class ProtocolError(ValueError):
    """A message that does not follow the protocol; the connection is dropped."""


class AuthError(ProtocolError):
    """Wrong or missing token."""


def resolve_token(token: str | None) -> str:
    """The shared secret: given, or from ``$DOBBE_POLICY_TOKEN``. At least 16 characters."""
    token = token or os.environ.get(TOKEN_ENV, "")
    if len(token) < 16:
        raise ValueError(f"a token of at least 16 characters is required (token=... or ${TOKEN_ENV}); "
                         f"make one with: python -c 'import secrets; print(secrets.token_urlsafe(24))'")  # fmt: skip
    return token


def _mac(key: bytes, header: dict, payload: bytes) -> str:
    body = json.dumps({k: v for k, v in header.items() if k != "mac"}, sort_keys=True).encode()
    return hmac.new(key, body + payload, hashlib.sha256).hexdigest()


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    chunks, got = [], 0
    while got < n:
        chunk = sock.recv(min(n - got, 1 << 20))
        if not chunk:
            raise ConnectionError("connection closed")
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def send_message(sock: socket.socket, header: dict, arrays: dict[str, np.ndarray] | None = None,
                 key: bytes | None = None) -> None:  # fmt: skip
    header = dict(header)
    payload = b""
    if arrays:
        header["arrays"] = [{"name": n, "dtype": str(a.dtype), "shape": list(a.shape)} for n, a in arrays.items()]
        payload = b"".join(np.ascontiguousarray(a).tobytes() for a in arrays.values())
    if key is not None:
        header["mac"] = _mac(key, header, payload)
    raw = json.dumps(header).encode()
    sock.sendall(PREFIX.pack(MAGIC, len(raw), len(payload)) + raw + payload)


def recv_message(sock: socket.socket, key: bytes | None = None,
                 max_bytes: int = MAX_MESSAGE_BYTES) -> tuple[dict, dict[str, np.ndarray]]:  # fmt: skip
    """One frame, validated: the size limits before reading, then JSON, the MAC, and the array table."""
    magic, header_len, payload_len = PREFIX.unpack(_recv_exact(sock, PREFIX.size))
    if magic != MAGIC:
        raise ProtocolError("not a dobbe policy message (bad magic)")
    if header_len > MAX_HEADER_BYTES or header_len + payload_len > max_bytes:
        raise ProtocolError(f"message of {header_len + payload_len} bytes exceeds the {max_bytes}-byte limit")
    try:
        header = json.loads(_recv_exact(sock, header_len))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ProtocolError(f"header is not JSON ({e})") from None
    if not isinstance(header, dict) or not isinstance(header.get("type"), str):
        raise ProtocolError("header must be a JSON object with a 'type'")
    payload = _recv_exact(sock, payload_len)
    if key is not None and not hmac.compare_digest(str(header.get("mac", "")), _mac(key, header, payload)):
        raise AuthError("message signature does not match (wrong token or tampered message)")
    return header, _arrays(header.get("arrays", []), payload)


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
                or not all(isinstance(s, int) and 0 < s <= MAX_SIDE for s in shape)):  # fmt: skip
            raise ProtocolError(f"array {name!r}: bad shape {shape!r}")
        n = math.prod(shape) * np.dtype(DTYPES[dtype]).itemsize
        if offset + n > len(payload):
            raise ProtocolError(f"array {name!r} runs past the payload")
        out[name] = np.frombuffer(payload, DTYPES[dtype], math.prod(shape), offset).reshape(shape)
        offset += n
    if offset != len(payload):
        raise ProtocolError(f"{len(payload) - offset} payload bytes not described by 'arrays'")
    return out


def _session_key(token: str, nonce: str) -> bytes:
    return hmac.new(token.encode(), b"session" + nonce.encode(), hashlib.sha256).digest()


def _proof(token: str, nonce: str) -> str:
    return hmac.new(token.encode(), nonce.encode(), hashlib.sha256).hexdigest()


# ---------------------------------------------------------------- server (the GPU computer)


@dataclass
class PolicyServer:
    """Serves ``policy.act`` to authenticated clients, one connection at a time."""

    policy: object  # policy.load(...) result
    token: str
    host: str = "127.0.0.1"
    port: int = 0  # 0: any free port (see ``address`` after ``start``)
    idle_timeout_s: float = 60.0
    max_message_bytes: int = MAX_MESSAGE_BYTES

    def __post_init__(self) -> None:
        self.token = resolve_token(self.token)
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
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
                try:
                    self._serve(conn)
                except (ProtocolError, ConnectionError, TimeoutError, OSError) as e:
                    self.refused.append(f"{type(e).__name__}: {e}")

    def _serve(self, conn: socket.socket) -> None:
        conn.settimeout(self.idle_timeout_s)
        nonce = secrets.token_hex(16)
        info = {"axis_change": self.policy.axis_change, "gripper_threshold": float(self.policy.gripper_threshold)}
        send_message(conn, {"type": "hello", "version": VERSION, "nonce": nonce, "policy": info})
        auth, _ = recv_message(conn, max_bytes=MAX_HEADER_BYTES)
        if auth.get("type") != "auth" or not hmac.compare_digest(str(auth.get("proof", "")), _proof(self.token, nonce)):
            send_message(conn, {"type": "error", "error": "unauthorized"})
            raise AuthError("client failed to authenticate")
        key = _session_key(self.token, nonce)
        send_message(conn, {"type": "ready", "seq": 0}, key=key)
        expected = 1
        while not self._stop.is_set():
            header, arrays = recv_message(conn, key=key, max_bytes=self.max_message_bytes)
            if header.get("seq") != expected:
                raise ProtocolError(f"sequence {header.get('seq')!r}, expected {expected} (replayed or lost message)")
            expected += 1
            if header["type"] == "bye":
                return
            if header["type"] != "act":
                raise ProtocolError(f"unknown request type {header['type']!r}")
            rgb, depth = arrays.get("rgb"), arrays.get("depth")
            problem = _check_observation(rgb, depth)
            if problem:
                send_message(conn, {"type": "error", "seq": header["seq"], "error": problem}, key=key)
                continue
            try:
                action = np.asarray(self.policy.act(rgb, depth), dtype=np.float64)
            except Exception as e:  # a bad observation must not take the server down
                send_message(conn, {"type": "error", "seq": header["seq"], "error": f"policy failed: {e}"}, key=key)
                continue
            send_message(conn, {"type": "action", "seq": header["seq"], "action": action.tolist()}, key=key)
            self.served += 1

    def close(self) -> None:
        self._stop.set()
        if self._sock is not None:
            self._sock.close()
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
    """``act`` over the network, with the same interface as ``policy.load(...)``; reconnects after failures."""

    def __init__(self, host: str, port: int, token: str | None = None, timeout_s: float = 1.0,
                 connect_timeout_s: float = 5.0):  # fmt: skip
        self.host, self.port, self.token = host, int(port), resolve_token(token)
        self.timeout_s, self.connect_timeout_s = timeout_s, connect_timeout_s
        self._sock: socket.socket | None = None
        self._key = b""
        self._seq = 0
        self.axis_change, self.gripper_threshold = self._connect()

    def _connect(self) -> tuple[str, float]:
        self._drop()
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout_s)
            hello, _ = recv_message(sock, max_bytes=MAX_HEADER_BYTES)
            if hello.get("type") != "hello" or not isinstance(hello.get("nonce"), str):
                raise ProtocolError(f"expected hello, got {hello.get('type')!r}")
            send_message(sock, {"type": "auth", "proof": _proof(self.token, hello["nonce"])})
            key = _session_key(self.token, hello["nonce"])
            ready, _ = recv_message(sock, key=key, max_bytes=MAX_HEADER_BYTES)
            if ready.get("type") != "ready":
                raise AuthError(f"server refused the connection: {ready.get('error', ready.get('type'))}")
            info = hello.get("policy", {})
            axis_change, threshold = info.get("axis_change"), info.get("gripper_threshold")
            if axis_change not in ("landscape", "portrait") or not isinstance(threshold, int | float):
                raise ProtocolError(f"bad policy description {info!r}")
        except (OSError, ProtocolError, ConnectionError) as e:
            raise PolicyUnavailable(f"policy server {self.host}:{self.port}: {e}") from e
        sock.settimeout(self.timeout_s)
        self._sock, self._key, self._seq = sock, key, 0
        return axis_change, float(threshold)

    def act(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
        if self._sock is None:
            self._connect()
        self._seq += 1
        arrays = {"rgb": np.ascontiguousarray(rgb, dtype=np.uint8)}
        if depth is not None:
            arrays["depth"] = np.ascontiguousarray(depth, dtype=np.float32)
        try:
            send_message(self._sock, {"type": "act", "seq": self._seq}, arrays, key=self._key)
            reply, _ = recv_message(self._sock, key=self._key, max_bytes=MAX_HEADER_BYTES)
        except (OSError, ProtocolError, ConnectionError) as e:
            self._drop()
            raise PolicyUnavailable(f"no action from {self.host}:{self.port} within {self.timeout_s} s ({e})") from e
        if reply.get("seq") != self._seq:
            self._drop()
            raise PolicyUnavailable(f"reply for step {reply.get('seq')!r}, expected {self._seq}")
        if reply.get("type") != "action":
            raise PolicyUnavailable(f"policy server error: {reply.get('error', reply.get('type'))}")
        action = reply.get("action")
        if (
            not isinstance(action, list)
            or len(action) != ACTION_DIM
            or not all(isinstance(v, int | float) for v in action)
        ):
            raise PolicyUnavailable(f"malformed action {action!r}")
        return np.asarray(action, dtype=np.float64)  # still checked by the safety layer (finite, size)

    def _drop(self) -> None:
        if self._sock is not None:
            try:
                self._sock.close()
            finally:
                self._sock = None

    def close(self) -> None:
        if self._sock is not None:
            try:
                self._seq += 1
                send_message(self._sock, {"type": "bye", "seq": self._seq}, key=self._key)
            except OSError:
                pass
        self._drop()
