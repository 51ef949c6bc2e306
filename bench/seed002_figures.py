"""The figures and numbers of docs/seeds.md (seed 002): stdlib seed002_fwd_creep (two-stage clutch
damper) and seed002_fwd_creep_3stage, 2 s in the C backend (output every 20 us, to resolve the
impacts), the steady state 1–2 s.

    python bench/seed002_figures.py [OUTDIR]   (default: docs/)

Writes seed002_speeds.png (engine and hub speed, damper working angle, creeping speed),
seed002_spectra.png (engine and hub speed spectra) and seed002_rattle.png (rattle forces of
the four unloaded pairs), and prints the numbers the doc's table quotes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import ptmc  # noqa: E402

T_END, T_FROM = 2.0, 1.0  # s
MODELS = {"two-stage": "seed002_fwd_creep", "three-stage": "seed002_fwd_creep_3stage"}
PAIRS = ("Fm2", "Fm3", "Fm4", "Fm5")


def simulate() -> dict:
    return {key: ptmc.load(f"stdlib:{name}").simulate(T_END, backend="c", dt_out=2e-5)
            for key, name in MODELS.items()}


def report(runs: dict) -> None:
    for key, r in runs.items():
        _, where, count = np.unique(r.time, return_inverse=True, return_counts=True)
        w = (count[where] == 1) & (r.time >= T_FROM)  # the output grid, not event rows
        engine, hub, v = r["engine_rpm"][w], r["hub_rpm"][w], r["car.v"][w]
        twist = r["twist_deg"][w]
        print(f"{key}: engine {engine.mean():.1f} rpm, {np.ptp(engine):.1f} rpm p-p; hub "
              f"{hub.mean():.1f} rpm, {np.ptp(hub):.1f} rpm p-p; car {v.min():.4f}-"
              f"{v.max():.4f} m/s; damper {twist.min():.2f}-{twist.max():.2f} deg")
        for column in ("engine_rpm", "hub_rpm"):
            found = r.spectrum(column, t_from=T_FROM, t_to=T_END, peaks=12).peaks
            print(f"  {column} peaks:", ", ".join(f"{p.x:.0f} Hz {p.amplitude:.3g}"
                                                   for p in sorted(found, key=lambda p: p.x)))
        late = r.time >= T_FROM  # every row: the maxima of the short impacts
        print("  rattle force [N], min/max:", ", ".join(
            f"{pair} {r[pair][late].min():.0f}/{r[pair][late].max():.0f}" for pair in PAIRS))


def speeds(runs: dict, out: Path) -> None:
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex="col")
    for col, (key, r) in enumerate(runs.items()):
        ax = axes[0, col]
        ax.plot(r.time, r["engine_rpm"], lw=0.7, label="engine")
        ax.plot(r.time, r["hub_rpm"], lw=0.7, label="clutch hub")
        ax.set_ylim(740, 870)
        ax.set_title(f"{key} clutch damper")
        ax.set_ylabel("speed [rpm]")
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[1, col]
        ax.plot(r.time, r["twist_deg"], lw=0.7, color="C2")
        bounds = (("phi_p1", 8.0),) if col == 0 else (("phi_p0", 3.0), ("phi_p1", 14.0))
        for name, angle in bounds:  # the stage boundaries of the models' dampers [deg]
            ax.axhline(angle, ls="--", lw=0.8, color="k")
            ax.text(1.9, angle + 0.25, name, fontsize=8, ha="right")
        ax.set_ylim(2, 15)
        ax.set_ylabel("damper angle [deg]")
        ax = axes[2, col]
        ax.plot(r.time, r["car.v"], lw=0.9, color="C3")
        ax.axhspan(1.8, 1.815, color="0.9", label="seed: 1.8–1.815 m/s")
        ax.set_ylim(1.795, 1.835)
        ax.set_ylabel("vehicle [m/s]")
        ax.set_xlabel("time [s]")
        ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "seed002_speeds.png", dpi=90)
    plt.close(fig)


SEED_LINES = {  # the seed's labelled peaks [Hz, rpm]: figures 27, 28, 37, 38
    ("two-stage", "engine_rpm"): [(13.43, 3.365), (26.86, 32.91), (53.1, 5.622)],
    ("two-stage", "hub_rpm"): [(13.43, 0.4571), (26.86, 1.637), (53.1, 1.428),
                               (106.2, 0.6226), (159.3, 0.9256)],
    ("three-stage", "engine_rpm"): [(13.43, 2.101), (26.86, 32.15), (53.1, 6.058)],
    ("three-stage", "hub_rpm"): [(13.43, 0.09349), (26.86, 0.9167), (53.1, 0.1485)],
}


def spectra(runs: dict, out: Path) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    for col, (key, r) in enumerate(runs.items()):
        for row, column in enumerate(("engine_rpm", "hub_rpm")):
            ax = axes[row, col]
            s = r.spectrum(column, t_from=T_FROM, t_to=T_END)
            ax.semilogy(s.x, np.maximum(s.amplitude, 1e-4), lw=0.8, label="ptmc")
            f, a = zip(*SEED_LINES[key, column], strict=True)
            ax.semilogy(f, a, "rv", ms=6, label="seed (labelled peaks)")
            ax.set_xlim(0, 200 if row == 0 else 400)
            ax.set_ylim(1e-3, 100)
            ax.set_title(f"{key}: {'engine' if row == 0 else 'clutch hub'} speed")
            ax.set_ylabel("amplitude [rpm]")
            ax.set_xlabel("frequency [Hz]")
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "seed002_spectra.png", dpi=90)
    plt.close(fig)


def rattle(runs: dict, out: Path) -> None:
    fig, axes = plt.subplots(4, 2, figsize=(11, 9), sharex=True)
    for col, (key, r) in enumerate(runs.items()):
        for row, pair in enumerate(PAIRS):
            ax = axes[row, col]
            ax.plot(r.time, r[pair], lw=0.5)
            ax.set_xlim(T_FROM, T_END)
            ax.set_ylim(-600, 600)
            ax.set_ylabel(f"F_m{pair[-1]} [N]")
            if row == 0:
                ax.set_title(f"{key} clutch damper")
        axes[-1, col].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(out / "seed002_rattle.png", dpi=90)
    plt.close(fig)


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent.parent / "docs"
    runs = simulate()
    report(runs)
    speeds(runs, out)
    spectra(runs, out)
    rattle(runs, out)


if __name__ == "__main__":
    main()
