"""The hardware device: a force sensor driver and a set of reel drives behind ``Device``.

:class:`HardwareDevice` composes a :class:`~cablehaptics.drivers.base.ForceSensorDriver` and a
:class:`~cablehaptics.drivers.base.ReelDriveDriver`. Its life:

1. **configure** (:meth:`HardwareDevice.configure`): open the sensor (start streaming) and the
   drives (NMT, PDO mapping written and read back, heartbeat consumer, bus-load check), check
   that there is one drive per cable, tare the sensor with the handle free.
2. **home** (:meth:`HardwareDevice.home`): the paper's encoder initialisation. The handle is
   held at the home pose, whose cable lengths are the initial lengths rho_i0; one exchange with
   the drives at zero torque (before they are enabled) reads their payouts there, the encoder
   offsets. Done at activation, or once by ``cablehaptics home`` into a home file.
3. **activate** (:meth:`HardwareDevice.activate`): enable the drives at zero torque; the first
   sample is the home one (lengths rho_i0, the sensor's newest record).
4. **run**: each period the loop reads the sample (every read returns that period's sample),
   :meth:`command_torques` stores the torques and :meth:`advance` does one ``drives.cycle``
   (torques out, SYNC, every drive's feedback in), then takes the sensor record: the newest
   one, or with ``sensor_lockstep`` the one sent after the SYNC. Lengths are
   ``rho_i0 + payout_i - offset_i`` [m].
5. **deactivate** (:meth:`deactivate`): ramp from the last torques to the least torque tau_min
   over ``ramp_time``, then disable the drives. **close**: deactivate if active, then close
   the drives (zero torque, disable) and the sensor; idempotent, never raises.

Faults reach the safety supervisor through the readings: a sensor fault (status word, stale
stream, saturation) makes the force NaN, a drive fault (an EMCY / fault state in the feedback,
or feedback that did not arrive in time) quick-stops every drive at once (torque off: one drive
without torque would let the others pull the handle away), makes the lengths and rates NaN and
is latched (later periods no longer exchange with the drives), and
:meth:`fault` names it (``"sensor ..."`` or ``"drive ..."``); the supervisor asks it whenever a
reading is not finite and takes ``sensor_fault`` (hold) or ``drive_fault`` (stop).

**A drive that does not follow its torque commands** (stuck at its last torque): when the drives
report the torque they produce (:attr:`~cablehaptics.drivers.base.DriveFeedback.torque_actual`,
CiA 402 torque actual 0x6077), every period compares it with the torque the drive was sent this
period and the period before (one period of current-loop lag is allowed). A drive whose report
differs from both by more than ``torque_tolerance`` for ``torque_periods`` periods running is a
drive fault like an EMCY: every drive is quick-stopped at once (the quick stop cuts the stuck
power stage; a ramp would leave it pulling), readings NaN, and :meth:`fault` says
``"drive ... does not follow its torque command"``, which the supervisor logs as
``torque_not_followed`` and stops.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

from ..device.interface import Device
from ..errors import DeviceError, DriverError, DriverInitializationError
from .base import DriveFeedback, ForceSensorDriver, ReelDriveDriver

__all__ = ["HardwareDevice", "home_device"]

_NAN = math.nan
_add = float.__add__


class HardwareDevice(Device):
    """A real (or emulated) device: sensor + drives.

    Args:
        spec: The DeviceSpec; its ``initial_lengths`` are rho_i0 at home unless
            ``initial_lengths`` is given, its ``min_torque`` is the deactivation target.
        sensor: The force sensor driver (not opened yet).
        drives: The reel drive driver, one drive per cable in cable order (not opened yet).
        dt: Control period [s].
        initial_lengths: rho_i0 [m] (overrides the spec's).
        offsets: Drive payouts at home [m] (from a home file), or ``None``: taken at
            activation.
        realtime: Whether the loop must pace this device to the wall clock.
        sensor_lockstep: Wait each period for the sensor record newer than the last one (the
            emulator sends one per SYNC).
        sensor_timeout: Longest wait for it [s].
        velocity: ``"drive"`` (the drives' velocity) or ``"encoder"`` (position difference /
            dt).
        ramp_time: Deactivation ramp to tau_min [s].
        torque_tolerance: Largest difference between a drive's reported torque and its
            command that counts as following it [N m]; ``None``: 2 % of the device's largest
            torque (0.04 N m, 2 N of tension on the paper device).
        torque_periods: Periods running over the tolerance that make a drive stuck.
        pipeline: Send each period's torques and SYNC in :meth:`advance` and take the
            drives' answers (and the sensor's record) at the next reading, so that the wait
            for the wire overlaps the loop's sleep until the next period (the drives sample
            at the SYNC: the readings are the same as with ``False``, which waits in
            :meth:`advance`). Used when the drive driver has ``start_cycle`` /
            ``finish_cycle`` (CiA 402); otherwise every exchange is whole in
            :meth:`advance`.

    Raises:
        ConfigurationError: On a bad option.
    """

    simulated = False

    def __init__(
        self,
        spec: Any,
        sensor: ForceSensorDriver,
        drives: ReelDriveDriver,
        *,
        dt: float = 1e-3,
        initial_lengths: Sequence[float] | None = None,
        offsets: Sequence[float] | None = None,
        realtime: bool = True,
        sensor_lockstep: bool = False,
        sensor_timeout: float = 0.005,
        velocity: str = "drive",
        ramp_time: float = 0.2,
        torque_tolerance: float | None = None,
        torque_periods: int = 3,
        pipeline: bool = True,
    ) -> None:
        from dataclasses import replace

        import numpy as np

        from ..config import finite_number
        from ..errors import ConfigurationError

        self.dt = finite_number("dt", dt, "s", positive=True)
        if velocity not in ("drive", "encoder"):
            raise ConfigurationError("velocity", velocity, "'drive' or 'encoder'")
        m = spec.n_cables
        rho0 = spec.initial_lengths if initial_lengths is None else initial_lengths
        if rho0 is None or len(rho0) != m:
            raise ConfigurationError("initial_lengths", rho0, f"{m} cable lengths at home [m]")
        self._rho0 = tuple(float(v) for v in rho0)
        self.spec = replace(spec, initial_lengths=np.array(self._rho0))
        self.sensor = sensor
        self.drives = drives
        self._m = m
        self._offsets = None if offsets is None else tuple(float(v) for v in offsets)
        if self._offsets is not None and len(self._offsets) != m:
            raise ConfigurationError("offsets", offsets, f"{m} payouts [m]")
        self.requires_realtime = bool(realtime)
        self.sensor_lockstep = bool(sensor_lockstep)
        self.sensor_timeout = float(sensor_timeout)
        self.velocity = velocity
        self.ramp_time = float(ramp_time)
        self.state = "new"
        self._zero = (0.0,) * m
        self._sent: tuple[float, ...] = self._zero
        self._command: tuple[float, ...] = self._zero
        self._lengths: tuple[float, ...] = (_NAN,) * m
        self._rates: tuple[float, ...] = (_NAN,) * m
        self._force: tuple[float, float, float] = (_NAN, _NAN, _NAN)
        self._payout: tuple[float, ...] = self._zero
        self._steps = 0
        self._seq = -1
        self._drive_fault: str | None = None
        self._sensor_fault: str | None = None
        self._wait = 0.0
        self.sensor_time = 0.0
        self._tau_min = float(spec.min_torque)
        self._base: tuple[float, ...] | None = None
        self._wait_newer = getattr(sensor, "wait_newer", None) if sensor_lockstep else None
        self.errors: list[str] = []
        if torque_tolerance is None:
            torque_tolerance = 0.02 * float(spec.actuator.max_torque)
        self.torque_tolerance = finite_number("torque_tolerance", torque_tolerance, "N m",
                                              positive=True)
        if isinstance(torque_periods, bool) or not isinstance(torque_periods, int) or (
                torque_periods < 1):
            raise ConfigurationError("torque_periods", torque_periods, "an integer >= 1")
        self.torque_periods = torque_periods
        self.pipeline = bool(pipeline) and callable(getattr(drives, "start_cycle", None))
        self._pending = False  # advance sent a SYNC whose answers are not taken yet
        self._torque_over = [0] * m
        self._torque_prev: tuple[float, ...] = self._zero
        #: The torque check's record: ``checked`` periods, ``largest_residual`` [N m] (the
        #: largest difference between a reported torque and the nearer of its two commands).
        self.torque_check: dict[str, float] = {"checked": 0, "largest_residual": 0.0}

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(cls, table: Any, *, spec: Any, dt: float = 1e-3, defer_connect: bool = False,
                    **_context: Any) -> HardwareDevice:
        """The ``hardware`` backend: parse ``[hardware]`` (:mod:`.config`), build the drivers and
        configure them (unless ``defer_connect``: then :meth:`connect` does); the device
        activates itself at its first reading or command (the loop's first period; see
        :attr:`activate_on_first_use`).

        Raises:
            ConfigurationError, DriverNotAvailableError, DriverInitializationError,
            DriverTimeoutError: As :meth:`configure` and :meth:`activate`.
        """
        from .config import HardwareConfig, read_home_file

        cfg = HardwareConfig.from_table(table, reel_radius=float(spec.reel.radius),
                                        rate=1.0 / dt)
        rho0 = cfg.initial_lengths
        offsets = None
        home = cfg.home_path()
        if home is not None:
            rho0, offsets = read_home_file(home, spec.n_cables)
        sensor, drives = cfg.build_drivers()
        dev = cls(spec, sensor, drives, dt=dt, initial_lengths=rho0, offsets=offsets,
                  realtime=cfg.realtime, sensor_lockstep=cfg.sensor_lockstep,
                  sensor_timeout=cfg.sensor_timeout, velocity=cfg.velocity,
                  ramp_time=cfg.ramp_time, torque_tolerance=cfg.torque_tolerance,
                  torque_periods=cfg.torque_periods, pipeline=cfg.pipeline)
        dev.source = cfg.source
        dev.activate_on_first_use = True
        if not defer_connect:
            dev.connect()
        return dev

    def connect(self) -> None:
        """:meth:`configure`, closing everything again if it fails (the deferred half of
        :meth:`from_config` with ``defer_connect=True``: a session builds its controller first,
        so that no long computation runs while the drives watch the heartbeat)."""
        if self.state != "new":
            return
        try:
            self.configure()
        except BaseException:
            self.close()
            raise

    #: Activate at the first reading or command (the loop's first period), so that no time
    #: passes between enabling the drives and the cyclic exchange that feeds their heartbeat
    #: consumer (building the controller and the log may take longer than its time).
    activate_on_first_use = False

    def _first_use(self, what: str) -> None:
        if self.state == "configured" and self.activate_on_first_use:
            self.activate()
        else:
            self._require_active(what)

    source: str | None = None

    def describe(self) -> dict[str, Any]:
        """What the log header records about the device."""
        return {"sensor": f"{self.sensor.name} {self.sensor.address}",
                "drives": f"{self.drives.name} {self.drives.address}",
                "initial_lengths": list(self._rho0),
                "offsets": None if self._offsets is None else list(self._offsets),
                "torque_check": (f"torque_tolerance {self.torque_tolerance:g} N m over "
                                 f"{self.torque_periods} periods"
                                 if self._reports_torque() else "off (no torque feedback)"),
                "config": self.source}

    def _reports_torque(self) -> bool:
        config = getattr(self.drives, "config", None)
        return getattr(config, "torque_actual", "off") != "off"


    # ------------------------------------------------------------------ lifecycle
    def configure(self) -> None:
        """Connect the sensor and the drives, check the mapping, tare the sensor.

        Raises:
            DriverNotAvailableError, DriverInitializationError, DriverTimeoutError: From the
                drivers, or a drive count that is not the number of cables.
        """
        if self.state != "new":
            raise DeviceError(f"configure: the device is {self.state}, expected new")
        if self.sensor_lockstep and callable(getattr(self.sensor, "receive_in_caller", None)):
            # the loop waits for every record: no receiver thread to hand each one over
            self.sensor.receive_in_caller()
        self.sensor.open()
        self.drives.open()
        if self.drives.n_drives != self._m:
            raise DriverInitializationError(
                f"{self.drives.n_drives} drives for {self._m} cables", device=self.drives.name,
                address=self.drives.address, expected=f"one drive per cable ({self._m})")
        self.sensor.bias()
        self.state = "configured"

    def _exchange_at_zero(self) -> DriveFeedback:
        fb = self.drives.cycle(self._zero)
        if fb.fault:
            raise DriverInitializationError(f"a drive is faulted: {fb.fault}",
                                            device=self.drives.name, address=self.drives.address,
                                            expected="healthy drives at activation")
        return fb

    def home(self) -> tuple[float, ...]:
        """Take the encoder offsets with the handle held at home: enable the drives, one
        exchange at zero torque, disable; returns the drives' payouts there [m].

        Raises:
            DeviceError: Not configured (or already active).
            DriverInitializationError, DriverTimeoutError, DriverIOError: The drives did not
                enable or answer.
        """
        if self.state != "configured":
            raise DeviceError(f"home: the device is {self.state}, expected configured")
        self.drives.enable()
        try:
            fb = self._exchange_at_zero()
        finally:
            self.drives.disable()
        self._offsets = tuple(fb.payout)
        self._base = None
        return self._offsets

    def activate(self) -> None:
        """Enable the drives at zero torque and exchange once at zero torque: the drives'
        payouts there become the encoder offsets (the handle is held at home) unless a home
        file gave them. The first sample is that one. Device time restarts at 0.

        Raises:
            DeviceError: Not configured.
            DriverInitializationError, DriverTimeoutError: The drives refused to enable.
        """
        if self.state != "configured":
            raise DeviceError(f"activate: the device is {self.state}, expected configured")
        self.drives.enable()
        fb = self._exchange_at_zero()
        if self._offsets is None:
            self._offsets = tuple(fb.payout)
        self._base = None
        self._payout = tuple(fb.payout)
        self._torque_over = [0] * self._m
        self._torque_prev = self._zero
        self._take(fb)
        self._rates = self._zero if self.velocity == "encoder" else self._rates
        self._read_sensor()
        self._steps = 0
        self._sent = self._command = self._zero
        self.state = "active"

    def deactivate(self) -> None:
        """Ramp from the last torques to tau_min over ``ramp_time`` (one cycle a period), then
        disable the drives. A driver error ends the ramp at once (the drives' own heartbeat
        and quick stop take over); it is recorded in :attr:`errors`."""
        if self.state != "active":
            return
        self._finish()
        self.state = "deactivating"
        start = self._sent
        n = max(1, round(self.ramp_time / self.dt))
        pace = self.requires_realtime
        t_next = time.perf_counter()
        try:
            if self._drive_fault is None:
                for k in range(1, n + 1):
                    f = k / n
                    tau = tuple(a + (self._tau_min - a) * f for a in start)
                    self._sent = tau
                    self._take(self.drives.cycle(tau))
                    if self._drive_fault is not None:  # a drive stopped following: cut all
                        raise DriverError(self._drive_fault, device=self.drives.name)
                    if pace:
                        t_next += self.dt
                        delay = t_next - time.perf_counter()
                        if delay > 0:
                            time.sleep(delay)
            self.drives.disable()
        except DriverError as exc:
            self.errors.append(str(exc))
            try:
                self.drives.quick_stop()
            except DriverError as exc2:
                self.errors.append(str(exc2))
        self.state = "configured"

    def close(self) -> None:
        """Deactivate (ramp to tau_min, disable), then zero torque, disconnect; idempotent and
        never raises (errors go to :attr:`errors`)."""
        if self.state == "closed":
            return
        try:
            self.deactivate()
        except Exception as exc:  # never let a close fail half-way
            self.errors.append(f"deactivate: {exc}")
        for part in (self.drives, self.sensor):
            try:
                part.close()
            except Exception as exc:
                self.errors.append(f"{getattr(part, 'name', part)}: close: {exc}")
        self._sent = self._command = self._zero
        self.state = "closed"

    # ------------------------------------------------------------------ the cycle
    def _take(self, fb: DriveFeedback) -> None:
        payout = fb.payout
        actual = fb.torque_actual
        if actual:
            sent = fb.torque_commanded
            if actual != sent or any(self._torque_over):
                self._check_torques(actual, sent)
            self._torque_prev = sent
            self.torque_check["checked"] += 1
        if fb.fault is not None and self._drive_fault is None:
            self._drive_fault = f"drive {fb.fault}"
        if self._drive_fault is not None:
            self._lengths = self._rates = (_NAN,) * self._m
            return
        # rho0 - offset is constant: one add per cable
        base = self._base
        if base is None:
            off = self._offsets or self._zero
            base = self._base = tuple(r - o for r, o in zip(self._rho0, off, strict=True))
        self._lengths = tuple(map(_add, base, payout))
        if self.velocity == "drive":
            self._rates = tuple(fb.payout_rate)
        else:
            inv = 1.0 / self.dt
            self._rates = tuple([(a - b) * inv for a, b in zip(payout, self._payout,
                                                                strict=True)])
        self._payout = tuple(payout)

    def _check_torques(self, actual: Sequence[float], sent: Sequence[float]) -> None:
        """Count, per drive, the periods whose reported torque differs from both its last
        two commands by more than the tolerance; latch a drive fault at torque_periods."""
        tol = self.torque_tolerance
        prev = self._torque_prev
        over = self._torque_over
        record = self.torque_check
        for i, a in enumerate(actual):
            r = min(abs(a - sent[i]), abs(a - prev[i]))
            if r > record["largest_residual"]:
                record["largest_residual"] = r
            if r > tol:
                over[i] += 1
                if over[i] >= self.torque_periods and self._drive_fault is None:
                    self._drive_fault = (
                        f"drive {i} ({self.drives.name}) does not follow its torque command: "
                        f"it reports {a:.4f} N m, commanded {sent[i]:.4f} N m, for "
                        f"{over[i]} periods (tolerance {tol:g} N m); every drive quick-stopped")
            else:
                over[i] = 0

    def _read_sensor(self) -> None:
        reading = None
        wait_newer = self._wait_newer
        if wait_newer is not None:
            try:
                reading = wait_newer(self._seq, self.sensor_timeout)
            except DriverError:
                reading = None
        if reading is None:
            reading = self.sensor.read()
        self._seq = reading.sequence
        if reading.fault is not None:
            self._sensor_fault = f"sensor {reading.fault} (status 0x{reading.status:08X})"
            self._force = (_NAN, _NAN, _NAN)
        else:
            self._sensor_fault = None
            self._force = reading.force

    def _require_active(self, what: str) -> None:
        if self.state != "active":
            raise DeviceError(f"{what}: the hardware device is {self.state}, expected active")

    @property
    def n_cables(self) -> int:
        """Number of cables m."""
        return self._m

    def read_cable_lengths(self) -> list[float]:
        """This period's encoder lengths rho_i0 + payout_i - offset_i [m] (NaN on a drive
        fault).

        Raises:
            DeviceError: The device is not active.
        """
        if self.state != "active":
            self._first_use("read_cable_lengths")
        if self._pending:
            self._finish()
        return list(self._lengths)

    def read_cable_velocities(self) -> list[float]:
        """This period's cable rates [m/s], positive pays out (NaN on a drive fault).

        Raises:
            DeviceError: The device is not active.
        """
        if self.state != "active":
            self._first_use("read_cable_velocities")
        if self._pending:
            self._finish()
        return list(self._rates)

    def read_force(self) -> tuple[float, float, float]:
        """This period's sensor force, user on handle, base frame [N] (NaN on a sensor fault).

        Raises:
            DeviceError: The device is not active.
        """
        if self.state != "active":
            self._first_use("read_force")
        if self._pending:
            self._finish()
        return self._force

    def command_torques(self, torques: Sequence[float]) -> None:
        """Store the winding torques [N m] (positive pulls) for the next :meth:`advance`.

        Raises:
            DeviceError: Not m torques, a non-finite one, or the device is not active.
        """
        if self.state != "active":
            self._first_use("command_torques")
        if len(torques) != self._m:
            raise DeviceError(f"command_torques: got {len(torques)} torques: expected "
                              f"{self._m} [N m]")
        cmd = tuple(map(float, torques))
        s = sum(cmd)
        if not s - s == 0.0:
            raise DeviceError(f"command_torques: {list(cmd)}: expected finite torques [N m]")
        self._command = cmd

    def advance(self, dt: float) -> None:
        """One period: send the torques, SYNC, take every drive's feedback, then the sensor's
        record. A driver error does not raise: it becomes a latched drive fault (NaN readings,
        :meth:`fault`), so that the supervisor stops the device through its ramp.

        Raises:
            DeviceError: dt is not the control period, or the device is not active.
        """
        if self.state != "active":
            self._first_use("advance")
        if abs(dt - self.dt) > 1e-9 * self.dt:
            raise DeviceError(f"advance: dt = {dt!r} s: expected the control period "
                              f"{self.dt!r} s")
        if self._pending:  # nobody read the last period's answers: take them first
            self._finish()
        cmd = self._command
        t0 = time.perf_counter()
        if self.pipeline:
            self._steps += 1
            if self._drive_fault is None:
                self._sent = cmd
                try:
                    self.drives.start_cycle(cmd)  # type: ignore[attr-defined]
                except DriverError as exc:
                    self._stop_on_drive_fault(exc)
                else:
                    self._pending = True
                    self._wait = time.perf_counter() - t0
                    return
            self._read_sensor()
            self._wait = time.perf_counter() - t0
            return
        if self._drive_fault is None:
            self._sent = cmd
            self._take_or_stop(self.drives.cycle, cmd)
        self._wait = self._read_sensor_timed() - t0
        self._steps += 1

    def _take_or_stop(self, exchange: Callable[..., Any], *args: Any) -> None:
        """Take the drives' feedback from ``exchange(*args)``; a driver error, or a fault the
        feedback reports, is latched and stops every drive (:meth:`_stop_on_drive_fault`)."""
        try:
            fb = exchange(*args)
        except DriverError as exc:
            self._stop_on_drive_fault(exc)
        else:
            self._take(fb)
            if self._drive_fault is not None:
                self._stop_on_drive_fault()

    def _read_sensor_timed(self) -> float:
        """Take the sensor's record, timing it into :attr:`sensor_time`; returns the
        ``time.perf_counter()`` after it."""
        t1 = time.perf_counter()
        self._read_sensor()
        t2 = time.perf_counter()
        #: The last period's wall time taking the sensor's record [s] (with
        #: ``sensor_lockstep``, mostly the wait for the record sent after the SYNC).
        self.sensor_time = t2 - t1
        return t2

    def _stop_on_drive_fault(self, exc: DriverError | None = None) -> None:
        """Latch a drive fault and stop: ``exc``'s, unless a fault is latched already (the
        first one is kept); the lengths and rates become NaN (the supervisor asks
        :meth:`fault`) and every drive quick-stops."""
        if exc is not None and self._drive_fault is None:
            self._drive_fault = f"drive {exc}"
        self._lengths = self._rates = (_NAN,) * self._m
        self.quick_stop()

    def _finish(self) -> None:
        """Take the answers of the SYNC that :meth:`advance` sent (``pipeline``): the drives'
        feedback, then the sensor's record; a driver error becomes a latched drive fault and
        a quick stop, as in :meth:`advance`."""
        if not self._pending:
            return
        self._pending = False
        t0 = time.perf_counter()
        self._take_or_stop(self.drives.finish_cycle)  # type: ignore[attr-defined]
        self._wait += self._read_sensor_timed() - t0

    def time(self) -> float:
        """Periods since activation times dt [s] (activates a device opened by
        :meth:`from_config` on its first call)."""
        if self.state == "configured" and self.activate_on_first_use:
            self.activate()
        return self._steps * self.dt

    def quick_stop(self) -> None:
        """Quick stop every drive now (power stage off, whatever the torque commands): the
        reaction to a drive fault, and the supervisor's emergency when a motor ignores its
        torque commands. Latches a drive fault; later periods no longer exchange with the
        drives. Never raises (errors go to :attr:`errors`)."""
        if self._drive_fault is None:
            self._drive_fault = "drive quick stop commanded (a motor ignored its torque)"
        self._lengths = self._rates = (_NAN,) * self._m
        self._sent = self._zero
        self._pending = False  # its answers are not waited for (the driver drains them)
        if self.state in ("active", "deactivating"):
            try:
                self.drives.quick_stop()
            except DriverError as exc:
                self.errors.append(str(exc))

    def fault(self) -> str | None:
        """The latched drive fault, else the current sensor fault, else ``None`` (after the
        answers of a pending exchange are taken)."""
        if self._pending:
            self._finish()
        return self._drive_fault or self._sensor_fault

    def diagnostics(self) -> dict[str, object]:
        """``commanded_torques`` (m) [N m]: the torques last sent to the drives;
        ``exchange_time`` [s]: the last period's wall time in the drive and sensor exchange
        (mostly waiting on the wire; with ``pipeline``, the sending in :meth:`advance` and
        the taking of the answers at the next reading); ``sensor_sequence``: the record's
        sequence number."""
        return {"commanded_torques": self._sent, "exchange_time": self._wait,
                "sensor_sequence": float(self._seq)}

    def diagnostics_values(self) -> tuple[float, ...]:
        """:meth:`diagnostics` flat."""
        return (*self._sent, self._wait, float(self._seq))

    @property
    def offsets(self) -> tuple[float, ...] | None:
        """The drives' payouts at home [m] (encoder offsets), once homed."""
        return self._offsets


