"""A lean client of socketcand's raw mode, as a python-can bus with a fast path for the cyclic
exchange.

socketcand (https://github.com/linux-can/socketcand) serves a SocketCAN bus over TCP in an
ASCII protocol. The client's side of raw mode:

=================================  =========================================================
server on connect                  ``< hi >``
client ``< open CHANNEL >``        server ``< ok >``
client ``< rawmode >``             server ``< ok >``; then every bus frame as below
client ``< send ID LEN B0 B1 .. >``  one frame onto the bus (ID hex: 3 digits 11-bit, 8 digits
                                   29-bit; LEN and the bytes hex); several in one write
server ``< frame ID SEC.USEC DATA >``  one frame from the bus (DATA contiguous hex, may be empty)
server ``< error ... >``           an error frame
=================================  =========================================================

:class:`SocketcandBus` is a :class:`can.BusABC`, so that canopen's SDO, NMT and notifier work
on it as on python-can's own ``socketcand`` interface, and adds what the 1 kHz exchange needs:
:meth:`SocketcandBus.send_text` (a period's frames in one write) and
:meth:`SocketcandBus.read_frames` (every complete frame that has arrived, as ``(id, data)``
pairs, parsed in one pass without a :class:`can.Message` per frame). python-can's client does,
per received frame, a ``select``, a ``TCP_QUICKACK`` ``setsockopt``, a debug message formatted
whether logged or not and a :class:`can.Message`; with ``TCP_NODELAY`` set the quick ACK gains
nothing (a sender without Nagle's algorithm does not wait for ACKs), so this client sets only
``TCP_NODELAY``. The two share one receive buffer: frames read by one are not lost to the
other when the driver hands the bus between canopen's notifier and its cyclic exchange.

Errors: a closed connection or an unreadable message raises :class:`can.CanOperationError`
(the drivers turn it into their own ``DriverIOError``); a bad handshake raises
:class:`can.CanInitializationError`.

This module imports python-can; it is imported only by :func:`.canbus.open_bus`.
"""

from __future__ import annotations

import select
import socket
import time
from collections import deque
from typing import Any

import can

__all__ = ["SocketcandBus", "parse_frames"]

#: A 29-bit identifier is returned by :meth:`SocketcandBus.read_frames` with this bit set (so
#: that it never equals an 11-bit CANopen COB-ID).
EXTENDED = 1 << 29
#: An error frame is returned by :meth:`SocketcandBus.read_frames` with this identifier.
ERROR_FRAME = 1 << 30


def parse_frames(text: str, out: Any) -> str:
    """Append every complete frame of ``text`` to ``out`` as ``(id, data)`` (``id`` with
    :data:`EXTENDED` set for a 29-bit one, :data:`ERROR_FRAME` for an error frame; ``data``
    bytes); other complete messages are skipped. Returns the incomplete rest of ``text``.

    Raises:
        can.CanOperationError: A ``< frame >`` whose identifier or data is not hexadecimal,
            or more than 8 data bytes.
    """
    end = text.rfind(">")
    if end < 0:
        if len(text) > 4096:
            raise can.CanOperationError(f"socketcand: no message end in {text[:60]!r}...")
        return text
    append = out.append
    for piece in text[:end].split(">"):
        fields = piece.split()
        if not fields:
            continue
        if fields[0] != "<" or len(fields) < 2:
            raise can.CanOperationError(f"socketcand: malformed message {piece!r}>")
        kind = fields[1]
        if kind == "frame":
            try:
                ident = fields[2]
                cob = int(ident, 16)
                data = bytes.fromhex(fields[4]) if len(fields) > 4 else b""
            except (ValueError, IndexError):  # IndexError: "< frame >", no identifier
                raise can.CanOperationError(
                    f"socketcand: malformed frame {piece!r}>") from None
            if len(data) > 8 or len(fields) > 5 or not 0 <= cob < EXTENDED:
                raise can.CanOperationError(f"socketcand: malformed frame {piece!r}>")
            append((cob | EXTENDED if len(ident) != 3 else cob, data))
        elif kind == "error":
            append((ERROR_FRAME, b""))
    return text[end + 1:]


