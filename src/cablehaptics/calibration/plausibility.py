"""Is a calibration result explained by encoder noise? Catch data read in the wrong units.

A file of encoder counts read as metres still "calibrates": the solver finds some geometry, with a
residual of a hundred metres and anchor standard deviations of kilometres. Encoder noise and the
model errors of a real calibration (platform tilt, cable stretch, quantisation) are of the order of
a millimetre, so :func:`check_plausible` refuses a result whose RMS length residual or largest
anchor standard deviation is beyond generous limits, with a hint about the likely cause.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..errors import CalibrationError, ConfigurationError

if TYPE_CHECKING:
    from .result import CalibrationResult

__all__ = ["MAX_ANCHOR_STD", "MAX_RMS_RESIDUAL", "check_limits", "check_plausible"]

#: Default largest RMS length residual a calibration may have [m]: ten times the millimetre
#: that platform tilt and stretch cause on a haptic-size device.
MAX_RMS_RESIDUAL = 0.01
#: Default largest anchor standard deviation [m]: a metre is half the size of a haptic device,
#: a geometry the poses do not determine at all (a sparse calibration of the paper's device with
#: 30 poses and 15 degrees of tilt reaches 0.1 m; counts read as metres, kilometres).
MAX_ANCHOR_STD = 1.0


def check_limits(max_rms_residual: float, max_anchor_std: float) -> None:
    """Raise unless both limits of :func:`check_plausible` are positive finite numbers [m].

    Raises:
        ConfigurationError: Naming the limit.
    """
    for name, value in (("max_rms_residual", max_rms_residual),
                        ("max_anchor_std", max_anchor_std)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ConfigurationError(name, value, "a positive finite number [m]")


def check_plausible(
    result: CalibrationResult,
    *,
    units: str = "m",
    max_rms_residual: float = MAX_RMS_RESIDUAL,
    max_anchor_std: float = MAX_ANCHOR_STD,
) -> None:
    """Raise if the residual or the uncertainty is more than noise can explain.

    Args:
        result: The calibration result.
        units: The units the readings were given in (for the hint).
        max_rms_residual: Largest acceptable RMS length residual [m].
        max_anchor_std: Largest acceptable anchor standard deviation [m].

    Raises:
        ConfigurationError: If a limit is not a positive finite number.
        CalibrationError: If the RMS length residual or an anchor std exceeds its limit; the
            message says which, by how much, and what to check.
    """
    check_limits(max_rms_residual, max_anchor_std)
    hint = (
        "are these counts? (read counts with --units counts, reel angles with --units rad)"
        if units == "m"
        else "check --units, the device file's reel.radius, encoder_counts_per_turn and "
        "encoder_signs"
    )
    rms = result.rms_length_residual
    if not math.isfinite(rms) or rms > max_rms_residual:
        raise CalibrationError(
            f"the RMS length residual is {rms:.3g} m, more than the {max_rms_residual:g} m that "
            f"encoder noise and model errors can explain (--max-residual): {hint}"
        )
    std = np.asarray(result.anchor_std, dtype=float)
    worst = float(np.nanmax(std)) if std.size and np.isfinite(std).any() else 0.0
    if worst > max_anchor_std:
        raise CalibrationError(
            f"the largest anchor standard deviation is {worst:.3g} m, more than "
            f"{max_anchor_std:g} m (--max-std): the poses do not determine the geometry, or "
            f"{hint}"
        )
