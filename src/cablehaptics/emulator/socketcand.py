"""A CAN bus hub that speaks the socketcand protocol on 127.0.0.1, with emulated nodes on it.

socketcand (https://github.com/linux-can/socketcand) exposes a SocketCAN bus over TCP in an ASCII
protocol; python-can's ``socketcand`` interface is its client. This hub plays the daemon and the
bus at once, so that a controller in one process and emulated drives in another share a CAN bus
without root, kernel modules or vcan. The exchange with each client (exactly what python-can's
``can/interfaces/socketcand/socketcand.py`` expects):

=================================  =========================================================
server -> client on connect        ``< hi >``
client ``< open CHANNEL >``        ``< ok >`` (``< error ... >`` for another channel)
client ``< rawmode >``             ``< ok >``; from then on the client receives every frame
client ``< send ID LEN B0 B1 .. >``  a frame onto the bus (ID hex, 3 digits = 11-bit)
server ``< frame ID SEC.USEC DATA >``  a frame from the bus (DATA contiguous hex bytes)
client ``< echo >``                ``< echo >``
=================================  =========================================================

The bus: a frame sent by a client reaches every other client (as on a real bus; the sender does
not get its own frame back, like a SocketCAN socket without ``recv_own_msgs``) and every attached
node. A SYNC (COB-ID 0x080) first calls the step callback (the emulator steps its rig: the torques
of that period's RPDOs were applied when they arrived), then asks each node for its SYNC answer
(``on_sync``). Node replies go to every client. Nodes may have a ``tick(now)`` method, called at
least every ``tick_interval`` for their timers (heartbeat producer and consumer). Node replies
are not delivered to the other nodes.

If a node or the step callback raises, the hub stops serving, keeps the exception in
:attr:`SocketcandHub.error` and closes every connection (the controllers see the link drop).

Frames are :class:`CanFrame` tuples (python-can is not needed on this side). Fault injection:
:meth:`SocketcandHub.drop` loses the next ``n`` frames with a COB-ID, in either direction.

A client receives bus frames only once it is *live*: after it sent its first frame in raw mode,
or 0.2 s after its ``< rawmode >`` was answered. python-can reads the ``< ok >`` with one
``recv(256)`` and compares it whole, so no frame may follow the ``< ok >`` too closely.
"""

from __future__ import annotations

import selectors
import socket
import threading
import time
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol

__all__ = ["CanFrame", "CanNode", "SocketcandHub"]

_LIVE_AFTER = 0.2  # s after the rawmode answer at which a silent client starts to receive
_MAX_BACKLOG = 4 << 20  # bytes buffered for a client that does not read; beyond, frames drop


class CanFrame(NamedTuple):
    """One classical CAN frame.

    Attributes:
        cob_id: Identifier (11-bit, or 29-bit when ``extended``).
        data: 0..8 data bytes.
        extended: 29-bit identifier.
    """

    cob_id: int
    data: bytes = b""
    extended: bool = False


class CanNode(Protocol):
    """What the hub needs of an attached node (``tick`` is optional)."""

    def on_frame(self, frame: CanFrame) -> list[CanFrame]: ...

    def on_sync(self) -> list[CanFrame]: ...


class _Client:
    __slots__ = ("inbuf", "live_at", "outbuf", "peer", "sock", "stage")

    def __init__(self, sock: socket.socket, peer: Any) -> None:
        self.sock = sock
        self.inbuf = b""
        self.outbuf = bytearray()
        self.stage = 0  # 0: waiting for open, 1: waiting for rawmode, 2: raw
        self.live_at = float("inf")
        self.peer = peer


