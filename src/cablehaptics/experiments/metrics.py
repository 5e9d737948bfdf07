"""Signal metrics shared by the experiments: sine fits, bandwidth, bounces, passivity, oscillation.

Every function here is pure (arrays in, numbers out) and checks its input, raising
:class:`~cablehaptics.errors.ConfigurationError` naming the argument on malformed data, so that a
bad recording gives a clear message rather than a numpy traceback or a silent NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigurationError

__all__ = [
    "SineFit",
    "apex_heights",
    "bandwidth_3db",
    "contact_restitution",
    "felt_stiffness",
    "force_direction_jumps",
    "high_frequency_rms",
    "limit_cycle_amplitude",
    "port_energy",
    "reference_apex_heights",
    "sine_fit",
    "tracking_delay",
]


@dataclass(frozen=True)
class SineFit:
    """Least-squares fit y(t) ~ offset + slope t + amplitude sin(2 pi f t + phase).

    Attributes:
        frequency: The fitted frequency f [Hz] (given, not estimated).
        amplitude: Amplitude of the sine, in the unit of y (>= 0).
        phase: Phase of the sine [rad], in (-pi, pi].
        offset: Constant term at the first sample time, in the unit of y.
        slope: Linear drift term, in the unit of y per second.
        residual_rms: RMS of what the fit leaves unexplained, in the unit of y.
    """

    frequency: float
    amplitude: float
    phase: float
    offset: float
    slope: float
    residual_rms: float


def _vector(name: str, value: ArrayLike, *, min_length: int = 1) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(name, value, "a 1-D array of numbers") from exc
    if arr.ndim != 1 or arr.size < min_length:
        raise ConfigurationError(
            name, f"shape {arr.shape}", f"a 1-D array of at least {min_length} numbers"
        )
    if not np.all(np.isfinite(arr)):
        raise ConfigurationError(name, "non-finite samples", "finite numbers")
    return arr


def _positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ConfigurationError(name, value, "a positive number")
    if not math.isfinite(value):
        raise ConfigurationError(name, value, "a finite positive number")
    return float(value)


def sine_fit(timepts: ArrayLike, values: ArrayLike, frequency: float) -> SineFit:
    """Fit a sine of known frequency plus an offset and a linear drift, by linear least squares.

    Args:
        timepts: Sample times t [s], shape (n,), n >= 5.
        values: Samples y(t), shape (n,), any unit.
        frequency: Frequency f of the sine [Hz].

    Returns:
        The fit; its amplitude and phase give the signal's gain and phase at f.

    Raises:
        ConfigurationError: If the arrays are malformed or of different lengths, or f <= 0.
    """
    t = _vector("timepts", timepts, min_length=5)
    y = _vector("values", values, min_length=5)
    if t.shape != y.shape:
        raise ConfigurationError("values", f"{y.size} samples", f"{t.size} samples, one per time")
    f = _positive("frequency", frequency)
    w = 2.0 * math.pi * f
    t0 = t - t[0]
    basis = np.column_stack([np.ones_like(t0), t0, np.sin(w * t0), np.cos(w * t0)])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    offset, slope, s, c = (float(v) for v in coef)
    residual = y - basis @ coef
    # s sin(wt) + c cos(wt) = A sin(wt + phi) with A = hypot(s, c), phi = atan2(c, s); the phase is
    # referred to t = 0 (not t[0]) so that fits of two signals on the same window compare.
    phase = math.atan2(c, s) - w * t[0]
    phase = math.atan2(math.sin(phase), math.cos(phase))
    return SineFit(
        frequency=f,
        amplitude=math.hypot(s, c),
        phase=phase,
        offset=offset,
        slope=slope,
        residual_rms=float(np.sqrt(np.mean(residual**2))),
    )


def bandwidth_3db(frequencies: ArrayLike, gain_db: ArrayLike) -> float | None:
    """The -3 dB bandwidth: where the gain first falls below -3 dB, interpolated in log frequency.

    Args:
        frequencies: Increasing test frequencies [Hz], shape (n,).
        gain_db: Tracking gain at each frequency [dB], shape (n,).

    Returns:
        The bandwidth [Hz], or ``None`` if the gain never falls below -3 dB in the tested range
        (the bandwidth is then above ``frequencies[-1]``). If the very first point is already below
        -3 dB, the first frequency is returned.

    Raises:
        ConfigurationError: On malformed or non-increasing frequencies.
    """
    f = _vector("frequencies", frequencies)
    g = _vector("gain_db", gain_db)
    if f.shape != g.shape:
        raise ConfigurationError(
            "gain_db", f"{g.size} values", f"{f.size} values, one per frequency"
        )
    if np.any(f <= 0) or np.any(np.diff(f) <= 0):
        raise ConfigurationError("frequencies", f.tolist(), "positive, strictly increasing [Hz]")
    below = np.nonzero(g < -3.0)[0]
    if below.size == 0:
        return None
    k = int(below[0])
    if k == 0:
        return float(f[0])
    lf0, lf1 = math.log(f[k - 1]), math.log(f[k])
    frac = (-3.0 - g[k - 1]) / (g[k] - g[k - 1])
    return float(math.exp(lf0 + frac * (lf1 - lf0)))


def contact_restitution(mass: float, stiffness: float, damping: float) -> float:
    """Coefficient of restitution of a linear spring-damper (Kelvin-Voigt) penalty contact.

    A point mass m meeting a contact of stiffness K and damping c leaves it, after half a damped
    period pi / omega_d, with the speed ratio e = exp(-zeta pi / sqrt(1 - zeta^2)) where
    zeta = c / (2 sqrt(K m)) (gravity neglected during the short contact).

    Args:
        mass: Object mass m [kg].
        stiffness: Contact stiffness K [N/m].
        damping: Total damping acting during contact c [N s/m] (>= 0).

    Returns:
        e in (0, 1].

    Raises:
        ConfigurationError: If a value is not positive (damping: negative), or zeta >= 1, for which
            the contact does not bounce.
    """
    m = _positive("mass", mass)
    k = _positive("stiffness", stiffness)
    if isinstance(damping, bool) or not isinstance(damping, int | float) or not damping >= 0:
        raise ConfigurationError("damping", damping, "a non-negative number [N s/m]")
    zeta = damping / (2.0 * math.sqrt(k * m))
    if zeta >= 1.0:
        raise ConfigurationError(
            "damping", damping, f"less than critical damping 2 sqrt(K m) = {2 * math.sqrt(k * m):g}"
        )
    return math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))


def reference_apex_heights(drop_height: float, restitution: float, count: int) -> list[float]:
    """Apex heights of a free ball after each bounce: h_k = h_0 e^(2k), k = 1..count [m]."""
    h0 = _positive("drop_height", drop_height)
    if not 0.0 < restitution <= 1.0:
        raise ConfigurationError("restitution", restitution, "a number in (0, 1]")
    return [h0 * restitution ** (2 * k) for k in range(1, int(count) + 1)]


def apex_heights(heights: ArrayLike, *, min_height: float = 1e-3, return_indices: bool = False):
    """Apex heights of the flights after each bounce, from a sampled height signal.

    A flight is a maximal run of samples with positive height (above the contact surface); its
    apex is its highest sample. The first run (the drop) is skipped, and so is a last run that
    ends still rising (cut off by the end of the recording). Counting stops at the first apex
    below ``min_height``, where the object settles and noise makes chatter.

    Args:
        heights: Height of the object above the contact surface [m], shape (n,).
        min_height: Smallest apex counted [m].
        return_indices: Return the sample indices of the apexes instead of their heights.

    Returns:
        Apex heights [m] (or their indices), one per completed bounce, in order.
    """
    h = _vector("heights", heights, min_length=3)
    flying = h > 0.0
    edges = np.diff(flying.astype(np.int8))
    starts = list(np.nonzero(edges == 1)[0] + 1)
    ends = list(np.nonzero(edges == -1)[0] + 1)
    if flying[0]:
        starts.insert(0, 0)
    if flying[-1]:
        ends.append(h.size)
    apexes: list[float] = []
    indices: list[int] = []
    for i, (a, b) in enumerate(zip(starts, ends, strict=True)):
        if i == 0 and a == 0:
            continue  # the drop itself
        seg = h[a:b]
        k = int(np.argmax(seg))
        if b == h.size and k == seg.size - 1:
            break  # recording ends while still rising
        if seg[k] < min_height:
            break
        apexes.append(float(seg[k]))
        indices.append(int(a + k))
    return indices if return_indices else apexes


def tracking_delay(
    timepts: ArrayLike,
    reference: ArrayLike,
    signal: ArrayLike,
    *,
    max_delay: float,
    resolution: float,
) -> float:
    """The delay d of ``signal`` behind ``reference``: the d minimising sum (s(t) - r(t - d))^2.

    A grid search over d in [-max_delay, max_delay] with step ``resolution``, the reference
    interpolated linearly (held at its end values outside its span). A negative d is a lead.

    Args:
        timepts: Sample times [s], shape (n,), increasing.
        reference: The reference r at ``timepts``, shape (n,).
        signal: The signal s at ``timepts``, shape (n,).
        max_delay: Largest |d| searched [s].
        resolution: Grid step [s].

    Returns:
        d [s].
    """
    t = _vector("timepts", timepts, min_length=3)
    r = _vector("reference", reference, min_length=3)
    y = _vector("signal", signal, min_length=3)
    if not t.shape == r.shape == y.shape:
        raise ConfigurationError("signal", f"{y.size} samples", f"{t.size} samples, like timepts")
    if np.any(np.diff(t) <= 0):
        raise ConfigurationError("timepts", "non-increasing samples", "increasing times [s]")
    span = _positive("max_delay", max_delay)
    step = _positive("resolution", resolution)
    delays = np.arange(-span, span + 0.5 * step, step)
    cost = [float(np.sum((y - np.interp(t - d, t, r)) ** 2)) for d in delays]
    return float(delays[int(np.argmin(cost))])


def force_direction_jumps(forces: ArrayLike, *, min_force: float = 1e-6) -> NDArray[np.float64]:
    """Angle between consecutive force vectors [deg], for steps where both are non-zero.

    Args:
        forces: Force samples [N], base frame, shape (n, 3).
        min_force: Norm below which a force counts as zero [N].

    Returns:
        Angles [deg], shape (n - 1,), with 0 where either force is zero.
    """
    try:
        f = np.asarray(forces, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError("forces", forces, "an (n, 3) array [N]") from exc
    if f.ndim != 2 or f.shape[1] != 3 or not np.all(np.isfinite(f)):
        raise ConfigurationError("forces", f"shape {f.shape}", "an (n, 3) array of finite forces")
    norm = np.linalg.norm(f, axis=1)
    a, b = f[:-1], f[1:]
    both = (norm[:-1] > min_force) & (norm[1:] > min_force)
    cos = np.einsum("ij,ij->i", a, b) / np.where(both, norm[:-1] * norm[1:], 1.0)
    return np.where(both, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))), 0.0)


def port_energy(
    timepts: ArrayLike, forces: ArrayLike, velocities: ArrayLike
) -> NDArray[np.float64]:
    """Passivity observer: energy into the device over its port, E(t) = int_0^t f . v dt [J].

    A passive device starting at rest keeps E(t) >= 0 at all times (it can return at most the
    energy it was given); E going negative means the device generated energy.

    Args:
        timepts: Sample times [s], shape (n,).
        forces: Force of the user on the handle [N], base frame, shape (n, 3).
        velocities: Handle velocity [m/s], base frame, shape (n, 3).

    Returns:
        E at each sample [J], shape (n,), trapezoidal rule, E[0] = 0.
    """
    t = _vector("timepts", timepts, min_length=2)
    f = np.asarray(forces, dtype=float)
    v = np.asarray(velocities, dtype=float)
    for name, arr in (("forces", f), ("velocities", v)):
        if arr.shape != (t.size, 3) or not np.all(np.isfinite(arr)):
            raise ConfigurationError(name, f"shape {arr.shape}", f"({t.size}, 3) finite numbers")
    power = np.einsum("ij,ij->i", f, v)
    energy = np.zeros_like(t)
    energy[1:] = np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))
    return energy


def high_frequency_rms(values: ArrayLike, dt: float, cutoff_hz: float) -> float:
    """RMS of the part of a signal above a cut-off frequency (FFT brick-wall high-pass).

    The signal's mean and linear trend are removed first, and a Hann window limits leakage from
    the slow content into the high bins; the window's power loss is compensated.

    Args:
        values: Uniformly sampled signal, shape (n,), any unit.
        dt: Sample period [s].
        cutoff_hz: Cut-off frequency [Hz].

    Returns:
        RMS of the content above the cut-off, in the unit of the signal.
    """
    y = _vector("values", values, min_length=4)
    step = _positive("dt", dt)
    fc = _positive("cutoff_hz", cutoff_hz)
    n = y.size
    t = np.arange(n)
    y = y - np.polyval(np.polyfit(t, y, 1), t)
    window = np.hanning(n)
    spectrum = np.fft.rfft(y * window)
    freqs = np.fft.rfftfreq(n, step)
    power = np.abs(spectrum) ** 2
    # Parseval for the one-sided spectrum: sum over bins, doubling all but DC and Nyquist.
    weight = np.full(power.shape, 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    high = freqs > fc
    energy = float(np.sum(weight[high] * power[high])) / n
    return math.sqrt(energy / float(np.sum(window**2)))


def limit_cycle_amplitude(values: ArrayLike, dt: float, *, window: float, cutoff_hz: float = 5.0):
    """Oscillation amplitude at the end of a record, and whether it is sustained.

    Compares the high-passed RMS (above ``cutoff_hz``) of the last ``window`` seconds with the
    window before it. A decaying oscillation shrinks from one window to the next; a limit cycle
    keeps (or grows) its amplitude.

    Args:
        values: Uniformly sampled signal, shape (n,), any unit (for example a penetration [m]).
        dt: Sample period [s].
        window: Length of each comparison window [s]; the record must hold two.
        cutoff_hz: Oscillations slower than this are ignored [Hz].

    Returns:
        ``(last_rms, previous_rms)`` in the unit of the signal.
    """
    y = _vector("values", values, min_length=8)
    step = _positive("dt", dt)
    w = _positive("window", window)
    k = round(w / step)
    if k < 4 or 2 * k > y.size:
        raise ConfigurationError(
            "window",
            window,
            f"between {4 * step:g} s and half the record ({y.size * step / 2:g} s)",
        )
    last = high_frequency_rms(y[-k:], step, cutoff_hz)
    previous = high_frequency_rms(y[-2 * k : -k], step, cutoff_hz)
    return last, previous


def felt_stiffness(
    forces: ArrayLike, displacements: ArrayLike, first: slice, second: slice
) -> float:
    """Felt stiffness: force change over TRUE displacement change between two holds [N/m].

    k = (mean F over ``second`` - mean F over ``first``) / (mean x over ``second`` - mean x over
    ``first``), with F the force of the hand on the handle along the pressing direction [N] and x
    the true handle displacement along it [m] (both signed the same way, so a stiff surface gives
    k > 0).

    Args:
        forces: F per sample [N], shape (n,).
        displacements: x per sample [m], shape (n,).
        first, second: The sample windows of the two holds (for example 10 N then 30 N).

    Raises:
        ConfigurationError: On mismatched arrays, empty windows or no displacement change.
    """
    f = _vector("forces", forces, min_length=2)
    x = _vector("displacements", displacements, min_length=2)
    if f.shape != x.shape:
        raise ConfigurationError("displacements", f"shape {x.shape}", f"shape {f.shape}")
    a, b = f[first], f[second]
    xa, xb = x[first], x[second]
    if a.size == 0 or b.size == 0:
        raise ConfigurationError("window", (first, second), "two non-empty sample windows")
    dx = float(xb.mean() - xa.mean())
    if dx == 0.0:
        raise ConfigurationError("displacements", dx, "a displacement change between the holds")
    return float((b.mean() - a.mean()) / dx)
