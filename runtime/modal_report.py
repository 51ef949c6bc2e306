"""The text table of ``ptmc modes`` and the frequency units of the analysis commands.

Columns of the table, one row per mode (frequencies in the chosen unit):

- ``f``: the undamped natural frequency ω/2π of K φ = ω² M φ (0 for a rigid-body mode);
- ``f_n``: |λ|/2π of the damped system's eigenvalue λ, the *undamped natural frequency of
  the damped mode* (equal to ``f`` when damping is classical, different when
  non-proportional damping couples the modes); for an overdamped mode √(λ₁λ₂)/2π;
- ``f_d``: Im λ/2π, the damped frequency at which the free mode oscillates (``-`` when it
  does not oscillate: overdamped or rigid-body);
- ``zeta``: −Re λ/|λ|, the damping ratio (``-`` for a rigid-body mode);
- the shape over the reduced coordinates, largest |component| = 1 (a component that rounds
  to zero is printed ``+0.0000``, never ``-0.0000``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..core.errors import UsageError

if TYPE_CHECKING:  # (annotations only: the CLI's parser reads FREQUENCY_UNITS light)
    from .modal import Mode

FREQUENCY_UNITS = {"hz": ("Hz", 1.0), "rpm": ("rpm", 60.0), "cpm": ("cpm", 60.0)}
"""``--units``: name → (label, factor from Hz). rpm and cpm are both cycles per minute (a
frequency of f Hz is 60·f rpm: the speed at which a first-order excitation meets it)."""

SHAPE_DIGITS = 4


def frequency_unit(name: str) -> tuple[str, float]:
    """(label, factor from Hz) of a frequency unit name (``hz``, ``rpm``, ``cpm``)."""
    try:
        return FREQUENCY_UNITS[name.lower()]
    except KeyError:
        raise UsageError(f"unknown frequency unit '{name}' (units: "
                         f"{', '.join(FREQUENCY_UNITS)})") from None


def shape_component(value: float) -> str:
    """A shape component with a sign and SHAPE_DIGITS decimals; zero is ``+0.0000``."""
    text = f"{value:+.{SHAPE_DIGITS}f}"
    return "+" + text[1:] if text.startswith("-") and float(text) == 0.0 else text


def mode_table(modes: list[Mode], coordinates: tuple[str, ...], unit: str = "hz") -> list[str]:
    """The header and one line per mode (see the module docstring for the columns)."""
    label, factor = frequency_unit(unit)

    def freq(value: float | None) -> str:
        return "-" if value is None else f"{value * factor:.6g}"

    lines = [f"{'mode':>4}  {'f [' + label + ']':>12}  {'f_n [' + label + ']':>12}  "
             f"{'f_d [' + label + ']':>12}  {'zeta':>8}  shape ({', '.join(coordinates)})"]
    for m in modes:
        zeta = "-" if m.damping_ratio is None else f"{m.damping_ratio:.4g}"
        shape = " ".join(shape_component(v) for v in m.shape.values())
        mark = (f"  unstable: σ = {m.growth_rate_per_s:.6g} 1/s ({m.instability})"
                if m.unstable else "")
        lines.append(f"{m.index:>4}  {freq(m.frequency_hz):>12}  "
                     f"{freq(m.natural_frequency_hz):>12}  "
                     f"{freq(m.damped_frequency_hz):>12}  {zeta:>8}  {shape}{mark}")
    return lines
