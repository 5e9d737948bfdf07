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

import re
import select
import socket
import time
from binascii import unhexlify
from collections import deque
from typing import Any

import can

__all__ = ["SocketcandBus", "parse_frames", "parse_frames_bytes"]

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
        if len(text) > _NO_END_LIMIT:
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
            except (ValueError, IndexError):  # "< frame >": no identifier
                raise can.CanOperationError(
                    f"socketcand: malformed frame {piece!r}>") from None
            if len(data) > 8 or len(fields) > 5 or not 0 <= cob < EXTENDED:
                raise can.CanOperationError(f"socketcand: malformed frame {piece!r}>")
            append((cob | EXTENDED if len(ident) != 3 else cob, data))
        elif kind == "error":
            append((ERROR_FRAME, b""))
    return text[end + 1:]


#: Longest text without a message end before the stream counts as garbage [characters].
_NO_END_LIMIT = 4096
#: The receive buffer [bytes]: more than a period's frames at any rate (a frame's text is
#: at most 51 bytes), and more than _NO_END_LIMIT.
_RX_SIZE = 65536
# The fast path's grammar: a run of well-formed ``< frame ID SEC.USEC DATA >`` messages (ID 3
# hex digits, or 8 below 0x20000000; DATA 0 to 8 hex byte pairs), ASCII whitespace between the
# fields. Anything else (other messages, error frames, other spellings) goes to
# :func:`parse_frames`, which the fast path equals wherever both apply.
_W = rb"[ \t\n\r\x0b\x0c]"
_ONE = (rb"<" + _W + rb"+frame" + _W + rb"+([0-9A-Fa-f]{3}|[01][0-9A-Fa-f]{7})" + _W
        + rb"+[0-9]+\.[0-9]+(?:" + _W + rb"+((?:[0-9A-Fa-f]{2}){1,8}))?" + _W + rb"*>")
_FRAME_RE = re.compile(_ONE)
_FRAMES_RE = re.compile(rb"(?:" + _W + rb"*" + _ONE + rb")*")


def parse_frames_bytes(buf: Any, size: int, out: Any) -> int:
    """:func:`parse_frames` of the first ``size`` bytes of ``buf`` (bytes-like, e.g. a
    receive buffer): appends the same ``(id, data)`` pairs and returns how many bytes it
    consumed (up to and including the last ``>``; the rest is an incomplete message). A run of
    well-formed frames is parsed in one pass of a compiled pattern, without decoding the text;
    anything else by :func:`parse_frames`.

    Raises:
        can.CanOperationError: As :func:`parse_frames`, and for non-ASCII bytes before the
            last message end.
    """
    end = buf.rfind(b">", 0, size)
    if end < 0:
        if size > _NO_END_LIMIT:
            raise can.CanOperationError(
                f"socketcand: no message end in {bytes(buf[:60])!r}...")
        return 0
    end += 1
    if _FRAMES_RE.fullmatch(buf, 0, end) is not None:
        append = out.append
        for ident, data in _FRAME_RE.findall(buf, 0, end):
            cob = int(ident, 16)
            append((cob | EXTENDED if len(ident) == 8 else cob, unhexlify(data)))
        return end
    try:
        text = bytes(buf[:end]).decode("ascii")
    except UnicodeDecodeError:
        raise can.CanOperationError(
            f"socketcand: non-ASCII data {bytes(buf[:40])!r}") from None
    parse_frames(text, out)
    return end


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
        #: The receive path: ``True`` (the default) receives into a preallocated buffer and
        #: parses the bytes in one pass (:func:`parse_frames_bytes`); ``False`` is the former
        #: route (a new ``bytes`` per receive, decoded, then :func:`parse_frames`), kept
        #: reachable for the benchmark's A/B. Both give the same frames.
        self.fast = True
        self._rx = bytearray(_RX_SIZE)
        self._rx_view = memoryview(self._rx)
        self._rx_len = 0  # bytes of an incomplete message at the start of _rx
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
        self._keep(self._buf.encode("ascii", "replace"))
        self._buf = ""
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
        self.send_bytes(text.encode("ascii"))

    def send_bytes(self, data: Any) -> None:
        """:meth:`send_text` of commands already encoded (ASCII bytes), in one TCP write.

        Raises:
            can.CanOperationError: The connection failed.
        """
        try:
            self._sock.sendall(data)
        except OSError as exc:
            raise can.CanOperationError(f"socketcand: send failed ({exc})") from exc

    def _keep(self, data: bytes) -> None:
        """Put received bytes in front of the receive buffer's unparsed rest (the handshake's
        leftover; the former route's rest when the route changes)."""
        n = len(data)
        if n:
            if self._rx_len + n > _RX_SIZE:
                raise can.CanOperationError("socketcand: receive buffer overflow")
            self._rx[self._rx_len:self._rx_len + n] = data
            self._rx_len += n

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
        if not self.fast:
            return self._read_frames_former(out, timeout)
        sock = self._sock
        rx = self._rx
        view = self._rx_view
        have = self._rx_len
        while True:
            try:
                n = sock.recv_into(view[have:], 0, socket.MSG_DONTWAIT)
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
            if not n:
                raise can.CanOperationError("socketcand: the server closed the connection")
            have += n
            try:
                used = parse_frames_bytes(rx, have, out)
            except can.CanOperationError:
                self._rx_len = 0  # the garbage is not parsed again
                raise
            if used:
                have -= used
                if have:
                    rx[:have] = rx[used:used + have]
            elif have == _RX_SIZE:  # cannot happen: parse_frames_bytes raised before
                raise can.CanOperationError("socketcand: receive buffer overflow")
            self._rx_len = have
            if out:
                return out

    def _read_frames_former(self, out: list[tuple[int, bytes]],
                            timeout: float | None) -> list[tuple[int, bytes]]:
        """:meth:`read_frames` on the former route (``fast = False``)."""
        if self._rx_len:  # what the fast route left unparsed
            self._buf += self._rx[:self._rx_len].decode("ascii", "replace")
            self._rx_len = 0
        try:
            return self._read_frames_former_loop(out, timeout)
        finally:  # the rest back to the fast route's buffer, whichever route reads next
            if self._buf:
                rest, self._buf = self._buf, ""
                self._keep(rest.encode("ascii", "replace"))

    def _read_frames_former_loop(self, out: list[tuple[int, bytes]],
                                 timeout: float | None) -> list[tuple[int, bytes]]:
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
