"""Plots an engineer reads: the chosen signals of a run over time, one panel per quantity.

By default the speeds of the nodes with inertia, the torques of the elements that carry
load and the probes; ``signals`` picks others by name pattern (``"engine.w,wheel*.w"``,
``"*.tau"``, a probe name). Every line has its own colour and line style (ten colours,
then the same ten dashed, dash-dotted, dotted), the legend sits outside the axes, and the
events of the run (clutch lock and slip, dog engagement, lash contact) are marked and
labelled at their times. Speeds are in rad/s or rpm, angles in rad or deg, as asked.

matplotlib is an optional extra (``pip install 'ptmc[plot]'``); without it
:func:`plot_results` raises :class:`PlotUnavailable` with a one-line message.
"""

from __future__ import annotations

import fnmatch
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import UsageError, option
from .results import Results

RAD_S_TO_RPM = 30.0 / np.pi
RAD_TO_DEG = 180.0 / np.pi
SPEED_UNITS = {"rad/s": 1.0, "rpm": RAD_S_TO_RPM}
ANGLE_UNITS = {"rad": 1.0, "deg": RAD_TO_DEG}
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")  # matplotlib's tab10
LINESTYLES = ("-", "--", "-.", ":")
# an element "carries load" when its largest torque exceeds this fraction of the largest
# torque of all elements (a damper to ground at rest, an open coupling do not)
LOAD_FRACTION = 1e-6
LABELLED_EVENTS = 12  # groups of events labelled by name; more are marked and counted
EVENT_GROUP = 0.02  # events closer than this fraction of the time span share one label


class PlotUnavailable(ImportError):
    """matplotlib is not installed."""


