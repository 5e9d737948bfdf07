"""An emulated ATI Net F/T: RDT over UDP, fed by the emulated rig's sensor.

:class:`NetFtServer` answers RDT requests (:mod:`cablehaptics.drivers.netft` documents the
protocol) like the real sensor: a start request (command 2) makes it stream 36-byte records to
the requester's address and port (``sample_count`` records, or until a stop request when 0; the
first record is sent at once, with the last sample), a stop request (0) ends the stream, a bias
request (0x42) makes it zero its own output at the current load. Malformed requests (wrong
length, header other than 0x1234, unknown command) are counted in
``statistics()["bad_requests"]`` and ignored, as the sensor does.

Records come from ``rig.sensor_wrench()`` (SENSOR frame, (Fx, Fy, Fz [N], Tx, Ty, Tz [N m])),
converted to counts with the configuration's ``counts_per_force`` and ``counts_per_torque``,
rounded to the nearest count and clipped like a real gauge at +-``full_scale`` [N] (default:
the configuration's ``force_limit``, so a clipped axis reads as saturated) and to the i32 range.
``ft_sequence`` counts the sensor's internal samples (one per :meth:`NetFtServer.publish` or
keep-alive record); ``rdt_sequence`` counts the datagrams sent to the current client.

Timing: the emulator calls :meth:`publish` after each physics step, which sends that step's
record at once (so a run in lock-step with SYNC is deterministic). While the rig is not stepped
at all (no :meth:`publish` for ``idle_after`` [s] since the last one or :meth:`start`, 0.1 s by
default: before the controller's loop
starts, during its tare, or after it stops), a keep-alive thread streams the last sample at
``idle_rate`` [Hz] so that the client sees a live sensor, as it would on a real rig.

Faults, injected with :meth:`inject` (from tests or the emulator's command line):

=============  ==============================================  ===============================
name           parameters                                      effect on the wire
=============  ==============================================  ===============================
``loss``       ``n`` datagrams, or ``probability`` (+``seed``)  those datagrams are not sent
``delay``      ``seconds``                                     every datagram sent that late
``reorder``    ``n`` pairs                                     the next n pairs are swapped
``freeze``     ``on``                                          values and ft_sequence stop
``saturate``   ``on``                                          every force axis at +-full_scale
``status``     ``word`` (u32)                                  that status word in every record
``silence``    ``on``                                          nothing is sent (a dead sensor)
``corrupt``    ``n``, ``size`` (bytes, != 36)                  the next n datagrams cut or
                                                               padded to ``size`` bytes
``clear``      -                                               every fault off
=============  ==============================================  ===============================

Every listener binds 127.0.0.1 by default.
"""

from __future__ import annotations

import heapq
import math
import random
import socket
import threading
import time
from typing import Any

from ..drivers.netft import (
    CMD_SET_SOFTWARE_BIAS,
    CMD_START_STREAMING,
    CMD_STOP_STREAMING,
    RDT_PORT,
    RECORD,
    NetFtConfig,
    RdtPacketError,
    decode_request,
)
from ..errors import ConfigurationError, DeviceError

__all__ = ["FAULTS", "NetFtServer"]

#: The fault names :meth:`NetFtServer.inject` accepts.
FAULTS = ("loss", "delay", "reorder", "freeze", "saturate", "status", "silence", "corrupt",
          "clear")

_I32_MIN, _I32_MAX = -(1 << 31), (1 << 31) - 1
_U32 = 1 << 32


