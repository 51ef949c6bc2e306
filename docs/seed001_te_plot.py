"""Draw docs/seed001_te.png: the transmission error of stdlib seed001_ptu_te and its
Hann-windowed spectrum over 16 mesh cycles of steady running (C backend; needs matplotlib).

    python docs/seed001_te_plot.py
"""

from pathlib import Path

import matplotlib
import numpy as np

import ptmc

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

MESH_HZ, CYCLES, DT = 12.5, 16, 2e-4  # mesh frequency [Hz], FFT window, output step [s]


def main() -> None:
    model = ptmc.load("stdlib:seed001_ptu_te")
    run = model.simulate(1.5 + CYCLES / MESH_HZ, dt_out=DT)
    t = np.asarray(run["time"])
    te = np.asarray(run["hypoid.te_angle"]) * 1e6  # [µrad]
    keep = (t >= 1.5 - 1e-9) & (t < 1.5 + CYCLES / MESH_HZ - 1e-9)
    x = te[keep]
    window = np.hanning(len(x))
    amp = 2 * np.abs(np.fft.rfft((x - x.mean()) * window)) / window.sum()
    f = np.fft.rfftfreq(len(x), DT)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.5))
    top.plot(t, te, lw=0.8)
    top.axvspan(t[keep][0], t[keep][-1], color="0.9", label="FFT window (16 mesh cycles)")
    top.set_xlabel("time [s]")
    top.set_ylabel("TE θ_ring − (33/90)·θ_pinion [µrad]")
    top.set_title("seed001_ptu_te: transmission error (ramp to 25 rpm, 15 N·m)")
    steady = te[t > 0.5]
    top.set_ylim(np.percentile(steady, 0.1) - 20, np.percentile(steady, 99.9) + 20)
    top.legend(loc="lower right")
    low = f <= 60
    bottom.stem(f[low], amp[low], basefmt=" ")
    for n, value, label in ((1, 13, "thesis model and test: 13"), (2, 9, "thesis model: 9"),
                            (2, 2, "test: 2")):
        bottom.plot(n * MESH_HZ, value, "x", ms=9, mew=2, label=f"{label} µrad")
    for n in (1, 2):
        i = np.argmin(abs(f - n * MESH_HZ))
        bottom.annotate(f"{amp[i]:.1f}", (f[i], amp[i]), xytext=(5, 5),
                        textcoords="offset points")
    bottom.set_xlabel("frequency [Hz] (mesh frequency 12.5 Hz)")
    bottom.set_ylabel("amplitude [µrad] (Hann)")
    bottom.legend()
    fig.tight_layout()
    fig.savefig(Path(__file__).with_name("seed001_te.png"), dpi=110)


if __name__ == "__main__":
    main()