def line_style(k: int) -> dict[str, Any]:
    """Colour and line style of the k-th line: 40 distinct combinations, then repeated
    with circle, square, triangle markers."""
    style: dict[str, Any] = {"color": COLOURS[k % len(COLOURS)],
                             "linestyle": LINESTYLES[(k // len(COLOURS)) % len(LINESTYLES)]}
    rounds = k // (len(COLOURS) * len(LINESTYLES))
    if rounds:
        style.update(marker="os^"[(rounds - 1) % 3], markevery=0.1, markersize=4)
    return style


def select_signals(results: Results, signals: str | list[str] | None = None) -> list[str]:
    """The columns to plot, in the order of the results. ``signals``: comma-separated
    name patterns (``*`` and ``?`` as in file names); None: the default selection (speeds
    of nodes with inertia, torques of elements that carry load, probes). A pattern that
    matches nothing is a UsageError that lists the signals."""
    names = list(results.columns)
    if signals is None:
        return _default_signals(results)
    patterns = [p.strip() for p in (signals.split(",") if isinstance(signals, str)
                                    else signals) if p.strip()]
    if not patterns:
        raise UsageError(f"{option('signals')}: give at least one signal name or pattern")
    chosen: set[str] = set()
    for pattern in patterns:
        found = fnmatch.filter(names, pattern)
        if not found:
            raise UsageError(f"{option('signals')}: '{pattern}' matches no signal "
                             f"(signals: {', '.join(names)})")
        chosen.update(found)
    return [n for n in names if n in chosen]


def _default_signals(results: Results) -> list[str]:
    massless = set(results.metadata.get("massless", ()))
    speeds = [f"{n}.w" for n in results.nodes
              if n not in massless and f"{n}.w" in results.columns]
    peaks = {e: float(np.max(np.abs(results.torque(e)))) if len(results.time) else 0.0
             for e in results.elements if f"{e}.tau" in results.columns}
    largest = max(peaks.values(), default=0.0)
    torques = [f"{e}.tau" for e in peaks if largest > 0 and peaks[e] > LOAD_FRACTION * largest]
    return [*speeds, *torques, *(p for p in results.probes if p in results.columns)]


def _panel(name: str, unit: str, speed_unit: str, angle_unit: str
           ) -> tuple[str, str, float]:
    """(panel title, axis label, factor from SI) of a column."""
    if name.endswith(".w") and unit == "rad/s":
        return "speed", f"speed [{speed_unit}]", SPEED_UNITS[speed_unit]
    if name.endswith(".phi") and unit == "rad":
        return "angle", f"angle [{angle_unit}]", ANGLE_UNITS[angle_unit]
    if name.endswith(".tau"):
        return "torque", "torque [N·m]", 1.0
    if unit == "rad/s":
        return "speed", f"speed [{speed_unit}]", SPEED_UNITS[speed_unit]
    if unit == "rad":
        return "angle", f"angle [{angle_unit}]", ANGLE_UNITS[angle_unit]
    if unit == "N*m":
        return "torque", "torque [N·m]", 1.0
    return f"unit {unit}", f"{name} [{unit if unit not in ('1', '') else '-'}]", 1.0


def plot_results(results: Results, path: str | Path | None = None, *,
                 signals: str | list[str] | None = None, speed_unit: str = "rad/s",
                 angle_unit: str = "rad", events: bool = True, title: str | None = None):
    """Plot a run; write a PNG to ``path`` (if given) and return the matplotlib Figure.

    ``signals``: see :func:`select_signals`. ``speed_unit``: ``"rad/s"`` or ``"rpm"``;
    ``angle_unit``: ``"rad"`` or ``"deg"``. ``events``: mark the event times (vertical
    lines, labelled with the element and its new mode)."""
    if speed_unit not in SPEED_UNITS:
        raise UsageError(f"{option('speed_unit')} is rad/s or rpm, not '{speed_unit}'")
    if angle_unit not in ANGLE_UNITS:
        raise UsageError(f"{option('angle_unit')} is rad or deg, not '{angle_unit}'")
    if results.batch:
        raise UsageError("plot one run at a time: results.member(k)")
    names = select_signals(results, signals)
    try:
        import matplotlib
        if path is not None:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise PlotUnavailable("plotting needs matplotlib: pip install 'ptmc[plot]'") from None
    panels: dict[str, list[tuple[str, str, float]]] = {}
    for name in names:
        key, label, factor = _panel(name, results.units.get(name, ""), speed_unit, angle_unit)
        panels.setdefault(key, []).append((name, label, factor))
    order = {"speed": 0, "angle": 1, "torque": 2}  # then probe units, as they come
    panels = dict(sorted(panels.items(), key=lambda kv: order.get(kv[0], 3)))
    if not panels:
        panels["none"] = []
    longest = max(len(rows) for rows in panels.values())
    fig, axes = plt.subplots(len(panels), 1, sharex=True, squeeze=False,
                             figsize=(10 + (1.5 if longest > 12 else 0),
                                      1.2 + 2.6 * len(panels)), layout="constrained")
    k = 0
    for ax, (key, rows) in zip(axes[:, 0], panels.items(), strict=True):
        for name, _label, factor in rows:
            ax.plot(results.time, results[name] * factor, label=name, linewidth=1.2,
                    **line_style(k))
            k += 1
        if rows:  # a panel of probes in one unit names the probe when it is alone
            ax.set_ylabel(rows[0][1] if len(rows) == 1 or not key.startswith("unit ")
                          else rows[0][1].split(" ", 1)[1])
        ax.grid(True, alpha=0.3)
        if rows:
            ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0),
                      borderaxespad=0.0, ncol=1 if len(rows) <= 16 else 2, frameon=False)
        else:
            ax.text(0.5, 0.5, "no signal to plot", transform=ax.transAxes, ha="center")
    axes[-1, 0].set_xlabel("time [s]")
    count = len(results.events)
    heading = title or results.model
    if events and count:
        span = float(results.time[-1] - results.time[0]) if len(results.time) else 1.0
        groups = _mark_events(axes[:, 0], results.events, span)
        heading += f" ({count} event{'s' if count != 1 else ''}"
        heading += (f"; the first {LABELLED_EVENTS} of {groups} groups labelled)"
                    if groups > LABELLED_EVENTS else ")")
    fig.suptitle(heading)
    if path is not None:
        fig.savefig(path, dpi=110, format="png")
        plt.close(fig)
    return fig


def _mark_events(axes, log: list[tuple[float, str, str, str]], span: float) -> int:
    """A dotted vertical line at every event time in every panel, and along the top panel
    a label (element → new mode) for each of the first LABELLED_EVENTS groups of events
    closer together than EVENT_GROUP of the time span; the number of groups."""
    times = sorted({float(t) for t, *_ in log})
    for ax in axes:
        for t in times:
            ax.axvline(t, color="0.35", linestyle=":", linewidth=0.9, zorder=0)
    groups: list[tuple[float, list[str]]] = []
    for t, element, _, new in sorted(log, key=lambda e: e[0]):
        label = f"{element} → {new}"
        if groups and t - groups[-1][0] <= EVENT_GROUP * span:
            if label not in groups[-1][1]:
                groups[-1][1].append(label)
        else:
            groups.append((float(t), [label]))
    for t, labels in groups[:LABELLED_EVENTS]:
        text = ", ".join(labels[:3]) + (f" +{len(labels) - 3}" if len(labels) > 3 else "")
        axes[0].annotate(text, xy=(t, 1.0), xycoords=("data", "axes fraction"),
                         xytext=(2, -4), textcoords="offset points", rotation=90,
                         va="top", ha="left", fontsize="x-small", color="0.2",
                         bbox={"facecolor": "white", "alpha": 0.75, "edgecolor": "none",
                               "pad": 1.0})
    return len(groups)
