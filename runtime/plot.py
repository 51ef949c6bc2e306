"""PNG plot of a run: node speeds [rpm] and element torques [N·m] over time.

matplotlib is an optional extra (``pip install 'ptmc[plot]'``); without it
:func:`plot_results` raises :class:`PlotUnavailable` with a one-line message.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .results import Results

RAD_S_TO_RPM = 30.0 / np.pi


class PlotUnavailable(ImportError):
    pass


def plot_results(results: Results, path: str | Path, *, title: str | None = None) -> None:
    """Write a two-panel PNG: speeds of every node, torques of every element."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise PlotUnavailable("plotting needs matplotlib: pip install 'ptmc[plot]'") from None
    if results.batch:
        raise ValueError("plot one run at a time (results.member(k))")
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(9, 6.5))
    for node in results.nodes:
        top.plot(results.time, results.speed(node) * RAD_S_TO_RPM, label=node)
    top.set_ylabel("speed [rpm]")
    for element in results.elements:
        bottom.plot(results.time, results.torque(element), label=element)
    bottom.set_ylabel("torque [N·m]")
    bottom.set_xlabel("time [s]")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(fontsize="small", ncol=min(4, len(ax.lines)), loc="best")
    fig.suptitle(title or results.model)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
