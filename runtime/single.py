"""The equations of one batch member on plain floats: the fast path of hybrid runs.

A model with events runs one member at a time (:mod:`ptmc.runtime.hybrid`), where numpy's
per-call overhead on arrays of one row dominates: a dozen numpy calls per generated
function, each costing microseconds for a few flops. :class:`Member` evaluates the same
equations as :class:`~ptmc.runtime.system.PythonSystem` for its only member through the
generated module's scalar twins (``forces_one``, …: the same expressions on floats) and the
configuration's matrices taken once per configuration as 2-D arrays: the right-hand side,
the accelerations and constraint forces, the event functions and the rule conditions.

The arithmetic is the batch path's, operation for operation (the same reduction
q̈ = T (TᵀMT)⁻¹Tᵀ (f − M U r̈) + U r̈, the same constraint forces λ = pinv(Gᵀ)(M q̈ − f));
terms of a prescribed motion that is zero at this instant are left out, which changes
nothing. A configuration whose rows vary in time or that has rows with a reaction defect
(a lossy gear's correction of the accelerations), and any evaluation where floats would
raise where numpy gives inf or NaN (see :mod:`ptmc.compiler.emit_scalar`), go through the
batch path, so its results, checks and messages stay the same.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .system import Configuration, PythonSystem

# What plain-float arithmetic raises where numpy returns inf or NaN (or a complex number
# that does not convert to float): the batch path then evaluates and words it.
FLOAT_FAILURES = (ArithmeticError, ValueError, TypeError)


@dataclass(frozen=True)
class _Matrices:
    """One configuration's arrays for the only member, 2-D (None where absent)."""

    inverse_mass: np.ndarray | None
    reduce: np.ndarray | None
    T: np.ndarray | None
    U: np.ndarray | None
    MU: np.ndarray | None
    M: np.ndarray
    lam: np.ndarray | None
    active: list[int]
    prescribed: np.ndarray
    inverse_list: list[float] | None  # inverse_mass as floats
    accel_index: list[int]  # where the active rows' r̈ are in constraint_motion_one


def _matrices(c: Configuration, m: int) -> _Matrices:
    """``c``'s arrays for its only member (``m``: the model's constraint rows)."""
    def first(a):
        return None if a is None else np.ascontiguousarray(a[0])

    return _Matrices(first(c.inverse_mass), first(c.reduce), first(c.T), first(c.U),
                     first(c.MU), first(c.M), first(c.lam), [int(k) for k in c.active],
                     c.prescribed,
                     None if c.inverse_mass is None else c.inverse_mass[0].tolist(),
                     [2 * m + int(k) for k in c.active])