def home_device(hardware: Any, out: Any, *, spec: Any = None, dt: float = 1e-3
                ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """``cablehaptics home``: with the handle held at the home pose, connect, take the drives'
    payouts there (the encoder offsets) and write them with the initial lengths rho_i0 into the
    home file ``out``; a later ``home = "FILE"`` in ``[hardware]`` uses them instead of taking
    offsets at activation.

    Returns:
        ``(initial_lengths, offsets)`` [m].

    Raises:
        ConfigurationError: A bad hardware file, or a backend other than ``hardware``.
        DriverError: The hardware did not come up or answer.
    """
    from ..device.backends import read_hardware_config
    from ..device.spec import DeviceSpec, load_device, paper_device
    from ..errors import ConfigurationError
    from .config import HardwareConfig, write_home_file

    if spec is None:
        spec = paper_device()
    elif not isinstance(spec, DeviceSpec):
        spec = load_device(spec)
    table = read_hardware_config(hardware)
    if table is None or table.data.get("backend", "hardware") != "hardware":
        raise ConfigurationError("hardware.backend", None if table is None else
                                 table.data.get("backend"), "'hardware' (a real device to home)",
                                 source=None if table is None else table.source)
    cfg = HardwareConfig.from_table(table, reel_radius=float(spec.reel.radius), rate=1.0 / dt)
    sensor, drives = cfg.build_drivers()
    dev = HardwareDevice(spec, sensor, drives, dt=dt, initial_lengths=cfg.initial_lengths,
                         realtime=cfg.realtime)
    try:
        dev.configure()
        offsets = dev.home()
    finally:
        dev.close()
    rho0 = tuple(float(v) for v in dev.spec.initial_lengths)
    write_home_file(out, rho0, offsets, note="taken with the handle held at the home pose")
    return rho0, offsets
