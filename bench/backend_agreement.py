"""How closely the python and c backends agree, measured on every bundled model.

For each bundled model and gear state, both backends simulate the same run, at the default
tolerances (rtol 1e-6, atol 1e-9) and at tight ones (rtol 1e-10, atol 1e-12). Printed per
run: the largest difference of any output column relative to that column's range, and, for
models with events, whether the event logs name the same transitions and the largest
difference of their event times.

    python bench/backend_agreement.py            (about a minute on 2 cores)

The README quotes these figures.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import ptmc  # noqa: E402

STDLIB = HERE.parent / "stdlib_models"
# the run that each model is made for (the README and the models' headers name them)
T_END = {"seed001_ptu": 1.0, "modelica_coupled_clutches": 1.5, "at_shift_planetary": 3.0}
TOLERANCES = {"default": {}, "tight": {"rtol": 1e-10, "atol": 1e-12}}


def column_difference(a: ptmc.Results, b: ptmc.Results) -> float:
    """max over columns of max |a − b| / range(a), on rows at the same times."""
    if len(a.time) != len(b.time) or np.max(np.abs(a.time - b.time), initial=0.0) > 1e-9:
        grid = np.intersect1d(np.round(a.time, 9), np.round(b.time, 9))
        pick = [np.searchsorted(np.round(r.time, 9), grid) for r in (a, b)]
    else:
        pick = [slice(None), slice(None)]
    worst = 0.0
    for name in a.columns:
        x, y = a[name][pick[0]], b[name][pick[1]]
        scale = max(float(np.ptp(x)), float(np.max(np.abs(x), initial=0.0)) * 1e-12, 1e-300)
        worst = max(worst, float(np.max(np.abs(x - y), initial=0.0)) / scale)
    return worst


def event_difference(a: ptmc.Results, b: ptmc.Results) -> tuple[bool, float]:
    """(same transitions in the same order, largest event-time difference [s])."""
    same = [e[1:] for e in a.events] == [e[1:] for e in b.events]
    if not same or not a.events:
        return same, 0.0
    return same, max(abs(x[0] - y[0]) for x, y in zip(a.events, b.events, strict=True))


def main() -> int:
    print(f"{'model':<28}{'state':<14}{'tolerance':<10}{'columns':>10}{'events':>9}"
          f"{'event times [s]':>17}")
    for path in sorted(STDLIB.glob("*.ptm")):
        model = ptmc.load(str(path))
        t_end = T_END.get(path.stem, 1.0)
        for state in model.states:
            for label, options in TOLERANCES.items():
                runs = [model.simulate(t_end, backend=backend, state=state, **options)
                        for backend in ("python", "c")]
                columns = column_difference(*runs)
                hybrid = bool(runs[0].events or runs[1].events)
                same, times = event_difference(*runs) if hybrid else (True, 0.0)
                events = ("same" if same else "DIFFER") if hybrid else "-"
                timing = f"{times:.1e}" if hybrid and same else "-"
                print(f"{path.stem:<28}{state:<14}{label:<10}{columns:>10.1e}{events:>9}"
                      f"{timing:>17}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
