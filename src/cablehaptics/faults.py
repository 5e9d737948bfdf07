"""The one fault vocabulary: every fault and event name, what detects it, what it triggers, and
which of them a simulated device can inject.

The safety supervisor (:mod:`cablehaptics.runtime.safety`) logs these names as events and applies
their ``action``; the simulated device (:meth:`cablehaptics.simulation.SimulatedDevice.
schedule_fault`) injects the ``injectable`` ones under the same names, so that an injected
``encoder_jump`` is detected as the event ``encoder_jump``. Nothing else defines a fault name.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "CABLE_SLACK",
    "CONTROLLER_ERROR",
    "DRIVE_FAULT",
    "ENCODER_FREEZE",
    "ENCODER_FROZEN",
    "ENCODER_JUMP",
    "FAULTS",
    "FORCE_IMBALANCE",
    "INJECTABLE_FAULTS",
    "LOOP_OVERRUN",
    "LOOP_OVERRUN_SUSTAINED",
    "OPERATOR_STOP",
    "SENSOR_FAULT",
    "SENSOR_FAULTS",
    "SENSOR_NAN",
    "SENSOR_SATURATED",
    "SENSOR_STALE",
    "TORQUE_IGNORED",
    "TORQUE_NOT_FOLLOWED",
    "TORQUE_SATURATION",
    "TORQUE_SATURATION_SUSTAINED",
    "WORKSPACE_EXIT",
    "Fault",
]

SENSOR_NAN = "sensor_nan"
SENSOR_STALE = "sensor_stale"
SENSOR_SATURATED = "sensor_saturated"
ENCODER_JUMP = "encoder_jump"
WORKSPACE_EXIT = "workspace_exit"
CABLE_SLACK = "cable_slack"
TORQUE_SATURATION = "torque_saturation"
TORQUE_SATURATION_SUSTAINED = "torque_saturation_sustained"
LOOP_OVERRUN = "loop_overrun"
LOOP_OVERRUN_SUSTAINED = "loop_overrun_sustained"
CONTROLLER_ERROR = "controller_error"
SENSOR_FAULT = "sensor_fault"
DRIVE_FAULT = "drive_fault"
ENCODER_FROZEN = "encoder_frozen"
OPERATOR_STOP = "operator_stop"
TORQUE_NOT_FOLLOWED = "torque_not_followed"
FORCE_IMBALANCE = "force_imbalance"
#: Injected only (a simulated or emulated device's fault; the supervisor sees its effect, which
#: it reports as ``encoder_frozen``).
ENCODER_FREEZE = "encoder_freeze"
TORQUE_IGNORED = "torque_ignored"


@dataclass(frozen=True)
class Fault:
    """One kind of fault and its defined behaviour.

    Attributes:
        name: Event name, for example ``"encoder_jump"``.
        action: ``"hold"``, ``"ramp"``, ``"stop"`` or ``"log"`` (logged, command unchanged).
        description: What detects it.
        injection: What a simulated device does when it is injected, or ``""`` if it cannot be
            injected.
        parameters: The injection's parameters (names accepted by ``schedule_fault``).
    """

    name: str
    action: str
    description: str
    injection: str = ""
    parameters: tuple[str, ...] = ()

    @property
    def injectable(self) -> bool:
        """Whether a simulated device can inject this fault."""
        return bool(self.injection)


#: Every fault the supervisor detects (and the simulated device can inject), by event name.
FAULTS: dict[str, Fault] = {
    f.name: f
    for f in (
        Fault(SENSOR_NAN, "hold", "a force, length or rate reading is not finite",
              "the force reads (nan, nan, nan)", ("duration",)),
        Fault(SENSOR_STALE, "hold", "the force reading did not change for stale_steps steps",
              "the force reading freezes at its last value before at_time", ("duration",)),
        Fault(SENSOR_SATURATED, "hold", "a force component reached the sensor's range",
              "each axis reads +-range (the sign of the true reading)", ("duration",)),
        Fault(ENCODER_JUMP, "stop", "a cable length jumped faster than max_cable_speed",
              "cable `cable`'s encoder jumps by `size` [m] (rounded to whole counts)",
              ("cable", "size")),
        Fault(WORKSPACE_EXIT, "ramp", "the platform left the workspace (hull minus margin)"),
        Fault(CABLE_SLACK, "stop", "FK residual above slack_residual, or a reel runs away",
              "cable `cable` is cut: detached from the platform, it never pulls again",
              ("cable",)),
        Fault(TORQUE_SATURATION, "log", "a torque demand exceeded tau_max"),
        Fault(TORQUE_SATURATION_SUSTAINED, "ramp", "torque saturated for saturation_timeout"),
        Fault(LOOP_OVERRUN, "log", "a real-time period ended after its deadline"),
        Fault(LOOP_OVERRUN_SUSTAINED, "stop", "overrun_limit consecutive overruns"),
        Fault(CONTROLLER_ERROR, "stop", "the controller raised or gave non-finite torques"),
        Fault(SENSOR_FAULT, "hold", "the device reports a force sensor fault (status word, "
              "stale stream, saturation)"),
        Fault(DRIVE_FAULT, "stop", "the device reports a drive fault (EMCY, lost feedback)"),
        Fault(ENCODER_FROZEN, "stop", "a cable's length stayed bit-identical for follow_steps "
              "periods while the controller wound it in at over follow_speed"),
        Fault(TORQUE_NOT_FOLLOWED, "stop", "the device reports a drive whose own torque "
              "report (CiA 402 torque actual 0x6077) does not follow its commands; the device "
              "has quick-stopped every drive"),
        Fault(FORCE_IMBALANCE, "stop", "the momentum of the platform and reels disagreed with "
              "the commanded torques, sensor force and weight by more than momentum_limit"),
        Fault(OPERATOR_STOP, "stop", "Ctrl-C (SIGINT) or request_stop()"),
        Fault(ENCODER_FREEZE, "stop", "injected only: detected as encoder_frozen",
              "cable `cable`'s encoder reads its last length before at_time, rate 0",
              ("cable",)),
        Fault(TORQUE_IGNORED, "stop", "injected only: detected as torque_not_followed from "
              "the drive's torque report (CiA 402), or as force_imbalance by the momentum "
              "check (hardware sessions; opt-in on the simulated device)",
              "cable `cable`'s motor keeps its last torque before at_time", ("cable",)),
    )
}

#: The names a simulated device can inject, in table order.
INJECTABLE_FAULTS: tuple[str, ...] = tuple(n for n, f in FAULTS.items() if f.injectable)
#: The injectable faults of the force sensor (they accept ``duration``).
SENSOR_FAULTS: tuple[str, ...] = (SENSOR_NAN, SENSOR_STALE, SENSOR_SATURATED)
