"""CAN bus helpers shared by the CAN drivers: frame bit counts, bus load, opening a python-can bus.

Bit counts of a classical CAN frame with an 11-bit identifier and ``n`` data bytes (ISO 11898-1):
SOF 1 + identifier 11 + RTR 1 + IDE 1 + r0 1 + DLC 4 + data 8n + CRC 15 + CRC delimiter 1 +
ACK slot and delimiter 2 + EOF 7 + intermission 3 = ``47 + 8n`` bits. Bit stuffing inserts one bit
after five equal bits in SOF..CRC (``34 + 8n`` bits); the worst case is one stuff bit per four
bits after the first, ``floor((34 + 8n - 1) / 4)`` (Davis, Burns, Bril, Lukkien, "Controller Area
Network (CAN) schedulability analysis: refuted, revisited and revised", Real-Time Systems 35,
2007, eq. 1). For 29-bit identifiers: ``67 + 8n`` bits, ``54 + 8n`` of them stuffable.

The bus load of a periodic schedule is the bits of one period over the bits the bus carries in one
period: ``load = sum(bits) * rate / bitrate``. :func:`bus_load` returns it with and without
worst-case stuffing; the drivers refuse a configuration whose worst-case load is over their limit.

python-can is imported only inside :func:`open_bus`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from ..errors import DriverInitializationError, DriverNotAvailableError

__all__ = [
    "COB_EMCY",
    "COB_HEARTBEAT",
    "COB_NMT",
    "COB_RPDO",
    "COB_SDO_RX",
    "COB_SDO_TX",
    "COB_SYNC",
    "COB_TPDO",
    "BusLoad",
    "FrameSpec",
    "bus_address",
    "bus_load",
    "frame_bits",
    "open_bus",
]

#: CANopen predefined connection set (CiA 301): function code base of each COB-ID.
COB_NMT = 0x000
COB_SYNC = 0x080
COB_EMCY = 0x080  # + node id (1..127)
COB_TPDO = (0x180, 0x280, 0x380, 0x480)  # + node id: TPDO1..4 (drive -> controller)
COB_RPDO = (0x200, 0x300, 0x400, 0x500)  # + node id: RPDO1..4 (controller -> drive)
COB_SDO_TX = 0x580  # + node id: SDO server -> client
COB_SDO_RX = 0x600  # + node id: SDO client -> server
COB_HEARTBEAT = 0x700  # + node id


def frame_bits(n_bytes: int, *, extended: bool = False, stuffing: bool = True) -> int:
    """Bits one classical CAN frame occupies on the wire, intermission included.

    Args:
        n_bytes: Data bytes, 0..8.
        extended: 29-bit identifier instead of 11-bit.
        stuffing: Add the worst-case number of stuff bits.

    Raises:
        ValueError: ``n_bytes`` outside 0..8.
    """
    if isinstance(n_bytes, bool) or not isinstance(n_bytes, int) or not 0 <= n_bytes <= 8:
        raise ValueError(f"n_bytes = {n_bytes!r}: expected an integer 0..8")
    fixed, stuffable = (67, 54) if extended else (47, 34)
    bits = fixed + 8 * n_bytes
    if stuffing:
        bits += (stuffable + 8 * n_bytes - 1) // 4
    return bits


@dataclass(frozen=True, slots=True)
class FrameSpec:
    """One kind of frame of a periodic schedule.

    Attributes:
        name: What the frame is, for the table (``"RPDO1 target torque"``).
        n_bytes: Data bytes (0..8).
        count: Frames of this kind per period of its rate (e.g. one per drive).
        rate: Frames per second of each of the ``count`` frames [Hz].
    """

    name: str
    n_bytes: int
    count: int
    rate: float


@dataclass(frozen=True, slots=True)
class BusLoad:
    """Bus load of a schedule at a bit rate.

    Attributes:
        bitrate: Bus bit rate [bit/s].
        nominal: Load without stuff bits (fraction of the bus, 0..).
        worst_case: Load with worst-case stuffing (the figure the drivers check).
        rows: Per frame kind: (name, bytes, frames per second, worst-case bits per frame,
            worst-case share of the bus).
    """

    bitrate: float
    nominal: float
    worst_case: float
    rows: tuple[tuple[str, int, float, int, float], ...]

    def table(self) -> str:
        """The schedule as a plain-text table."""
        lines = [f"{'frame':<42} {'bytes':>5} {'frames/s':>9} {'bits':>5} {'load':>7}"]
        for name, n, per_s, bits, share in self.rows:
            lines.append(f"{name:<42} {n:>5} {per_s:>9g} {bits:>5} {100 * share:>6.2f}%")
        lines.append(
            f"{f'total at {self.bitrate:g} bit/s':<42} {'':>5} {'':>9} {'':>5} "
            f"{100 * self.worst_case:>6.2f}%  (nominal {100 * self.nominal:.2f}%)"
        )
        return "\n".join(lines)


def bus_load(frames: Iterable[FrameSpec], bitrate: float) -> BusLoad:
    """The load a periodic schedule puts on a classical CAN bus with 11-bit identifiers.

    Args:
        frames: The schedule.
        bitrate: Bus bit rate [bit/s], > 0.

    Raises:
        ValueError: A non-positive bit rate or a bad frame.
    """
    if not bitrate > 0:
        raise ValueError(f"bitrate = {bitrate!r}: expected a positive number [bit/s]")
    rows = []
    nominal = worst = 0.0
    for f in frames:
        per_s = f.count * f.rate
        bits = frame_bits(f.n_bytes)
        share = bits * per_s / bitrate
        rows.append((f.name, f.n_bytes, per_s, bits, share))
        worst += share
        nominal += frame_bits(f.n_bytes, stuffing=False) * per_s / bitrate
    return BusLoad(float(bitrate), nominal, worst, tuple(rows))


def bus_address(interface: str, channel: str, host: str | None, port: int | None) -> str:
    """How a bus is named in messages: ``"socketcand 127.0.0.1:29536 can0"``."""
    if host is not None:
        return f"{interface} {host}:{port} {channel}"
    return f"{interface} {channel}"


def open_bus(
    interface: str,
    channel: str,
    *,
    host: str | None = None,
    port: int | None = None,
    bitrate: int | None = None,
    device: str = "can",
) -> Any:
    """Open a python-can bus.

    ``socketcand`` connects over TCP (host, port) with TCP_NODELAY, through the lean raw-mode
    client :class:`~cablehaptics.drivers.socketcand_bus.SocketcandBus`; ``socketcan`` and the other
    hardware interfaces take the channel and bit rate; ``virtual`` is the in-process bus of unit
    tests. ``udp_multicast`` is refused: it leaves the loopback interface.

    Raises:
        DriverNotAvailableError: python-can is not installed, or the interface is unknown.
        DriverInitializationError: The bus could not be opened.
    """
    address = bus_address(interface, channel, host, port)
    try:
        import can
    except ImportError as exc:
        raise DriverNotAvailableError(
            "python-can is not installed",
            device=device,
            address=address,
            expected="pip install 'cablehaptics[hardware]'",
        ) from exc
    if interface == "udp_multicast":
        raise DriverInitializationError(
            "the udp_multicast interface sends off the loopback interface",
            device=device,
            address=address,
            expected="socketcand (127.0.0.1), socketcan or a hardware interface",
        )
    kwargs: dict[str, Any] = {"interface": interface, "channel": channel}
    if interface == "socketcand":
        kwargs.update(host=host, port=port, tcp_tune=True)
    elif bitrate is not None and interface != "virtual":
        kwargs["bitrate"] = bitrate
    if interface == "virtual":
        kwargs["receive_own_messages"] = False
    try:
        return _connect(can, kwargs)
    except ImportError as exc:
        raise DriverNotAvailableError(
            f"python-can interface {interface!r} needs a library that is missing ({exc})",
            device=device,
            address=address,
        ) from exc
    except (can.CanError, OSError, ValueError, TypeError) as exc:
        raise DriverInitializationError(
            f"cannot open the CAN bus ({exc})",
            device=device,
            address=address,
            expected="a reachable bus (is the emulator or socketcand running?)",
        ) from exc


def _connect(can: Any, kwargs: dict[str, Any]) -> Any:
    if kwargs["interface"] == "socketcand":
        # the lean raw-mode client (one write per period, one parse per read; see
        # socketcand_bus), a python-can bus like python-can's own socketcand interface
        from .socketcand_bus import SocketcandBus

        return SocketcandBus(kwargs["channel"], kwargs["host"], kwargs["port"])
    return can.Bus(**kwargs)
