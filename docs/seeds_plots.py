"""Draw the plots of docs/seeds.md (seeds 000 and 003) and print the figures quoted there.

Run from the repository root: ``python docs/seeds_plots.py`` (needs matplotlib and a C
compiler; the runs use the C backend). Writes docs/seed000_at_shift.png,
docs/seed000_cvt.png and docs/seed003_htcvt.png.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import ptmc  # noqa: E402

DOCS = Path(__file__).resolve().parent
RPM = 30 / np.pi


def mark_events(axes, events) -> None:
    for ax in axes:
        for t, *_ in events:
            ax.axvline(t, color="0.6", lw=0.8, ls=":")


def at(r, name: str, t: float) -> float:
    return float(np.interp(t, r.time, r[name]))


def at_shift() -> None:
    r = ptmc.load("stdlib:seed000_at_shift").simulate(1.5, backend="c", dt_out=5e-4,
                                                       rtol=1e-8, atol=1e-10)
    t = r.time
    fig, ax = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    ax[0].plot(t, r["engine.w"] * RPM, label="engine")
    ax[0].plot(t, r["carrier.w"] * RPM, label="carrier (C3 drum side)")
    ax[0].plot(t, r["large_sun.w"] * RPM, label="large sun (band drum)")
    ax[0].set_ylabel("speed [rpm]")
    ax[0].legend(loc="center right")
    ax[0].set_title("seed000_at_shift: 2→3 upshift, band B2 → direct clutch C3")
    ax[1].plot(t, r["T_out"], color="C3", label="output (drive shaft) torque")
    ax[1].axhline(at(r, "T_out", 0.5), color="C3", lw=0.8, ls="--", label="2nd gear level")
    ax[1].axhline(at(r, "T_out", 0.5) / 1.4667, color="C2", lw=0.8, ls="--",
                  label="3rd gear level (2nd / 1.4667)")
    ax[1].set_ylabel("torque [N·m]")
    ax[1].legend(loc="upper left", fontsize=8)
    ax[2].plot(t, np.abs(r["B2.tau"]), label="|band B2 torque|")
    ax[2].plot(t, r["C3.tau"], label="clutch C3 torque")
    ax2 = ax[2].twinx()
    e = r.energies
    ax2.plot(t, e["dissipated.C3"] / 1e3, "k--", lw=1, label="C3 energy [kJ]")
    ax2.plot(t, e["dissipated.B2"] / 1e3, "k:", lw=1, label="B2 energy [kJ]")
    ax2.set_ylabel("dissipated [kJ]")
    ax[2].set_ylabel("torque [N·m]")
    ax[2].set_xlabel("time [s]")
    ax[2].legend(loc="upper left", fontsize=8)
    ax2.legend(loc="center right", fontsize=8)
    mark_events(ax, r.events)
    ax[0].set_xlim(0.3, 1.5)
    fig.tight_layout()
    fig.savefig(DOCS / "seed000_at_shift.png", dpi=90)
    phase = (t > 0.5) & (t < r.events[1][0])
    print("at_shift events", [(round(x[0], 4), *x[1:]) for x in r.events])
    print("at_shift T_out before", at(r, "T_out", 0.5), "dip", r["T_out"][phase].min(),
          "peak", r["T_out"].max(), "E_C3", e["dissipated.C3"][-1], "E_B2",
          e["dissipated.B2"][-1], "engine rpm", at(r, "engine.w", 0.5) * RPM,
          at(r, "engine.w", 1.0) * RPM)


def cvt() -> None:
    model = ptmc.load("stdlib:seed000_cvt")
    r = model.simulate(3.0, backend="c", dt_out=0.002, method="rk4", dt=4e-4)
    t = r.time
    fig, ax = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    ax[0].plot(t, r["ratio_map"], label="contact ratio R (input/output toroid)")
    ax[0].plot(t, r["overall"], label="overall (engine/propeller)")
    ax[0].set_ylim(0, 6)
    ax[0].legend()
    ax[0].set_title("seed000_cvt: low regime (LVC), regime change at 2 s, high regime (HVC)")
    for name in ("toroid_in.w", "roller.w", "toroid_out.w", "carrier.w"):
        ax[1].plot(t, r[name], label=name.split(".")[0])
    ax[1].axhline(0, color="k", lw=0.5)
    ax[1].set_ylabel("speed [rad/s], clockwise")
    ax[1].legend(loc="lower left", fontsize=8, ncol=4)
    ax[2].plot(t, r["propeller.tau"], label="propeller torque")
    ax[2].plot(t, r["engine_torque.tau"], label="engine torque")
    ax[2].set_ylabel("torque [N·m]")
    ax[2].set_xlabel("time [s]")
    ax[2].legend()
    mark_events(ax, r.events)
    fig.tight_layout()
    fig.savefig(DOCS / "seed000_cvt.png", dpi=90)
    print("cvt events", [(round(x[0], 4), *x[1:]) for x in r.events])
    for tt in (0.5, 1.5, 3.0):
        state = "low" if tt < 2 else "high"
        print("cvt modes", state, tt, [round(m.frequency_hz, 2)
                                      for m in model.modes(state, at=tt)])


def htcvt() -> None:
    model = ptmc.load("stdlib:seed003_htcvt")
    r = model.simulate(19.0, backend="c", dt_out=0.002, method="rk4", dt=4e-4)
    d = model.simulate(19.0, backend="c", dt_out=0.01, rtol=1e-7, atol=1e-9)
    t = r.time
    fig, ax = plt.subplots(3, 2, figsize=(12, 10))
    a = ax[0, 0]
    a.plot(t, r["ratio_map"], label="CVU ratio map (fig. 4)")
    a.plot(t, r["overall"], label="overall ratio (fig. 5)")
    a.set_ylim(0, 5.5)
    a.set_ylabel("ratio")
    a.legend()
    a.set_title("seed003_htcvt: ratios")
    a = ax[0, 1]
    a.plot(t, r["engine_torque.tau"], label="engine torque")
    a.plot(t, r["T_cvt"], label="CVT output torque")
    a.set_ylim(-100, 900)
    a.set_ylabel("torque [N·m]")
    a.legend()
    a.set_title("torques (fig. 6)")
    a = ax[1, 0]
    a.plot(t, r["roller.w"], label="roller")
    a.plot(t, r["toroid_out.w"], label="output toroid")
    a.plot(t, r["engine.w"], label="engine", lw=0.8)
    a.set_ylabel("speed [rad/s]")
    a.legend()
    a.set_title("speeds (fig. 7)")
    a = ax[1, 1]
    a.plot(t, r["speed_kmh"], label="RK4, dt 0.4 ms")
    a.plot(d.time, d["speed_kmh"], "--", label="DOPRI5")
    a.set_ylabel("vehicle speed [km/h]")
    a.legend()
    a.set_title("vehicle")
    k = (t > 0.9) & (t < 1.5)
    a = ax[2, 0]
    a.plot(t[k], np.gradient(r["roller.w"][k], t[k]), label="roller")
    a.plot(t[k], np.gradient(r["toroid_out.w"][k], t[k]), label="output toroid")
    a.axvline(1.2, color="0.6", ls=":")
    a.set_ylabel("acceleration [rad/s²]")
    a.set_xlabel("time [s]")
    a.legend()
    a.set_title("roughness at 1.2 s (the map's kink)")
    k = (t > 5.3) & (t < 6.3)
    a = ax[2, 1]
    a.plot(t[k], r["roller.w"][k], label="roller")
    a.plot(t[k], r["toroid_out.w"][k], label="output toroid")
    a.plot(t[k], r["carrier.w"][k], label="carrier", lw=0.8)
    for e in r.events:
        a.axvline(e[0], color="0.6", ls=":")
    a.set_ylabel("speed [rad/s]")
    a.set_xlabel("time [s]")
    a.legend()
    a.set_title("clutch 1 → clutch 2 at 5.5 s")
    for a in ax[:2].flat:
        a.set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(DOCS / "seed003_htcvt.png", dpi=80)
    print("htcvt events", [(round(x[0], 4), *x[1:]) for x in r.events])
    for name in ("overall", "engine_torque.tau", "T_cvt", "speed_kmh", "engine.w"):
        print("htcvt at 19 s", name, at(r, name, 19.0), at(d, name, 19.0))
    print("htcvt t(150 km/h)", float(np.interp(150, r["speed_kmh"], t)),
          "t(100)", float(np.interp(100, r["speed_kmh"], t)))


if __name__ == "__main__":
    at_shift()
    cvt()
    htcvt()
