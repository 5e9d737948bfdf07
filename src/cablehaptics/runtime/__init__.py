"""The runtime: the fixed-rate loop, the safety supervisor and the crash-safe run log.

It talks to a device only through :class:`~cablehaptics.device.Device`, so it cannot tell a
simulated device from hardware, and it depends on nothing else but the controller's step.
"""

from .controller import Controller, ControlResult
from .log import LOG_FORMAT, LOG_VERSION, LogWriter, RunLog, export_csv, load_log
from .loop import RunResult, TimingStats, log_columns, run_loop
from .progress import ProgressBar
from .safety import FAULTS, MODE_NAMES, Fault, SafetySupervisor

__all__ = [
    "FAULTS",
    "LOG_FORMAT",
    "LOG_VERSION",
    "MODE_NAMES",
    "ControlResult",
    "Controller",
    "Fault",
    "LogWriter",
    "ProgressBar",
    "RunLog",
    "RunResult",
    "SafetySupervisor",
    "TimingStats",
    "export_csv",
    "load_log",
    "log_columns",
    "run_loop",
]
