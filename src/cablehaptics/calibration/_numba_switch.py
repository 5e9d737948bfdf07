"""The ``HAVE_NUMBA`` switch of the calibration modules, found out only when first asked.

``schur``, ``problem`` and ``initial_estimate`` choose between their compiled and their numpy
formulation by a module attribute ``HAVE_NUMBA`` that tests may set. Reading it must not import
numba (the ``calibrate`` command runs without it), so each module takes its ``__getattr__``
(PEP 562) and its ``_have_numba`` from here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .. import _jit


def lazy_switch(namespace: dict[str, Any]) -> tuple[Callable[[str], Any], Callable[[], bool]]:
    """``(__getattr__, have_numba)`` for the module whose ``globals()`` is ``namespace``.

    ``__getattr__`` answers ``HAVE_NUMBA`` with :data:`cablehaptics._jit.HAVE_NUMBA` (numba looked
    up on that first question); ``have_numba()`` is the module's own ``HAVE_NUMBA`` once set
    (by a test), else the same lookup.
    """
    module = namespace["__name__"]

    def __getattr__(name: str) -> Any:
        if name == "HAVE_NUMBA":
            return _jit.HAVE_NUMBA
        raise AttributeError(f"module {module!r} has no attribute {name!r}")

    def have_numba() -> bool:
        flag = namespace.get("HAVE_NUMBA")
        return _jit.HAVE_NUMBA if flag is None else bool(flag)

    return __getattr__, have_numba
