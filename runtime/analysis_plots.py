"""PNG plots of the frequency-domain analyses: mode shapes, frequency responses, spectra,
Campbell diagrams, order-response curves and pole maps.

Every function takes plain numbers (numpy arrays, lists), writes one PNG and returns None.
matplotlib is an optional extra (``pip install 'ptmc[plot]'``); without it every function
raises :class:`~ptmc.runtime.plot.PlotUnavailable` with a one-line message.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .plot import PlotUnavailable

DPI = 110
PEAK_COLOUR = "tab:red"
MAX_LABELLED_PEAKS = 8  # peaks annotated with their value in one axis (all are marked)


def _pyplot():
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise PlotUnavailable("plotting needs matplotlib: pip install 'ptmc[plot]'") from None
    return plt


def _save(fig, path: str | Path) -> None:
    fig.savefig(path, dpi=DPI)
    import matplotlib.pyplot as plt
    plt.close(fig)


def _mark_peaks(ax, x: Sequence[float], y: Sequence[float], fmt,
                separation: float = 0.04) -> None:
    """Red markers on every peak; the largest MAX_LABELLED_PEAKS that lie at least
    ``separation`` of the x range from a larger labelled one also get ``fmt(x, y)``."""
    if not len(x):
        return
    ax.plot(x, y, "v", color=PEAK_COLOUR, markersize=7, zorder=5, label="peaks")
    lo, hi = ax.get_xlim()
    span = max(hi - lo, 1e-300)
    labelled: list[float] = []
    for k in np.argsort(np.asarray(y))[::-1]:
        if len(labelled) == MAX_LABELLED_PEAKS:
            break
        if any(abs(x[k] - other) < separation * span for other in labelled):
            continue
        labelled.append(x[k])
        # a label near the right edge goes to the left of its marker, inside the axes
        across = ax.transAxes.inverted().transform(ax.transData.transform((x[k], y[k])))[0]
        right = across > 0.8
        ax.annotate(fmt(x[k], y[k]), (x[k], y[k]), textcoords="offset points",
                    xytext=(-6 if right else 4, 6), ha="right" if right else "left",
                    fontsize="small", color=PEAK_COLOUR)


# ---- mode shapes ------------------------------------------------------------------------

def plot_mode_shapes(path: str | Path, nodes: Sequence[str], shapes: np.ndarray,
                     titles: Sequence[str], *, title: str,
                     eliminated: Sequence[bool] = ()) -> None:
    """One panel per mode: the amplitude of every node (``shapes[k]``, normalised to a
    largest |amplitude| of 1) along the driveline, nodes in declaration order; nodes that
    a constraint eliminates (``eliminated``) are drawn hollow."""
    plt = _pyplot()
    count = len(titles)
    if count == 0:
        raise ValueError("no modes to plot")
    columns = 1 if count <= 4 else 2
    rows = -(-count // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.8 * columns + 1.5, 2.1 * rows + 1.0),
                             sharex=True, squeeze=False)
    x = np.arange(len(nodes))
    for k in range(rows * columns):
        ax = axes[k % rows][k // rows]
        if k >= count:
            ax.set_visible(False)
            continue
        ax.axhline(0.0, color="0.6", linewidth=0.8)
        ax.plot(x, shapes[k], "-", color="tab:blue")
        hollow = np.asarray(eliminated if len(eliminated) else [False] * len(nodes), bool)
        ax.plot(x[~hollow], shapes[k][~hollow], "o", color="tab:blue",
                label="coordinate" if k == 0 else None)
        if hollow.any():
            ax.plot(x[hollow], shapes[k][hollow], "o", markerfacecolor="white",
                    color="tab:blue", label="eliminated by a constraint" if k == 0 else None)
        ax.set_ylim(-1.15, 1.15)
        ax.set_title(titles[k], fontsize="medium", loc="left")
        ax.set_ylabel("amplitude [-]")
        ax.grid(True, alpha=0.3)
        ax.set_xticks(x)
        ax.set_xticklabels(nodes, rotation=30 if len(nodes) > 4 else 0, ha="right"
                           if len(nodes) > 4 else "center", fontsize="small")
    for ax in axes[-1]:
        ax.set_xlabel("node along the driveline")
        ax.tick_params(labelbottom=True)
    if np.any(eliminated):
        axes[0][0].legend(loc="best", fontsize="small", framealpha=0.9)
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)


# ---- spectra ------------------------------------------------------------------------------

def plot_spectrum(path: str | Path, x: np.ndarray, amplitude: np.ndarray,
                  peak_x: Sequence[float], peak_amplitude: Sequence[float], *, axis: str,
                  unit: str, title: str) -> None:
    """Amplitude against frequency [Hz] (``axis`` ``frequency_hz``) or order, on a
    logarithmic amplitude axis (down to 1e-6 of the largest value), peaks marked."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 4.8))
    a = np.asarray(amplitude, float)
    top = float(np.max(a)) if a.size and np.max(a) > 0 else 1.0
    ax.semilogy(x, np.maximum(a, top * 1e-6), color="tab:blue", linewidth=1.0,
                label="amplitude")
    ax.set_ylim(top * 1e-6, top * 3)
    xlabel = "order [cycles/rev]" if axis == "order" else "frequency [Hz]"
    ax.set_xlim(float(np.min(x)), float(np.max(x)))
    _mark_peaks(ax, peak_x, peak_amplitude, lambda px, py: f"{px:.5g}: {py:.3g}")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(f"amplitude [{unit}]" if unit else "amplitude")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower right", fontsize="small", framealpha=0.9)
    ax.set_title(title, fontsize="medium")
    fig.tight_layout()
    _save(fig, path)