class SocketcandHub:
    """A socketcand-protocol server and CAN bus with emulated nodes.

    Args:
        host: Address to listen on (loopback by default; other addresses expose the bus).
        port: TCP port; 0 picks a free one (read :attr:`port` after :meth:`start`).
        channel: The bus name clients open (``< open can0 >``).
        on_sync: Called on every SYNC before the nodes answer it (the rig's step).
        on_nmt: Called as ``on_nmt(command, node_id)`` on every NMT frame before the nodes see
            it (0x81 = reset node: the emulator restarts its plant for a new session).
        tick_interval: Longest time between two ``tick`` calls of the nodes [s].
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 0,
        channel: str = "can0",
        *,
        on_sync: Callable[[], None] | None = None,
        on_nmt: Callable[[int, int], None] | None = None,
        tick_interval: float = 0.001,
    ) -> None:
        self.host = host
        self._port = int(port)
        self.channel = channel
        self.on_sync = on_sync
        self.on_nmt = on_nmt
        self.tick_interval = float(tick_interval)
        #: Held while frames are processed; hold it to change node state from another thread.
        self.lock = threading.RLock()
        self.nodes: list[Any] = []
        self._drops: dict[int, int] = {}
        self._clients: dict[int, _Client] = {}
        self._sel: selectors.BaseSelector | None = None
        self._listener: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._running = False
        self._wake_r: socket.socket | None = None
        self._wake_w: socket.socket | None = None
        self.stats = {"from_clients": 0, "to_clients": 0, "dropped": 0, "bad": 0, "syncs": 0}
        self.error: BaseException | None = None

    # ------------------------------------------------------------------ lifecycle
    @property
    def port(self) -> int:
        """The TCP port listened on."""
        return self._port

    @property
    def address(self) -> str:
        return f"{self.host}:{self._port}"

    @property
    def n_clients(self) -> int:
        return len(self._clients)

    def attach(self, node: Any) -> None:
        """Put a node on the bus (it sees client frames and answers SYNCs)."""
        with self.lock:
            self.nodes.append(node)

    def drop(self, cob_id: int, n: int = 1) -> None:
        """Lose the next ``n`` frames with this COB-ID (either direction); ``n < 0``: all."""
        with self.lock:
            self._drops[int(cob_id)] = int(n)

    def start(self) -> SocketcandHub:
        """Listen and serve in a daemon thread; returns self."""
        if self._running:
            return self
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind((self.host, self._port))
        listener.listen(8)
        listener.setblocking(False)
        self._port = listener.getsockname()[1]
        self._listener = listener
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        sel = self._sel = selectors.DefaultSelector()
        sel.register(listener, selectors.EVENT_READ, None)
        sel.register(self._wake_r, selectors.EVENT_READ, "wake")
        self._running = True
        self._thread = threading.Thread(target=self._serve, name="socketcand-hub", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Close every connection and the listener; idempotent."""
        if not self._running:
            return
        self._running = False
        if self._wake_w is not None:
            try:
                self._wake_w.send(b"x")
            except OSError:
                pass
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for c in list(self._clients.values()):
            self._close_client(c)
        for s in (self._listener, self._wake_r, self._wake_w):
            if s is not None:
                s.close()
        if self._sel is not None:
            self._sel.close()

    def __enter__(self) -> SocketcandHub:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def broadcast(self, frames: list[CanFrame]) -> None:
        """Put frames from the emulator side onto the bus (to every live client)."""
        with self.lock:
            self._to_clients(frames, None)

    # ------------------------------------------------------------------ serving
    def _serve(self) -> None:
        sel = self._sel
        assert sel is not None
        next_tick = time.monotonic()
        try:
            while self._running:
                timeout = max(0.0, next_tick - time.monotonic())
                for key, events in sel.select(timeout):
                    if key.data is None:
                        self._accept()
                    elif key.data == "wake":
                        try:
                            self._wake_r.recv(64)  # type: ignore[union-attr]
                        except OSError:
                            pass
                    else:
                        client = key.data
                        if events & selectors.EVENT_READ:
                            self._read(client)
                        if events & selectors.EVENT_WRITE and client.sock.fileno() >= 0:
                            self._flush(client)
                now = time.monotonic()
                if now >= next_tick:
                    self._tick(now)
                    next_tick = now + self.tick_interval
        except BaseException as exc:  # a node or the rig failed: the bus goes down, loudly
            self.error = exc
            self._running = False
            for client in list(self._clients.values()):
                self._close_client(client)  # clients see the link drop, not a silent bus

    def _accept(self) -> None:
        assert self._listener is not None and self._sel is not None
        try:
            sock, peer = self._listener.accept()
        except OSError:
            return
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.setblocking(False)
        client = _Client(sock, peer)
        self._clients[sock.fileno()] = client
        self._sel.register(sock, selectors.EVENT_READ, client)
        self._write(client, b"< hi >")

    def _close_client(self, client: _Client) -> None:
        fd = client.sock.fileno()
        if fd >= 0:
            try:
                assert self._sel is not None
                self._sel.unregister(client.sock)
            except (KeyError, ValueError, AssertionError):
                pass
            self._clients.pop(fd, None)
        try:
            client.sock.close()
        except OSError:
            pass

    def _read(self, client: _Client) -> None:
        try:
            chunk = client.sock.recv(65536)
        except BlockingIOError:
            return
        except OSError:
            chunk = b""
        if not chunk:
            self._close_client(client)
            return
        buf = client.inbuf + chunk
        frames: list[CanFrame] = []
        while True:
            start = buf.find(b"<")
            if start < 0:
                buf = b""
                break
            end = buf.find(b">", start)
            if end < 0:
                buf = buf[start:]
                if len(buf) > 256:  # no command is that long: garbage
                    buf = b""
                    self.stats["bad"] += 1
                break
            tokens = buf[start + 1 : end].split()
            buf = buf[end + 1 :]
            self._command(client, tokens, frames)
        client.inbuf = buf
        if frames:
            with self.lock:
                for frame in frames:
                    self._from_client(frame, client)

    def _command(self, client: _Client, tokens: list[bytes], frames: list[CanFrame]) -> None:
        if not tokens:
            self.stats["bad"] += 1
            self._write(client, b"< error empty command >")
            return
        cmd = tokens[0]
        if client.stage == 2 and cmd == b"send":
            frame = _parse_send(tokens)
            if frame is None:
                self.stats["bad"] += 1
                self._write(client, b"< error malformed send >")
                return
            if client.live_at > 0.0:
                client.live_at = 0.0
            frames.append(frame)
        elif cmd == b"open" and client.stage == 0:
            if len(tokens) == 2 and tokens[1].decode("ascii", "replace") == self.channel:
                client.stage = 1
                self._write(client, b"< ok >")
            else:
                self._write(client, b"< error could not open bus >")
        elif cmd == b"rawmode" and client.stage == 1:
            client.stage = 2
            self._write(client, b"< ok >")
            client.live_at = time.monotonic() + _LIVE_AFTER
        elif cmd == b"echo":
            self._write(client, b"< echo >")
        else:
            self.stats["bad"] += 1
            self._write(client, b"< error unknown command >")

    def _from_client(self, frame: CanFrame, sender: _Client) -> None:
        self.stats["from_clients"] += 1
        if self._dropped(frame):
            return
        self._to_clients([frame], sender)
        replies: list[CanFrame] = []
        if frame.cob_id == 0x080 and not frame.extended:
            self.stats["syncs"] += 1
            if self.on_sync is not None:
                self.on_sync()
            for node in self.nodes:
                replies.extend(node.on_sync())
        else:
            if frame.cob_id == 0x000 and not frame.extended and len(frame.data) == 2:
                if self.on_nmt is not None:
                    self.on_nmt(frame.data[0], frame.data[1])
            for node in self.nodes:
                replies.extend(node.on_frame(frame))
        if replies:
            self._to_clients([r for r in replies if not self._dropped(r)], None)

    def _tick(self, now: float) -> None:
        out: list[CanFrame] = []
        with self.lock:
            for node in self.nodes:
                tick = getattr(node, "tick", None)
                if tick is not None:
                    out.extend(tick(now))
            if out:
                self._to_clients([r for r in out if not self._dropped(r)], None)

    def _dropped(self, frame: CanFrame) -> bool:
        n = self._drops.get(frame.cob_id)
        if not n:
            return False
        if n > 0:
            self._drops[frame.cob_id] = n - 1
        self.stats["dropped"] += 1
        return True

    def _to_clients(self, frames: list[CanFrame], sender: _Client | None) -> None:
        if not frames:
            return
        stamp = time.time()
        sec = int(stamp)
        usec = int((stamp - sec) * 1e6)
        text = b"".join(_format_frame(f, sec, usec) for f in frames)
        now = time.monotonic()
        for client in list(self._clients.values()):
            if client is sender or client.stage != 2 or now < client.live_at:
                continue
            self.stats["to_clients"] += len(frames)
            self._write(client, text)

    def _write(self, client: _Client, data: bytes) -> None:
        if client.outbuf:
            if len(client.outbuf) < _MAX_BACKLOG:
                client.outbuf += data
            else:
                self.stats["dropped"] += 1
            return
        try:
            sent = client.sock.send(data)
        except BlockingIOError:
            sent = 0
        except OSError:
            return
        if sent < len(data):
            client.outbuf += data[sent:]
            try:
                assert self._sel is not None
                self._sel.modify(client.sock, selectors.EVENT_READ | selectors.EVENT_WRITE, client)
            except (KeyError, ValueError, AssertionError):
                pass

    def _flush(self, client: _Client) -> None:
        try:
            sent = client.sock.send(client.outbuf)
        except BlockingIOError:
            return
        except OSError:
            self._close_client(client)
            return
        del client.outbuf[:sent]
        if not client.outbuf:
            try:
                assert self._sel is not None
                self._sel.modify(client.sock, selectors.EVENT_READ, client)
            except (KeyError, ValueError, AssertionError):
                pass


def _format_frame(frame: CanFrame, sec: int, usec: int) -> bytes:
    ident = f"{frame.cob_id & 0x1FFFFFFF:08X}" if frame.extended else f"{frame.cob_id & 0x7FF:03X}"
    return f"< frame {ident} {sec}.{usec:06d} {frame.data.hex().upper()} >".encode("ascii")


def _parse_send(tokens: list[bytes]) -> CanFrame | None:
    """``send ID LEN B0 ..`` -> a frame, or None when malformed."""
    if len(tokens) < 3:
        return None
    ident, length, data = tokens[1], tokens[2], tokens[3:]
    try:
        cob_id = int(ident, 16)
        n = int(length, 16)
        payload = bytes(int(b, 16) for b in data)
    except ValueError:
        return None
    extended = len(ident) > 3
    if n != len(payload) or n > 8 or cob_id < 0 or cob_id > (0x1FFFFFFF if extended else 0x7FF):
        return None
    return CanFrame(cob_id, payload, extended)
