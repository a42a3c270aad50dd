"""Time integrators: the scheme a step is built from, and the dt policy that goes with it.

An integrator is a static value (part of the compiled program's key) with
* `step(params, model, state) -> state`: one time step of the coupled u-p problem;
* `critical_dt(...)`: the largest stable step [s] for a grid and material (inf if there is none);
* `auto_dt(...)`: the step dt = "auto" takes, dividing the output interval.

`ExplicitNewmark` is the paper's scheme (explicit effective stress at the Newmark predictor,
implicit pore pressure, Newmark with the damped beta = 0.3025, gamma = 0.6).
`jmpm.integrators.implicit.ImplicitQuasiStatic` ("implicit") solves each step for displacement and pressure
together, without a stability limit.  `SolverOptions.integrator` chooses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jmpm.laws.kinematics import constrained_modulus

# Measured stability limit of the scheme (explicit effective stress at the Newmark predictor with the
# paper's beta = 0.3025, gamma = 0.6; implicit pressure): dt_crit = f * h / sqrt(M / rho), M the drained
# constrained modulus, so f = 1 is the elastic CFL estimate of the explicit skeleton.  Bisected with
# `benchmarks/stability_limit.py` (Terzaghi column two cells wide, 0.5 m cells):
# * dry skeleton: f = 0.92-0.98 for any nu and 1, 2 or 4 points per cell -> DRY_FACTOR;
# * saturated, stiff water (Kf / (n M) >~ 5): the implicit pressure holds the volumetric modes, so the
#   limit is set by the (nearly) isochoric ones and f grows with nu -> WET_FACTORS[points per cell]
#   as (nu, f) nodes, interpolated linearly (values at or below the measured ones);
# * soft water: f falls back toward the dry value as R = Kf / (n M) drops (R = 1.5: 65% of the way,
#   R = 0.43: 14%); `_water_fraction` stays under these.
DRY_FACTOR = 0.90
WET_FACTORS = {
    1: ((0.0, 1.38), (0.3, 1.85), (0.45, 2.45), (0.5, 2.45)),
    2: ((0.0, 1.36), (0.3, 1.72), (0.45, 1.88), (0.5, 1.94)),
    3: ((0.0, 1.20), (0.3, 1.53), (0.45, 1.67), (0.5, 1.67)),
    4: ((0.0, 1.20), (0.3, 1.53), (0.45, 1.67), (0.5, 1.67)),
}


# Permeable soil: where the water drains a cell within a step it no longer holds the volumetric modes and
# the limit falls below the saturated one.  The measure is Lambda = k rho / (rho_w g gamma dt) (the Darcy
# term of the pressure system against its coupling term c G^T M^-1 G ~ gamma dt / rho).  Bisected (nu = 0.3,
# 2x2 points per cell, GIMP; the Terzaghi column of `benchmarks/stability_limit.py` with k = 1e-4..1e-2 m/s
# and E = 4350 and 5e4 kPa): f = 1.79 up to Lambda = 0.05, 1.35 at 0.24, 1.16 at 0.28, 0.90 at 0.71, 0.75 at
# 1.4.  Bound below by f <= max(PERMEABLE_FLOOR, PERMEABLE_COEF / sqrt(Lambda)).
PERMEABLE_COEF = 0.6
PERMEABLE_FLOOR = 0.7


def _water_fraction(R: float) -> float:
    """How much of the saturated gain in the limit holds for water-to-skeleton stiffness R = Kf / (n M)."""
    return min(max((R - 0.3) / 5.0, 0.0), 1.0)


def stability_factor(points_per_cell: int, nu: float = 0.45, *, water: bool = True, water_ratio: float = 1e3) -> float:
    """Measured dt_crit / (h / sqrt(M / rho)) for n x n points per cell, Poisson's ratio nu, and (saturated)
    the water-to-skeleton stiffness ratio Kf / (n M)."""
    if not water:
        return DRY_FACTOR
    nodes = WET_FACTORS.get(points_per_cell, WET_FACTORS[4])
    wet = float(np.interp(nu, [n for n, _ in nodes], [f for _, f in nodes]))
    return DRY_FACTOR + (wet - DRY_FACTOR) * _water_fraction(water_ratio)


def critical_dt_for(h: float, points_per_cell: int, E: float, nu: float, rho: float, *, water: bool = True,
                    Kf: float = 2.2e6, porosity: float = 0.4, k: float = 0.0, rho_w: float = 1.0, g: float = 9.81,
                    gamma: float = 0.6) -> float:
    """Stability limit [s] for cell size h [m], E [kPa], nu, density rho [Mg/m3]; for a saturated scene
    also the water bulk modulus Kf [kPa], the porosity and the permeability k [m/s] (a permeable soil's
    limit is lower: `PERMEABLE_COEF`; rho_w [Mg/m3], g [m/s2] and Newmark's gamma enter its measure)."""
    M = constrained_modulus(E, nu)
    f = stability_factor(points_per_cell, nu, water=water, water_ratio=Kf / (porosity * M))
    t_wave = h / math.sqrt(M / rho)
    dt = f * t_wave
    if water and k > 0:
        # f <= PERMEABLE_COEF / sqrt(Lambda(dt)), Lambda = k rho / (rho_w g gamma dt): solved for dt
        permeable = PERMEABLE_COEF**2 * rho_w * g * gamma * t_wave**2 / (k * rho)
        dt = min(dt, max(PERMEABLE_FLOOR * t_wave, permeable))
    return dt


@dataclass(frozen=True)
class ExplicitNewmark:
    """The paper's scheme: explicit effective stress evaluated at the Newmark predictor
    displacement, implicit pore pressure (a Schur system solved by CG), Newmark-beta on the grid.

    Its step is bound by the measured stability limit (`critical_dt_for`, valid for the paper's
    beta = 0.3025, gamma = 0.6)."""

    beta: float = 0.3025
    gamma: float = 0.6

    def step(self, params, model, state):
        from jmpm.integrators.explicit import explicit_step

        return explicit_step(self, params, model, state)

    def critical_dt(self, h, points_per_cell, E, nu, rho, *, water=True, Kf=2.2e6, porosity=0.4, k=0.0, rho_w=1.0,
                    g=9.81) -> float:
        return critical_dt_for(h, points_per_cell, E, nu, rho, water=water, Kf=Kf, porosity=porosity, k=k,
                               rho_w=rho_w, g=g, gamma=self.gamma)

    def auto_dt(self, output_interval: float, limit: float, safety: float) -> tuple[float, int]:
        """(dt, steps per output interval): the largest dt <= safety x limit dividing the interval.

        Raises ValueError when the limit would need more than 1e12 steps per interval."""
        with np.errstate(all="ignore"):
            ratio = output_interval / (safety * limit) if limit > 0 else math.inf
        if not (math.isfinite(ratio) and ratio <= 1e12):
            raise ValueError(f"{ratio:.3g} steps per output interval")
        n = max(1, math.ceil(ratio - 1e-9))
        return output_interval / n, n


def integrator_for(solver):
    """The integrator a `SolverOptions` value names (`ExplicitNewmark` or
    `jmpm.integrators.implicit.ImplicitQuasiStatic`)."""
    if solver.integrator == "explicit":
        return ExplicitNewmark(beta=solver.beta, gamma=solver.gamma)
    if solver.integrator == "implicit":
        from jmpm.integrators.implicit import ImplicitNewmark, ImplicitQuasiStatic

        common = dict(newton_tol=solver.newton_tol, newton_maxiter=solver.newton_maxiter,
                      linear_solver=solver.linear_solver, dense_max=solver.dense_max,
                      newton_linear=solver.newton_linear, gmres_restart=solver.gmres_restart,
                      steps_per_consolidation_time=solver.steps_per_consolidation_time)
        if solver.implicit_dynamics == "newmark":
            return ImplicitNewmark(beta=solver.beta, gamma=solver.gamma, **common)
        return ImplicitQuasiStatic(**common)
    raise ValueError(f"unknown integrator {solver.integrator!r}")


__all__ = ["ExplicitNewmark", "integrator_for", "critical_dt_for", "stability_factor", "DRY_FACTOR", "WET_FACTORS"]
