"""Single-sided amplitude spectra of simulated signals, over time or over the angle of a
rotating node (order spectra).

Steps, for a signal x(t) given at the rows of a results table:

1. *Event rows dropped*: a run with events writes two rows at every event time (before and
   after); every row whose time occurs more than once is dropped, leaving the output grid.
2. *Uniform grid*: the samples in the half-open interval [t_from, t_to) on a grid of the
   rows' own spacing dt (their median interval, refined by a fit of the times on the grid
   they lie on): N = floor((t_to − t_from)/dt) samples at
   t_from + k·dt. A grid time that is a row's time (to 1e-9·dt) takes the row's value
   exactly; any other is interpolated linearly between its neighbours (``resampled``).
3. *Mean removed*, then multiplied by the window w (periodic form, length N).
4. *Amplitude*: A_k = 2·|X_k| / Σw with X the DFT of the windowed samples, at
   f_k = k/(N·dt) for k = 0 … floor(N/2) (A_0 and, for even N, the Nyquist bin without the
   factor 2). Dividing by Σw corrects the window's coherent gain, so a sine whose frequency
   falls on a bin (a whole number of periods in the record) gives its amplitude exactly,
   with every window, provided other sines lie at least ``WINDOWS[w].width`` bins away.
   Between bins the peak bin shows less: the scalloping loss, at worst (half a bin off)
   ``WINDOWS[w].scalloping`` of the amplitude.

Order spectra (``orders_of``): the node's angle θ(t) (its ``NODE.phi`` column, or the
integral of ``NODE.w``) must be strictly monotonic over the interval (the node turns one way).
The record is truncated to a whole number R of revolutions from t_from and resampled at S
equal angle steps per revolution (S about the number of time samples per revolution, even),
by cubic splines of t(θ) and of x(t); the DFT then gives amplitudes at orders k/R (cycles
per revolution of the node). Cubic-spline resampling is accurate to O(h⁴) in the sample
interval h: order amplitudes are exact only to that order, not to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import UsageError


@dataclass(frozen=True)
class Window:
    scipy_name: str
    width: int          # bins either side of a peak to which an on-bin sine leaks
    scalloping: float   # worst relative amplitude loss of a sine half a bin off (fraction)


WINDOWS = {
    "rect": Window("boxcar", 0, 0.3634),
    "hann": Window("hann", 1, 0.1511),
    "hamming": Window("hamming", 1, 0.1817),
    "blackman": Window("blackman", 2, 0.1188),
    "flattop": Window("flattop", 4, 0.0011),
}
"""The windows by name (scipy's periodic forms). ``scalloping``: the amplitude loss of a
sine half a bin off, far from 0 Hz (rect 36.3 % = 1 − 2/π, hann 15.1 %, hamming 18.2 %,
blackman 11.9 %, flattop 0.11 %)."""

MIN_SAMPLES = 8
DEFAULT_PEAKS = 10
PEAK_FLOOR = 1e-3
"""A peak is a local maximum of the amplitude whose prominence (its height above the
higher of the lowest points between it and a larger value on either side) is at least
PEAK_FLOOR of the largest amplitude; of two peaks closer than the window's main lobe
(2·width + 1 bins) the larger is kept."""
GRID_TOLERANCE = 1e-9  # a grid time within this many intervals of a row's time is that row


@dataclass(frozen=True)
class Peak:
    x: float          # frequency [Hz] or order
    amplitude: float


@dataclass(frozen=True)
class Spectrum:
    """An amplitude spectrum: ``x`` are frequencies [Hz] (``axis`` ``frequency_hz``) or
    orders (``axis`` ``order``, per revolution of ``reference``); ``amplitude`` in ``unit``.
    ``resolution``: the bin spacing (Hz, or orders). ``resampled``: whether samples were
    interpolated (step 2 of the module docstring)."""

    column: str
    unit: str
    window: str
    axis: str
    x: np.ndarray
    amplitude: np.ndarray
    peaks: list[Peak]
    samples: int
    t_from: float
    t_to: float
    resolution: float
    resampled: bool
    reference: str | None = None
    revolutions: int | None = None
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        key = self.axis
        doc = {"column": self.column, "unit": self.unit, "window": self.window,
               "from_s": self.t_from, "to_s": self.t_to, "samples": self.samples,
               "resolution": self.resolution, "resampled": self.resampled,
               key: self.x.tolist(), "amplitude": self.amplitude.tolist(),
               "peaks": [{key: p.x, "amplitude": p.amplitude} for p in self.peaks]}
        if self.reference is not None:
            doc.update(reference=self.reference, revolutions=self.revolutions)
        return doc


def spectrum(time: np.ndarray, values: np.ndarray, *, column: str = "", unit: str = "",
             t_from: float | None = None, t_to: float | None = None, window: str = "hann",
             angle: np.ndarray | None = None, reference: str | None = None,
             peaks: int = DEFAULT_PEAKS) -> Spectrum:
    """The amplitude spectrum of ``values`` sampled at ``time`` [s] (see the module
    docstring); with ``angle`` (the reference node's angle [rad] at the same rows) the order
    spectrum. Bad requests are :class:`UsageError`."""
    if window not in WINDOWS:
        raise UsageError(f"unknown window '{window}' (windows: {', '.join(WINDOWS)})")
    if peaks < 1:
        raise UsageError(f"the number of peaks must be positive, not {peaks}")
    time, values = np.asarray(time, float), np.asarray(values, float)
    if angle is not None:
        angle = np.asarray(angle, float)
    keep = _unique_rows(time)
    time, values = time[keep], values[keep]
    angle = angle[keep] if angle is not None else None
    if len(time) < MIN_SAMPLES or np.any(np.diff(time) <= 0):
        raise UsageError(f"a spectrum needs at least {MIN_SAMPLES} rows at increasing times "
                         f"(after dropping event rows: {len(time)})")
    if not (np.all(np.isfinite(values)) and np.all(np.isfinite(time))):
        raise UsageError(f"column '{column}' has values that are not finite numbers")
    start = float(time[0]) if t_from is None else float(t_from)
    end = float(time[-1]) if t_to is None else float(t_to)
    if not (np.isfinite(start) and np.isfinite(end)) or start < time[0] - 1e-12 or \
            end > time[-1] + 1e-12 or not end > start:
        raise UsageError(f"the interval [{start:g}, {end:g}) s must lie within the results' "
                         f"times [{time[0]:g}, {time[-1]:g}] s and not be empty")
    dt = _interval(time)
    count = int(np.floor((end - start) / dt * (1 + 1e-12) + GRID_TOLERANCE))
    if count < MIN_SAMPLES:
        raise UsageError(f"[{start:g}, {end:g}) s holds {count} samples of {dt:g} s: a "
                         f"spectrum needs at least {MIN_SAMPLES}")
    grid = start + dt * np.arange(count)
    x, resampled = _on_grid(time, values, grid, dt)
    if angle is None:
        amplitude = amplitude_spectrum(x, window)
        freqs = np.fft.rfftfreq(count, dt)
        found = find_peaks(freqs, amplitude, peaks, separation=_lobe(window))
        return Spectrum(column, unit, window, "frequency_hz", freqs, amplitude, found, count,
                        start, start + count * dt, 1.0 / (count * dt), resampled)
    return _order_spectrum(time, values, angle, start, start + count * dt, column, unit,
                           window, reference, peaks)


def amplitude_spectrum(x: np.ndarray, window: str) -> np.ndarray:
    """Single-sided amplitudes of uniformly sampled ``x`` (mean removed, window gain
    corrected): bins k = 0 … floor(N/2)."""
    import scipy.signal
    n = len(x)
    w = scipy.signal.get_window(WINDOWS[window].scipy_name, n, fftbins=True)
    X = np.fft.rfft((x - np.mean(x)) * w)
    amplitude = 2.0 * np.abs(X) / np.sum(w)
    amplitude[0] /= 2.0
    if n % 2 == 0:
        amplitude[-1] /= 2.0
    return amplitude


def find_peaks(x: np.ndarray, amplitude: np.ndarray, count: int = DEFAULT_PEAKS,
               floor: float = PEAK_FLOOR, separation: int = 1) -> list[Peak]:
    """The ``count`` largest local maxima of ``amplitude`` whose prominence reaches ``floor``
    of the largest amplitude, at least ``separation`` points apart (of two closer ones the
    larger is kept), largest first. An end point counts when above its neighbour."""
    import scipy.signal
    a = np.asarray(amplitude, float)
    if a.size == 0 or not np.max(a) > 0:
        return []
    padded = np.concatenate([[-np.inf], a, [-np.inf]])  # end points may be peaks
    found, _ = scipy.signal.find_peaks(np.where(np.isfinite(padded), padded, -1.0),
                                       prominence=floor * float(np.max(a)),
                                       distance=max(1, separation))
    found = found - 1
    ranked = found[np.argsort(-a[found], kind="stable")][:count]
    return [Peak(float(x[k]), float(a[k])) for k in ranked]


def _lobe(window: str) -> int:
    return 2 * WINDOWS[window].width + 1


def _interval(time: np.ndarray) -> float:
    """The rows' grid interval: the median interval, refined as the least-squares slope of
    the times against their grid indices (so that rounding in the written times does not
    accumulate along a long record)."""
    guess = float(np.median(np.diff(time)))
    index = np.round((time - time[0]) / guess)
    on_grid = np.abs(time - time[0] - index * guess) <= 1e-3 * guess
    k, t = index[on_grid], time[on_grid]
    if len(k) < 2 or np.ptp(k) == 0:
        return guess
    return float(np.polyfit(k, t, 1)[0])


def _unique_rows(time: np.ndarray) -> np.ndarray:
    """Rows whose time occurs once (event rows come in pairs at one time)."""
    _, inverse, counts = np.unique(time, return_inverse=True, return_counts=True)
    return counts[inverse] == 1


def _on_grid(time: np.ndarray, values: np.ndarray, grid: np.ndarray, dt: float
             ) -> tuple[np.ndarray, bool]:
    k = np.clip(np.searchsorted(time, grid), 1, len(time) - 1)
    nearest = np.where(np.abs(time[k - 1] - grid) <= np.abs(time[k] - grid), k - 1, k)
    exact = np.abs(time[nearest] - grid) <= GRID_TOLERANCE * dt
    out = np.interp(grid, time, values)
    out[exact] = values[nearest[exact]]
    return out, not bool(np.all(exact))


def _order_spectrum(time, values, angle, start, end, column, unit, window, reference,
                    peaks) -> Spectrum:
    from scipy.interpolate import CubicSpline
    inside = (time >= start - 1e-12) & (time <= end + 1e-12)
    t, x, theta = time[inside], values[inside], angle[inside]
    step = np.diff(theta)
    if not (np.all(step > 0) or np.all(step < 0)):
        raise UsageError(f"the angle of '{reference}' is not strictly monotonic in "
                         f"[{start:g}, {end:g}) s (it stands still or turns back): an order "
                         "spectrum needs a node that turns one way")
    theta = np.abs(theta - theta[0])
    revolutions = int(np.floor(theta[-1] / (2 * np.pi) * (1 + 1e-12)))
    if revolutions < 1:
        raise UsageError(f"'{reference}' turns {theta[-1] / (2 * np.pi):.3g} revolutions in "
                         f"[{start:g}, {end:g}) s: an order spectrum needs at least one")
    per_rev = max(MIN_SAMPLES, 2 * int(np.ceil(len(t) * 2 * np.pi / theta[-1] / 2)))
    count = revolutions * per_rev
    phi = 2 * np.pi * np.arange(count) / per_rev
    t_of_phi = CubicSpline(theta, t)(phi)
    resampled = CubicSpline(t, x)(t_of_phi)
    amplitude = amplitude_spectrum(resampled, window)
    orders = np.arange(len(amplitude)) / revolutions
    return Spectrum(column, unit, window, "order", orders, amplitude,
                    find_peaks(orders, amplitude, peaks, separation=_lobe(window)), count, start,
                    float(np.interp(2 * np.pi * revolutions, theta, t)), 1.0 / revolutions,
                    True, reference, revolutions)


def column_unit(name: str) -> str:
    """The SI unit of a results column by its name (``.phi`` rad, ``.w`` rad/s, ``.tau``
    N*m, ``energy.*`` J); "" when the name does not say (a probe)."""
    if name.startswith("energy."):
        return "J"
    for suffix, unit in ((".phi", "rad"), (".w", "rad/s"), (".tau", "N*m")):
        if name.endswith(suffix):
            return unit
    return ""