class SocketcandBus(can.BusABC):
    """A CAN bus served by socketcand at ``host:port``, channel ``channel`` (raw mode).

    Args:
        channel: The bus the server exposes (``"can0"``).
        host, port: The server.
        timeout: Longest wait for the connection and each handshake answer [s].

    Raises:
        OSError: The server cannot be reached.
        can.CanInitializationError: The handshake failed.
    """

    def __init__(self, channel: str, host: str, port: int, *, timeout: float = 2.0,
                 can_filters: Any = None, **kwargs: Any) -> None:
        self._sock = socket.create_connection((host, port), timeout=timeout)
        self._buf = ""
        self._frames: deque[tuple[int, bytes]] = deque()
        #: The period's frames are written as bytes the codec formatted (``True``, the
        #: default, :meth:`send_bytes`) or as text encoded here (``False``, the former route,
        #: kept for the benchmark's A/B). The same bytes reach the wire either way.
        self.fast = True
        try:
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._expect("< hi >", timeout)
            self.send_text(f"< open {channel} >")
            self._expect("< ok >", timeout)
            self.send_text("< rawmode >")
            self._expect("< ok >", timeout)
            self._sock.settimeout(None)
        except BaseException:
            self._sock.close()
            raise
        self.channel = channel
        self.channel_info = f"socketcand {host}:{port} {channel}"
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    def _expect(self, message: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while ">" not in self._buf:
            if time.monotonic() > deadline:
                raise can.CanInitializationError(f"socketcand: no {message!r} in {timeout:g} s")
            data = self._sock.recv(4096)
            if not data:
                raise can.CanInitializationError(f"socketcand: closed before {message!r}")
            self._buf += data.decode("ascii", "replace")
        head, _, self._buf = self._buf.partition(">")
        if " ".join((head + ">").split()) != message:
            raise can.CanInitializationError(f"socketcand: expected {message!r}, got "
                                             f"{head.strip() + ' >'!r}")

    # ---------------------------------------------------------------- the fast path
    def send_text(self, text: str) -> None:
        """Write socketcand commands (one or several ``< send ... >``) in one TCP write.

        Raises:
            can.CanOperationError: The connection failed.
        """
        try:
            self._sock.sendall(text.encode("ascii"))
        except OSError as exc:
            raise can.CanOperationError(f"socketcand: send failed ({exc})") from exc

    def send_bytes(self, data: bytes) -> None:
        """:meth:`send_text` of commands already encoded as ASCII bytes (no encoding pass).

        Raises:
            can.CanOperationError: The connection failed.
        """
        try:
            self._sock.sendall(data)
        except OSError as exc:
            raise can.CanOperationError(f"socketcand: send failed ({exc})") from exc

    def read_frames(self, timeout: float | None) -> list[tuple[int, bytes]]:
        """Every complete frame received and not yet taken, as ``(id, data)`` (see
        :func:`parse_frames`); waits up to ``timeout`` [s] (``None``: forever) when there is
        none, and returns ``[]`` if none came.

        Raises:
            can.CanOperationError: The connection closed or failed, or a malformed message.
        """
        out: list[tuple[int, bytes]] = []
        if self._frames:
            out.extend(self._frames)
            self._frames.clear()
        sock = self._sock
        while True:
            try:
                data = sock.recv(65536, socket.MSG_DONTWAIT)
            except BlockingIOError:
                if out:
                    return out
                try:
                    ready = select.select((sock,), (), (), timeout)[0]
                except (OSError, ValueError) as exc:
                    raise can.CanOperationError(f"socketcand: receive failed ({exc})") from exc
                if not ready:
                    return out
                timeout = 0.0
                continue
            except OSError as exc:
                raise can.CanOperationError(f"socketcand: receive failed ({exc})") from exc
            if not data:
                raise can.CanOperationError("socketcand: the server closed the connection")
            try:
                text = data.decode("ascii")
            except UnicodeDecodeError:
                raise can.CanOperationError(
                    f"socketcand: non-ASCII data {data[:40]!r}") from None
            self._buf = parse_frames(self._buf + text, out)
            if out:
                return out

    # ---------------------------------------------------------------- python-can's interface
    def _recv_internal(self, timeout: float | None) -> tuple[Any, bool]:
        if not self._frames:
            self._frames.extend(self.read_frames(timeout))
            if not self._frames:
                return None, False
        ident, data = self._frames.popleft()
        if ident == ERROR_FRAME:
            return can.Message(is_error_frame=True, data=b"\0", is_extended_id=True,
                               channel=self.channel, is_rx=True), False
        ext = bool(ident & EXTENDED)
        return can.Message(arbitration_id=ident & 0x1FFFFFFF, data=data, is_extended_id=ext,
                           channel=self.channel, is_rx=True), False

    def send(self, msg: Any, timeout: float | None = None) -> None:
        """Transmit one frame (``timeout`` is ignored)."""
        if msg.is_extended_id:
            ident = f"{msg.arbitration_id & 0x1FFFFFFF:08X}"
        else:
            ident = f"{msg.arbitration_id & 0x7FF:03X}"
        data = bytes(msg.data[:msg.dlc])
        self.send_text(f"< send {ident} {len(data):X} {' '.join(f'{b:x}' for b in data)} >")

    def shutdown(self) -> None:
        """Close the connection gracefully: end the sending side (the server reads every
        frame sent before the end), read what the server still sends until it closes too
        (at most 0.5 s), then close. A socket closed with unread data sends a reset instead,
        on which the server's system may discard frames it has not read yet (the last zero
        torques)."""
        super().shutdown()
        sock = self._sock
        try:
            sock.shutdown(socket.SHUT_WR)
            deadline = time.monotonic() + 0.5
            sock.settimeout(0.05)
            while time.monotonic() < deadline:
                try:
                    if not sock.recv(65536):
                        break
                except TimeoutError:
                    continue
        except OSError:
            pass
        finally:
            sock.close()