# ---- frequency response -------------------------------------------------------------------

def plot_bode(path: str | Path, frequency_hz: np.ndarray, magnitude: np.ndarray,
              phase_deg: np.ndarray, peak_f: Sequence[float], peak_m: Sequence[float], *,
              unit: str, title: str) -> None:
    """Bode diagram: |H| on log-log axes above the phase [deg], logarithmic frequency axis
    (linear when the range spans less than a factor 3), resonance peaks marked."""
    plt = _pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6.4), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 2]})
    f = np.asarray(frequency_hz, float)
    m = np.asarray(magnitude, float)
    positive = m[m > 0]
    floor = float(np.min(positive)) if positive.size else 1.0
    top.loglog(f, np.maximum(m, floor), color="tab:blue", linewidth=1.2, label="|H|")
    if f.size > 1 and f[-1] < 3 * f[0]:
        top.set_xscale("linear")
    top.set_xlim(float(f[0]), float(f[-1]))
    if positive.size:
        top.set_ylim(floor / 2, float(np.max(positive)) * 4)
    _mark_peaks(top, peak_f, peak_m, lambda px, py: f"{px:.4g} Hz: {py:.3g}")
    top.set_ylabel(f"magnitude [{unit}]")
    top.grid(True, which="both", alpha=0.3)
    top.legend(loc="best", fontsize="small", framealpha=0.9)
    bottom.plot(f, phase_deg, color="tab:green", linewidth=1.2)
    bottom.set_ylim(-190, 190)
    bottom.set_yticks([-180, -90, 0, 90, 180])
    bottom.set_ylabel("phase [deg]")
    bottom.set_xlabel("frequency [Hz]")
    bottom.grid(True, which="both", alpha=0.3)
    top.set_title(title, fontsize="medium")
    fig.tight_layout()
    _save(fig, path)


# ---- Campbell diagram and order response ----------------------------------------------------

_STATE_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown",
                  "tab:pink", "tab:olive", "tab:cyan")


