"""The experiments of Section V (and beyond), their metrics, executors and the HTML report."""

from .executor import DaskExecutor, Executor, ProcessExecutor, SerialExecutor, make_executor

__all__ = ["DaskExecutor", "Executor", "ProcessExecutor", "SerialExecutor", "make_executor"]
