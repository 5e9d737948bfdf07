"""Hardware benchmarks: the drivers' own cost per period, and the 1 kHz loop against the
emulator in another process beside the simulated device's.

Keys (``run(quick)``):

- ``driver_cost_us_median``: the per-period work of the drivers' own code for 4 CiA 402 drives
  and one Net F/T, excluding any wait on the wire: encoding the 4 torque RPDOs and decoding the
  4 TPDOs (``cia402.benchmark_codec``), parsing and converting one RDT record
  (``netft.measure_decode_cost``), and :class:`~cablehaptics.drivers.hardware_device.
  HardwareDevice`'s own per-period work (command check, lengths from payouts, the sensor
  reading) measured with drivers that return at once. Its parts: ``cia402_codec_us``,
  ``netft_us``, ``device_layer_us``.
- ``driver_cost_socketcand_us_median``: the same plus what the socketcand transport adds (the
  frames' text out, python-can's parsing of the 4 frames in); a SocketCAN or PCAN interface has
  its own per-frame cost instead.
- ``hw_loop_lateness_us_p99``, ``hw_loop_overruns``, ``hw_loop_overrun_fraction``,
  ``hw_loop_compute_us_median``: ``cablehaptics run --hardware`` paced at 1 kHz (3 s quick,
  10 s full) against ``cablehaptics emulate`` in another process on 127.0.0.1 (compute includes
  the wire exchange: socketcand over TCP, RDT over UDP, and the emulator's physics step, which
  the controller waits for); ``sim_loop_lateness_us_p99``, ``sim_loop_overruns``,
  ``sim_loop_compute_us_median``: the same session paced on the simulated device, in the same
  run.
"""

from __future__ import annotations

import math
import statistics
import tempfile
import time
from collections.abc import Sequence
from typing import Any

__all__ = ["run"]


class _InstantDrives:
    """Drives that answer at once with a fixed feedback (the device layer's cost only)."""

    name = "instant"
    address = "memory"

    def __init__(self, n: int) -> None:
        from ..drivers.base import DriveFeedback

        self.n_drives = n
        self._fb = DriveFeedback(tuple(1e-3 * i for i in range(n)), (0.01,) * n, None)

    def open(self) -> None:
        pass

    def enable(self) -> None:
        pass

    def cycle(self, torques: Sequence[float]) -> Any:
        return self._fb

    def quick_stop(self) -> None:
        pass

    def disable(self) -> None:
        pass

    def close(self) -> None:
        pass


class _InstantSensor:
    name = "instant"
    address = "memory"

    def __init__(self) -> None:
        from ..drivers.base import WrenchReading

        self._r = WrenchReading((0.1, 0.2, 0.3), (0.0, 0.0, 0.0), 0.0, 1, None)

    def open(self) -> None:
        pass

    def bias(self) -> None:
        pass

    def read(self) -> Any:
        return self._r

    def statistics(self) -> dict[str, int]:
        return {}

    def close(self) -> None:
        pass


def _device_layer_us(periods: int) -> float:
    from ..device import paper_device
    from ..drivers.hardware_device import HardwareDevice

    spec = paper_device()
    dev = HardwareDevice(spec, _InstantSensor(), _InstantDrives(4), realtime=False)  # type: ignore[arg-type]
    dev.configure()
    dev.activate()
    tau = [0.2, 0.3, 0.4, 0.5]
    runs = []
    clock = time.perf_counter
    for _ in range(5):
        t0 = clock()
        for _ in range(periods):
            dev.read_cable_lengths()
            dev.read_cable_velocities()
            dev.read_force()
            dev.command_torques(tau)
            dev.advance(1e-3)
        runs.append((clock() - t0) / periods * 1e6)
    dev.close()
    return statistics.median(runs)


def _loop(hardware: Any, duration: float) -> dict[str, float]:
    from ..experiments.scenarios import build_session, run_session

    # watched, never stopped on overruns: the statistics cover the whole duration
    session = build_session("box_sphere", hardware=hardware,
                            supervisor_options={"overrun_limit": 10 ** 9})
    res = run_session(session, None, duration=duration, realtime=True)
    t = res.timing
    return {"lateness_us_p99": t.lateness_us_p99, "overruns": float(t.overruns),
            "overrun_fraction": t.overrun_fraction, "compute_us_median": t.compute_us_median,
            "steps": float(res.n_steps), "stopped_by": res.stopped_by}


def run(quick: bool = True) -> dict[str, Any]:
    """The hardware benchmarks (see the module docstring)."""
    from ..drivers.cia402 import benchmark_codec
    from ..drivers.netft import measure_decode_cost

    out: dict[str, Any] = {}
    periods = 2000 if quick else 10000
    codec = benchmark_codec(4, periods)
    netft = measure_decode_cost(periods)["total"] * 1e6
    layer = _device_layer_us(periods)
    out["cia402_codec_us"] = codec["codec_us"]
    out["netft_us"] = netft
    out["device_layer_us"] = layer
    out["driver_cost_us_median"] = codec["codec_us"] + netft + layer
    out["driver_cost_socketcand_us_median"] = (out["driver_cost_us_median"]
                                               + codec["socketcand_send_text_us"]
                                               + codec["socketcand_recv_parse_us"])
    duration = 3.0 if quick else 10.0
    try:
        from ..emulator.server import EmulatorProcess

        with tempfile.TemporaryDirectory() as tmp, EmulatorProcess(tmp) as emu:
            _loop(emu.hardware, 0.2)  # start-up (imports, caches) excluded
            hw = _loop(emu.hardware, duration)
    except Exception as exc:  # the report says why instead of losing the other numbers
        out["hw_loop_error"] = f"{type(exc).__name__}: {exc}"
        hw = {"lateness_us_p99": math.nan, "overruns": math.nan, "overrun_fraction": math.nan,
              "compute_us_median": math.nan, "steps": math.nan, "stopped_by": None}
    sim = _loop(None, duration)
    for key in ("lateness_us_p99", "overruns", "overrun_fraction", "compute_us_median"):
        out[f"hw_loop_{key}"] = hw[key]
        out[f"sim_loop_{key}"] = sim[key]
    out["hw_loop_stopped_by"] = hw["stopped_by"] or "none"
    out["loop_duration_s"] = duration
    return out