class Member:
    """Fast evaluation of member 0 of a one-member :class:`PythonSystem` (see the module
    docstring). It follows the system's modes and configuration as they change."""

    def __init__(self, system: PythonSystem):
        if len(system.p) != 1:
            raise ValueError("one member at a time")
        self.system = system
        self.module = mod = system.module
        self.n, self.nz, self.e = system.n, system.nz, system.energy
        self.size = system.size
        self.p = [float(v) for v in system.p[0]]
        self.m = mod.N_ROWS
        self._matrices: dict[int, tuple[Configuration, _Matrices]] = {}
        self._forces, self._powers = mod.forces_one, mod.powers_one
        self._rates = mod.state_rates_one
        self._motion = mod.constraint_motion_one
        self._motionless = bool(getattr(mod, "MOTIONLESS", False))  # motion always 0
        self._last: tuple[Configuration | None, _Matrices | None] = (None, None)
        self._modes: tuple[np.ndarray | None, list[float]] = (None, [])
        # the last right-hand side's (t, y, modes, matrices, q̈, f) in a configuration
        # with active rows: the integrator asks for the event functions at the state of
        # its last stage (FSAL), whose constraint forces need the same accelerations
        self._last_rates: tuple | None = None

    def _config(self) -> tuple[Configuration, _Matrices | None]:
        c = self.system.config
        if c is self._last[0]:
            return self._last
        if c.varies or len(getattr(c, "lossy", ())):  # reduced per t, or defect rows
            return c, None
        entry = self._matrices.get(id(c))
        if entry is None or entry[0] is not c:
            entry = self._matrices[id(c)] = (c, _matrices(c, self.m))
        self._last = entry
        return entry

    def modes(self) -> list[float]:
        """The current modes as floats (the system replaces its array when they change)."""
        current = self.system.modes
        if current is not self._modes[0]:
            self._modes = (current, current.tolist())
        return self._modes[1]

    # --- the equations -------------------------------------------------------------

    def _accelerations(self, t: float, q, w, z, modes, c: _Matrices):
        """(q̈, f, motion list or None, r̈ of the active rows or None) for floats q, w, z."""
        forces = self._forces(t, q, w, z, self.p, modes)
        if c.T is None and c.inverse_mass is not None:  # one product per coordinate
            return ([a * b for a, b in zip(forces, c.inverse_list, strict=True)], forces,
                    None, None)
        f = np.array(forces, dtype=float)
        if c.T is None:
            return c.reduce @ f, f, None, None
        if self._motionless:
            return c.T @ (c.reduce @ f), f, None, None
        motion = self._motion(t, self.p)
        rdd = [motion[i] for i in c.accel_index]
        if any(rdd):
            r = np.array(rdd, dtype=float)
            ar = c.reduce @ (f - c.MU @ r)
            return c.T @ ar + c.U @ r, f, motion, r
        return c.T @ (c.reduce @ f), f, motion, None

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """dy/dt at (t, y) for the current modes (y and the result 1-D)."""
        c, mats = self._config()
        if mats is None:
            return self.system.rhs(None, np.array([t]), y[None])[0]
        try:
            return self._rhs(t, y, mats)
        except FLOAT_FAILURES:
            return self.system.rhs(None, np.array([t]), y[None])[0]

    def _rhs(self, t: float, y: np.ndarray, c: _Matrices) -> np.ndarray:
        n, nz, e = self.n, self.nz, self.e
        values = y.tolist()
        q, w, z = values[:n], values[n:2 * n], values[2 * n:e]
        modes = self.modes()
        qdd, f, motion, _ = self._accelerations(t, q, w, z, modes, c)
        if c.active:
            self._last_rates = (t, y, self._modes[0], c, qdd, f)
        rows = w + (qdd if isinstance(qdd, list) else qdd.tolist())
        if nz:
            rows += self._rates(t, q, w, z, self.p, modes)
        dy = np.array(rows + self._powers(t, q, w, z, self.p, modes), dtype=float)
        if motion is not None and c.prescribed.size:
            lam = c.lam @ (c.M @ qdd - f)
            m = self.m
            speeds = [motion[m + c.active[k]] for k in c.prescribed]
            dy[e] += float(np.sum(lam[c.prescribed] * np.array(speeds)))
        return dy

    def arguments(self, t: float, y: np.ndarray):
        """(t, q, ω, z, p, modes, λ of every row) as floats and lists, in the current
        configuration; None where the batch path must evaluate."""
        c, mats = self._config()
        if mats is None:
            return None
        n, e = self.n, self.e
        values = y.tolist()
        q, w, z = values[:n], values[n:2 * n], values[2 * n:e]
        modes = self.modes()
        lam = [0.0] * self.m
        if mats.active:  # (a configuration with active rows has T)
            last = self._last_rates
            if (last is not None and last[1] is y and last[0] == t
                    and last[2] is self._modes[0] and last[3] is mats):
                qdd, f = last[4], last[5]
            else:
                qdd, f, _, _ = self._accelerations(t, q, w, z, modes, mats)
            forces = mats.lam @ (mats.M @ qdd - f)
            for k, row in enumerate(mats.active):
                lam[row] = float(forces[k])
        return t, q, w, z, self.p, modes, lam