class NetFtServer:
    """The emulated Net F/T.

    Args:
        rig: Anything with ``sensor_wrench() -> (Fx, Fy, Fz, Tx, Ty, Tz)`` (SENSOR frame, [N],
            [N m]), normally the :class:`~cablehaptics.emulator.rig.EmulatedRig`.
        host: Address to bind (127.0.0.1 by default).
        port: UDP port (49152 like the sensor; 0 picks a free one, see :attr:`port`).
        config: The sensor configuration (counts per unit, force limit); the defaults if None.
        full_scale: Gauge range [N] at which force axes clip (default ``config.force_limit``).
        idle_rate: Keep-alive stream rate while the rig is not stepped [Hz].
        idle_after: Time without :meth:`publish` after which the keep-alive stream runs [s].
    """

    def __init__(
        self,
        rig: Any,
        host: str = "127.0.0.1",
        port: int = RDT_PORT,
        config: NetFtConfig | None = None,
        *,
        full_scale: float | None = None,
        idle_rate: float = 1000.0,
        idle_after: float = 0.1,
    ) -> None:
        self.rig = rig
        self.host = host
        self._port = port
        self.config = config if config is not None else NetFtConfig()
        self.full_scale = float(full_scale if full_scale is not None else self.config.force_limit)
        if not (math.isfinite(self.full_scale) and self.full_scale > 0):
            raise ConfigurationError("full_scale", full_scale, "a finite number > 0 [N]")
        if not (math.isfinite(idle_rate) and idle_rate > 0):
            raise ConfigurationError("idle_rate", idle_rate, "a finite number > 0 [Hz]")
        self.idle_rate = float(idle_rate)
        self.idle_after = float(idle_after)
        self._sock: socket.socket | None = None
        self._threads: list[threading.Thread] = []
        self._running = False
        self._lock = threading.RLock()
        self._wake = threading.Condition(self._lock)
        self._client: tuple[str, int] | None = None
        self._remaining = 0  # records left to send (0 = infinite)
        self._rdt_sequence = 0
        self._ft_sequence = 0
        self._counts = (0, 0, 0, 0, 0, 0)  # the last sample, before the sensor's own bias
        self._sensor_bias = (0, 0, 0, 0, 0, 0)
        self._last_publish = -math.inf
        self._delayed: list[tuple[float, int, bytes, tuple[str, int]]] = []
        self._held: tuple[bytes, tuple[str, int]] | None = None
        self._faults: dict[str, Any] = {}
        self._rng = random.Random(0)
        self.stats = {"sent": 0, "dropped": 0, "requests": 0, "bad_requests": 0}

    # -- lifecycle ----------------------------------------------------------------------------

    @property
    def port(self) -> int:
        """The bound UDP port (after :meth:`start`)."""
        if self._sock is not None:
            return self._sock.getsockname()[1]
        return self._port

    def start(self) -> None:
        """Bind and start the request and keep-alive threads.

        Raises:
            DeviceError: The address cannot be bound.
        """
        if self._sock is not None:
            return
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.host, self._port))
        except OSError as exc:
            sock.close()
            raise DeviceError(f"netft emulator: cannot bind UDP {self.host}:{self._port} "
                              f"({exc.strerror})") from None
        sock.settimeout(0.05)
        self._sock = sock
        self._running = True
        self._counts = self._sample()
        self._last_publish = time.monotonic()  # the keep-alive starts idle_after from now
        self._threads = [
            threading.Thread(target=self._serve_requests, name="netft-requests", daemon=True),
            threading.Thread(target=self._keep_alive, name="netft-stream", daemon=True),
        ]
        for t in self._threads:
            t.start()

    def stop(self) -> None:
        """Stop the threads and close the socket; idempotent."""
        if self._sock is None:
            return
        with self._lock:
            self._running = False
            self._wake.notify_all()
        for t in self._threads:
            t.join(timeout=1.0)
        self._threads = []
        self._sock.close()
        self._sock = None

    def __enter__(self) -> NetFtServer:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- the emulator's side --------------------------------------------------------------------

    def publish(self) -> None:
        """Take a new sample from the rig and send it (called after each physics step)."""
        with self._lock:
            self._last_publish = time.monotonic()
            if not self._faults.get("freeze"):
                self._counts = self._sample()
                self._ft_sequence = (self._ft_sequence + 1) % _U32
            self._send_record()

    def inject(self, name: str, **params: Any) -> None:
        """Inject a wire fault (see the module docstring's table).

        Raises:
            ConfigurationError: Unknown fault name or parameter.
        """
        with self._lock:
            if name == "clear":
                self._faults.clear()
                self._held_flush()
                return
            if name == "loss":
                if "probability" in params:
                    p = float(params["probability"])
                    if not 0.0 <= p <= 1.0:
                        raise ConfigurationError("loss.probability", p, "a number in [0, 1]")
                    self._faults["loss_p"] = p
                    self._rng = random.Random(int(params.get("seed", 0)))
                else:
                    self._faults["loss_n"] = _count(params, "loss")
            elif name == "delay":
                d = float(params.get("seconds", 0.0))
                if not (math.isfinite(d) and d >= 0):
                    raise ConfigurationError("delay.seconds", d, "a number >= 0 [s]")
                self._faults["delay"] = d
            elif name == "reorder":
                self._faults["reorder"] = _count(params, "reorder")
            elif name == "corrupt":
                size = params.get("size", 20)
                if isinstance(size, bool) or not isinstance(size, int) or not (
                    0 <= size <= 1024 and size != RECORD.size
                ):
                    raise ConfigurationError("corrupt.size", size,
                                             "a datagram size 0..1024 other than 36 [bytes]")
                self._faults["corrupt"] = (_count(params, "corrupt"), size)
            elif name in ("freeze", "saturate", "silence"):
                self._faults[name] = bool(params.get("on", True))
            elif name == "status":
                word = params.get("word", 0)
                if isinstance(word, bool) or not isinstance(word, int) or not 0 <= word < _U32:
                    raise ConfigurationError("status.word", word, "a u32 status word")
                self._faults["status"] = word
            else:
                raise ConfigurationError("fault", name, f"one of {list(FAULTS)}")

    @property
    def rdt_sequence(self) -> int:
        """The ``rdt_sequence`` of the last record built."""
        return self._rdt_sequence

    def set_idle_after(self, seconds: float) -> None:
        """Change ``idle_after`` [s] (``inf``: no keep-alive stream)."""
        with self._lock:
            self.idle_after = float(seconds)
            self._wake.notify_all()

    def statistics(self) -> dict[str, int]:
        """``sent`` datagrams, ``dropped`` by injected loss, ``requests``, ``bad_requests``."""
        return dict(self.stats)

    # -- internals -------------------------------------------------------------------------------

    def _sample(self) -> tuple[int, ...]:
        w = self.rig.sensor_wrench()
        cpf, cpt, fs = self.config.counts_per_force, self.config.counts_per_torque, self.full_scale
        out = []
        for k in range(6):
            v = float(w[k])
            if k < 3:
                v = min(max(v, -fs), fs)
                c = v * cpf
            else:
                c = v * cpt
            if not math.isfinite(c):
                c = 0.0
            out.append(int(min(max(round(c), _I32_MIN), _I32_MAX)))
        return tuple(out)

    def _record(self) -> bytes:
        counts = self._counts
        if self._faults.get("saturate"):
            fsc = min(round(self.full_scale * self.config.counts_per_force), _I32_MAX)
            counts = tuple(fsc if c >= 0 else -fsc for c in counts[:3]) + counts[3:]
        b = self._sensor_bias
        values = [min(max(counts[k] - b[k], _I32_MIN), _I32_MAX) for k in range(6)]
        self._rdt_sequence = (self._rdt_sequence + 1) % _U32
        status = self._faults.get("status", 0)
        return RECORD.pack(self._rdt_sequence, self._ft_sequence, status, *values)

    def _send_record(self) -> None:
        """Build the next record and send it through the fault pipeline (lock held)."""
        client = self._client
        if client is None or self._sock is None or self._faults.get("silence"):
            return
        packet = self._record()
        if self._remaining > 0:
            self._remaining -= 1
            if self._remaining == 0:
                self._client = None
        f = self._faults
        corrupt = f.get("corrupt")
        if corrupt and corrupt[0] > 0:
            n, size = corrupt
            f["corrupt"] = (n - 1, size)
            packet = (packet * (size // len(packet) + 1))[:size]  # cut or padded
        if f.get("loss_n", 0) > 0:
            f["loss_n"] -= 1
            self.stats["dropped"] += 1
            return
        if f.get("loss_p", 0.0) > 0.0 and self._rng.random() < f["loss_p"]:
            self.stats["dropped"] += 1
            return
        if f.get("reorder", 0) > 0:
            if self._held is None:
                self._held = (packet, client)
                return
            self._transmit(packet, client)
            self._held_flush()
            f["reorder"] -= 1
            return
        self._transmit(packet, client)

    def _held_flush(self) -> None:
        if self._held is not None:
            packet, client = self._held
            self._held = None
            self._transmit(packet, client)

    def _transmit(self, packet: bytes, client: tuple[str, int]) -> None:
        delay = self._faults.get("delay", 0.0)
        if delay > 0:
            heapq.heappush(self._delayed, (time.monotonic() + delay, self.stats["sent"]
                                           + len(self._delayed), packet, client))
            self._wake.notify_all()
            return
        self._sendto(packet, client)

    def _sendto(self, packet: bytes, client: tuple[str, int]) -> None:
        try:
            self._sock.sendto(packet, client)  # type: ignore[union-attr]
            self.stats["sent"] += 1
        except OSError:
            pass  # the client went away; a real sensor does not care either

    def _serve_requests(self) -> None:
        sock = self._sock
        assert sock is not None
        while self._running:
            try:
                data, addr = sock.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError:
                if not self._running:
                    return
                continue
            try:
                command, count = decode_request(data)
            except RdtPacketError:
                self.stats["bad_requests"] += 1
                continue
            with self._lock:
                self.stats["requests"] += 1
                if command == CMD_START_STREAMING:
                    if self._client != addr:
                        self._rdt_sequence = 0
                    self._client = addr
                    self._remaining = count
                    self._send_record()  # the stream starts at once, with the last sample
                    self._wake.notify_all()
                elif command == CMD_STOP_STREAMING:
                    if self._client == addr:
                        self._client = None
                elif command == CMD_SET_SOFTWARE_BIAS:
                    self._sensor_bias = self._counts

    def _keep_alive(self) -> None:
        period = 1.0 / self.idle_rate
        next_due = time.monotonic()
        with self._lock:
            while self._running:
                now = time.monotonic()
                while self._delayed and self._delayed[0][0] <= now:
                    _, _, packet, client = heapq.heappop(self._delayed)
                    self._sendto(packet, client)
                if self._client is not None and now - self._last_publish >= self.idle_after:
                    if now >= next_due:
                        if not self._faults.get("freeze"):
                            self._ft_sequence = (self._ft_sequence + 1) % _U32
                        self._send_record()
                        next_due += period
                        if next_due <= now:  # fell behind: do not burst to catch up
                            next_due = now + period
                    wait = next_due - now
                elif self._client is not None:
                    next_due = now + period
                    wait = min(period, self.idle_after)
                else:
                    wait = 0.05
                if self._delayed:
                    wait = min(wait, max(self._delayed[0][0] - now, 0.0))
                self._wake.wait(max(wait, 0.0))


def _count(params: dict[str, Any], name: str) -> int:
    n = params.get("n", 1)
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ConfigurationError(f"{name}.n", n, "an integer >= 0")
    return n