def plot_campbell(path: str | Path, speed_range: tuple[float, float], orders: Sequence[float],
                  frequencies: dict[str, Sequence[tuple[int, float]]],
                  crossings: Sequence[tuple[float, float]], *, reference: str,
                  title: str) -> None:
    """Natural frequencies [Hz] (one colour per state) against the speed of ``reference``
    [rpm], the order lines f = k·n/60 (grey, labelled) and the crossings (red, labelled with
    their speed where the label does not cover another one's; all are marked)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 5.6))
    lo, hi = speed_range
    top = max([f for modes in frequencies.values() for _, f in modes] or [1.0])
    ymax = 1.25 * top
    for i, (state, modes) in enumerate(frequencies.items()):
        colour = _STATE_COLOURS[i % len(_STATE_COLOURS)]
        for j, (index, f) in enumerate(modes):
            ax.plot([lo, hi], [f, f], "-", color=colour, linewidth=1.4,
                    label=f"state {state}" if j == 0 else None)
            # states alternate between the left and the right end for their labels
            right = i % 2 == 1
            ax.annotate(f"mode {index}: {f:.4g} Hz", (hi if right else lo, f),
                        textcoords="offset points", xytext=(-4 if right else 4, 3),
                        ha="right" if right else "left", fontsize="x-small", color=colour)
    for k in orders:
        speeds = np.array([lo, hi])
        ax.plot(speeds, k * speeds / 60, "--", color="0.45", linewidth=1.0)
        # the label where the line leaves the plot (right edge or top)
        end = min(hi, ymax * 60 / k)
        ax.annotate(f"order {k:g}", (end, k * end / 60), textcoords="offset points",
                    xytext=(-48, -12 if end < hi else 4), fontsize="small", color="0.3")
    if crossings:
        xs, ys = zip(*crossings, strict=True)
        ax.plot(xs, ys, "o", color=PEAK_COLOUR, markersize=6, zorder=5,
                label="critical speeds")
        placed: list[tuple[float, float]] = []   # labels at least ~7 % / 4 % apart
        for x, y in sorted(crossings, key=lambda c: c[0]):
            u, v = (x - lo) / max(hi - lo, 1e-300), y / ymax
            if any(abs(u - a) < 0.07 and abs(v - b) < 0.04 for a, b in placed):
                continue
            placed.append((u, v))
            ax.annotate(f"{x:.0f} rpm", (x, y), textcoords="offset points", xytext=(4, -12),
                        fontsize="x-small", color=PEAK_COLOUR)
    ax.set_xlim(lo, hi)
    ax.set_ylim(0, ymax)
    ax.set_xlabel(f"speed of {reference} [rpm]")
    ax.set_ylabel("frequency [Hz]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize="small", framealpha=0.9)
    ax.set_title(title, fontsize="medium")
    fig.tight_layout()
    _save(fig, path)


def plot_order_response(path: str | Path, speed_rpm: np.ndarray,
                        curves: dict[str, tuple[str, np.ndarray]],
                        peaks: dict[str, Sequence[tuple[float, float]]], *, reference: str,
                        title: str) -> None:
    """Σ_k |Y_k| of each output against the speed of ``reference`` [rpm]: one panel per
    unit (torques, speeds), peaks marked."""
    plt = _pyplot()
    units = list(dict.fromkeys(unit for unit, _ in curves.values()))
    fig, axes = plt.subplots(len(units), 1, figsize=(9, 3.4 * len(units) + 1.0),
                             sharex=True, squeeze=False)
    for ax, unit in zip(axes[:, 0], units, strict=True):
        for name, (u, y) in curves.items():
            if u != unit:
                continue
            line, = ax.plot(speed_rpm, y, linewidth=1.3, label=name)
            marks = peaks.get(name, ())
            if marks:
                ax.plot([s for s, _ in marks], [a for _, a in marks], "v",
                        color=line.get_color(), markersize=6)
                s, a = marks[0]
                ax.annotate(f"{a:.3g} at {s:.0f} rpm", (s, a), textcoords="offset points",
                            xytext=(4, 5), fontsize="x-small", color=line.get_color())
        ax.set_ylabel(f"amplitude [{unit}]")
        largest = max((float(np.max(y)) for u, y in curves.values() if u == unit and len(y)),
                      default=1.0)
        ax.set_ylim(0, 1.15 * largest if largest > 0 else 1.0)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small", framealpha=0.9,
                  ncol=2 if sum(u == unit for u, _ in curves.values()) > 5 else 1)
    axes[-1, 0].set_xlabel(f"speed of {reference} [rpm]")
    axes[-1, 0].set_xlim(float(np.min(speed_rpm)), float(np.max(speed_rpm)))
    axes[0, 0].set_title(title, fontsize="medium")
    fig.tight_layout()
    _save(fig, path)
