"""Time integrators: the scheme a step is built from, and the dt policy that goes with it.

An integrator (`Explicit` or `Implicit`, the scene's ``integrator=``) is a frozen value, validated
on construction and static in the compiled program (part of its key), with
* `step(params, model, state) -> state`: one time step of the coupled u-p problem;
* `critical_dt(...)`: the largest stable step [s] for a grid and material (inf if there is none);
* the step dt = "auto" takes, dividing the output interval (`Explicit.auto_dt`: a fraction of the
  stability limit; `Implicit.auto_dt_for`: a fraction of the consolidation time);
* `unroll_for(n_points)`: steps per iteration of the compiled time loop.

`Explicit` is the paper's scheme (explicit effective stress at the Newmark predictor,
implicit pore pressure, Newmark with the damped beta = 0.3025, gamma = 0.6).  `Implicit` solves
each step for displacement and pressure together (`jmpm.integrators.implicit`), without a
stability limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from jmpm.boundary.contributions import contributions
from jmpm.boundary.footing import table_kinks
from jmpm.laws.kinematics import constrained_modulus
from jmpm.problem.checks import finite_value, integer_in, require
from jmpm.problem.options import Graded, Newton, Uniform, check_parts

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
# * saturated, in two dimensions: a column between rollers has few isochoric modes, a body free to
#   shear has the shear waves, so the saturated limit is also bound by the shear-wave CFL,
#   f <= SHEAR_FACTOR * sqrt(M / G).  Bisected with `benchmarks/stability_limit.py --block` (a
#   saturated block 8 x 8 cells of 0.125 m, 2 x 2 points per cell, a drained free side, a surface load):
#   f = 1.18-1.20 at nu = 0, 1.34-1.36 at 0.2, 1.52-1.54 at 0.3, i.e. 0.84, 0.82, 0.81 sqrt(M / G) -> SHEAR_FACTOR.
DRY_FACTOR = 0.90
SHEAR_FACTOR = 0.81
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
    if nu < 0.5:  # sqrt(M / G), infinite for an incompressible skeleton
        wet = max(min(wet, SHEAR_FACTOR * math.sqrt(2 * (1 - nu) / (1 - 2 * nu))), DRY_FACTOR)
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
        try:
            t_wave2 = t_wave**2
        except OverflowError:  # a cell past the float range: no bound from the permeability
            t_wave2 = math.inf
        permeable = PERMEABLE_COEF**2 * rho_w * g * gamma * t_wave2 / (k * rho)
        dt = min(dt, max(PERMEABLE_FLOOR * t_wave, permeable))
    return dt


def _newmark(obj) -> None:
    """The Newmark constants of an integrator, checked (0 < gamma <= 1, 0 <= beta <= 0.5)."""
    name = type(obj).__name__
    for f in ("beta", "gamma", "flip"):
        object.__setattr__(obj, f, finite_value(f"{name}.{f}", getattr(obj, f)))
    require(0 < obj.gamma <= 1, f"{name}.gamma must be in (0, 1] (Newmark), got {obj.gamma}")
    require(0 <= obj.beta <= 0.5, f"{name}.beta must be in [0, 0.5] (Newmark), got {obj.beta}")
    require(0 <= obj.flip <= 1, f"{name}.flip must be in [0, 1], got {obj.flip}")


@dataclass(frozen=True)
class Explicit:
    """The paper's scheme: explicit effective stress evaluated at the Newmark predictor
    displacement, implicit pore pressure (a Schur system solved by the scene's `pressure_solver`),
    Newmark-beta on the grid (`jmpm.integrators.explicit.explicit_step`).  Its step is bound by the
    stability limit `critical_dt_for` (bisected with the paper's beta = 0.3025, gamma = 0.6).

    The settings that only this scheme reads are its fields, so that one value says how a step is
    taken: the damping and the loop unrolling do not exist for the implicit step.

    Args:
        beta, gamma: Newmark parameters (the paper's damped 0.3025, 0.6).
        flip: FLIP fraction of the particle velocity update (1 = pure FLIP, 0 = pure PIC).
        damping: local (non-viscous) damping alpha in [0, 1): each nodal force component of the
            skeleton loses alpha |f| against the node's motion, f the force the boundary's
            constraints leave unbalanced (a footing's reaction is not damped) (Cundall's damping: it
            removes kinetic energy without a viscosity, for quasi-static phases such as
            `jmpm.settle_under_gravity`).
            0 (the default): the paper's scheme, undamped.
        safety: the fraction of the stability limit that dt = "auto" and `jmpm.stable_dt` take.
        unroll: time steps per iteration of the compiled loop (None: 4 for scenes of at most
            `UNROLL_MAX_POINTS` material points, whose step is a few microseconds of work and the
            loop's per-iteration overhead counts; else 1; transformed runs always use 1).
    """

    beta: float = 0.3025
    gamma: float = 0.6
    flip: float = 0.99
    damping: float = 0.0
    safety: float = 0.9
    unroll: int | None = None

    kind = "explicit"
    parts = {}
    implicit = False

    def __post_init__(self):
        _newmark(self)
        for f in ("damping", "safety"):
            object.__setattr__(self, f, finite_value(f"Explicit.{f}", getattr(self, f)))
        require(0 <= self.damping < 1, f"Explicit.damping must be in [0, 1), got {self.damping}")
        require(0 < self.safety <= 1, f"Explicit.safety must be in (0, 1], got {self.safety}")
        if self.unroll is not None:
            object.__setattr__(self, "unroll", integer_in("Explicit.unroll", self.unroll, 1, 64))

    def unroll_for(self, n_points: int) -> int:
        """Steps per loop iteration for a scene of `n_points` material points."""
        if self.unroll is not None:
            return self.unroll
        return 4 if n_points <= UNROLL_MAX_POINTS else 1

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


UNROLL_MAX_POINTS = 1000  # `Explicit.unroll` = None unrolls the loop of scenes up to this many points
STEPS_PER_PERIOD = 40  # implicit Newmark's dt = "auto": steps per period of the first vertical mode
IMPLICIT_DYNAMICS = ("quasi_static", "newmark")
IMPLICIT_SCHEMES = ("bdf2", "euler")


@dataclass(frozen=True)
class Implicit:
    """Implicit u-p steps: momentum and continuity solved together for the displacement increment
    and the cell pressures by Newton's method (`jmpm.integrators.implicit`): no stability limit,
    dt is chosen for accuracy (dt = "auto": `auto_dt_for`).

    Args:
        scheme: the continuity's time discretisation: "bdf2" (the default: second order,
            L-stable, backward Euler on the first step) or "euler" (backward Euler, first order).
        dynamics: the momentum balance: "quasi_static" (the default: inertia dropped, for
            consolidation) or "newmark" (inertia kept, implicit Newmark with `beta` and `gamma` on
            the grid: dynamic problems with steps beyond the explicit limit; dt = "auto" then also
            resolves the bodies' first vertical mode with `STEPS_PER_PERIOD` steps).
        beta, gamma: Newmark parameters of "newmark" (beta > 0: beta = 0 is the explicit central
            difference); gamma also enters the run's check of the pressure system.
        flip: FLIP fraction of the particle velocity update.
        newton: the nonlinear solve of each step (`jmpm.Newton`, with its linear solver).
        steps: `jmpm.Uniform()` (the default) or `jmpm.Graded(growth=...)` (`step_schedule`).
        steps_per_consolidation_time: dt = "auto" takes dt <= H^2 / (c_v x this), c_v = k M / gamma_w
            and H of the soil that consolidates (`consolidating_soil`: materials whose consolidation
            time H^2 / c_v is more than `FREE_DRAINING` = 100 times shorter than the longest are
            free-draining and set nothing).
        pressure_jump: the pressure-jump stabilisation of the Q1-P0 pair (cell pressures with Q4
            displacements), alpha in c = alpha h^2 / M on the jumps across faces of each step's
            change of the solved pressure, a fictitious storage that converges as dt falls
            (`jmpm.integrators.implicit.pressure_jump_faces`; M the softest material's
            constrained modulus).  Nearly undrained steps otherwise grow a checkerboard in partly
            filled surface cells; the default 0.1 changes the Terzaghi column's settlement by under
            0.1%.  0 turns it off.
    """

    scheme: str = "bdf2"
    dynamics: str = "quasi_static"
    beta: float = 0.3025
    gamma: float = 0.6
    flip: float = 0.99
    newton: Newton = field(default_factory=Newton)
    steps: Uniform | Graded = field(default_factory=Uniform)
    steps_per_consolidation_time: float = 200.0
    pressure_jump: float = 0.1

    kind = "implicit"
    parts = {"newton": ((Newton,), ()), "steps": ((Uniform, Graded), ())}
    implicit = True

    def __post_init__(self):
        for name, choices in (("scheme", IMPLICIT_SCHEMES), ("dynamics", IMPLICIT_DYNAMICS)):
            value = getattr(self, name)
            require(isinstance(value, str) and value in choices,
                     f"Implicit.{name} must be one of {', '.join(repr(c) for c in choices)}, got {value!r}")
        _newmark(self)
        require(self.beta > 0 or not self.dynamic,
                 "Implicit.beta must be > 0 with dynamics = 'newmark' (beta = 0 is the explicit central difference)")
        check_parts(self)
        for f in ("steps_per_consolidation_time", "pressure_jump"):
            object.__setattr__(self, f, finite_value(f"Implicit.{f}", getattr(self, f)))
        require(self.steps_per_consolidation_time > 0,
                 f"Implicit.steps_per_consolidation_time must be > 0, got {self.steps_per_consolidation_time}")
        require(self.pressure_jump >= 0, f"Implicit.pressure_jump must be >= 0, got {self.pressure_jump}")

    @property
    def dynamic(self) -> bool:
        """Whether the momentum balance keeps the inertia (implicit Newmark)."""
        return self.dynamics == "newmark"

    def unroll_for(self, n_points: int) -> int:
        """Steps per loop iteration: 1 (a step is a Newton solve: unrolling gains nothing)."""
        return 1

    def critical_dt(self, *args, **kwargs) -> float:
        return math.inf

    def auto_dt_for(self, scene) -> tuple[float, int, float]:
        """(dt, steps per output interval, t_c) for dt = "auto": t_c = H^2 / c_v of the soil that
        consolidates (`consolidating_soil`: c_v = k M / gamma_w the largest consolidation coefficient,
        M the constrained modulus, and H the height of the bodies of the materials whose consolidation
        time is within `FREE_DRAINING` of the longest: a drained fill or sand layer does not set it);
        dt the largest step <= t_c / `steps_per_consolidation_time` that divides the output interval
        (at most the interval).  A dry scene takes one step per output interval when quasi-static;
        Newmark also resolves its first mode (`STEPS_PER_PERIOD`, over the height of all bodies)."""
        interval = scene.output_interval
        height = _height(scene, scene.bodies)
        cv, layer_height = consolidating_soil(scene)
        t_c = layer_height**2 / cv if cv > 0 and scene.water else math.inf
        target = t_c / self.steps_per_consolidation_time
        target = min(target, self._dynamic_dt(scene, height))
        n = max(1, math.ceil(interval / target - 1e-9)) if math.isfinite(target) else 1
        return interval / n, n, t_c

    def _dynamic_dt(self, scene, height) -> float:
        """Newmark: a `STEPS_PER_PERIOD`-th of the first vertical mode's period T_1 = 4 H / sqrt(M / rho)
        in the drained skeleton; inf when quasi-static."""
        if not self.dynamic:
            return math.inf
        c = max(math.sqrt(m.constrained_modulus / m.rho) for m in scene.materials)
        return 4 * height / c / STEPS_PER_PERIOD

    def step_schedule(self, scene) -> np.ndarray | None:
        """The steps of `Graded`: (n_intervals, S) step sizes [s], each output interval's steps then
        zeros (steps that do nothing), S the most any interval takes; None for `Uniform` steps.
        After t = 0 and after every kink of a surface load's history (or of a footing's rate) the step
        restarts at dt_first = h^2 / (10 c_v) (a tenth of the time water takes to drain one cell; at
        most dt_max) and grows by the factor `Graded.growth` per step up to dt_max (the uniform step:
        `scene.time_step`); steps end on the output times and the kinks.  A step grows from the
        one before it, so neighbouring steps differ by at most 1.5 x growth (variable-step BDF2 is
        zero-stable below 2.4)."""
        if not isinstance(self.steps, Graded):
            return None
        growth = self.steps.growth
        dt_max = float(scene.time_step)
        cv = consolidating_soil(scene)[0] if scene.water else 0.0
        dt_first = min(scene.grid.cell_size**2 / (10 * cv), dt_max) if cv > 0 else dt_max
        interval, n_int = scene.output_interval, scene.n_intervals
        kinks = set()
        for ld in scene.loads:
            kinks.update(table_kinks(ld.q.table()))
        for c in contributions(scene):  # (a footing's rate table, a contribution's own history)
            kinks.update(float(t) for t in c.kinks(scene))
        for st in scene.stages:  # a stage's ramp of weight starts and ends
            kinks.update((st.start, st.end))
        ends = sorted(set(np.round(interval * np.arange(1, n_int + 1), 12)) | {k for k in kinks if 0 < k < n_int * interval})
        steps = [[] for _ in range(n_int)]
        t, dt, k_end = 0.0, dt_first, 0
        tol = 1e-9 * interval
        while k_end < len(ends):
            end = ends[k_end]
            step = end - t if end - t <= 1.5 * dt + tol else dt
            t_new = end if step == end - t else t + step
            steps[min(int((t_new - tol) // interval), n_int - 1)].append(t_new - t)
            if t_new == end:
                k_end += 1
                restart = any(abs(end - kink) <= tol for kink in kinks)
            else:
                restart = False
            dt = dt_first if restart else min(growth * (t_new - t), dt_max)
            t = t_new
        width = max(len(s) for s in steps)
        return np.array([s + [0.0] * (width - len(s)) for s in steps])


INTEGRATORS = (Explicit, Implicit)

FREE_DRAINING = 100.0  # a material that consolidates this many times faster than the slowest drains freely


def _height(scene, bodies) -> float:
    """The vertical extent of `bodies` [m] (a cell where it is 0)."""
    ys = np.concatenate([np.asarray(b.vertices if hasattr(b, "vertices") else
                                    [(b.x0, b.y0), (b.x1, b.y1)])[:, 1] for b in bodies])
    return float(np.ptp(ys)) or scene.grid.cell_size


def consolidating_soil(scene) -> tuple[float, float]:
    """(c_v [m2/s], H [m]) of the soil whose consolidation sets the implicit step.  Each material of the
    bodies has c_v = k M / gamma_w (M its constrained modulus) and a consolidation time H_m^2 / c_v,
    H_m the height of its bodies; a material whose time is more than `FREE_DRAINING` (100) times
    shorter than the longest one's is free-draining on the time scale of the soil that consolidates
    (a drained fill, a sand layer) and sets nothing.  Returns the largest c_v among the others and
    the height of their bodies (one material: its c_v and the height of all bodies)."""
    used = sorted({scene.body_material_index(i) for i in range(len(scene.bodies))})  # (materials[0] may be no body's)
    mats = scene.materials
    cvs = {i: mats[i].k * mats[i].constrained_modulus / (mats[i].rho_w * scene.g) for i in used}
    heights = {i: _height(scene, [b for j, b in enumerate(scene.bodies) if scene.body_material_index(j) == i])
               for i in used}
    t_c = {i: heights[i] ** 2 / cvs[i] for i in used if cvs[i] > 0}
    if not t_c:
        return 0.0, _height(scene, scene.bodies)
    slowest = max(t_c.values())
    keep = {i for i, t in t_c.items() if t * FREE_DRAINING >= slowest}
    bodies = [b for j, b in enumerate(scene.bodies) if scene.body_material_index(j) in keep]
    return max(cvs[i] for i in keep), _height(scene, bodies)


def integrator_as(integrator, kind: str):
    """`integrator` as the integrator named `kind` ("explicit" or "implicit"): itself if it is one
    already, else that integrator's defaults with the Newmark constants and the FLIP fraction, the
    settings the two share, carried over.

    Raises:
        ConfigError: an unknown kind, or graded implicit steps (`Graded`) to be made explicit (the
            explicit step's dt is bound by its stability limit: it has no step schedule).
    """
    by_kind = {k.kind: k for k in INTEGRATORS}
    require(kind in by_kind, f"integrator must be one of {', '.join(repr(k) for k in by_kind)}, got {kind!r}")
    if integrator.kind == kind:
        return integrator
    require(not isinstance(getattr(integrator, "steps", None), Graded),
             "graded steps (Implicit.steps = jmpm.Graded(...)) are the implicit integrator's: an explicit step "
             "is bound by its stability limit")
    return by_kind[kind](beta=integrator.beta, gamma=integrator.gamma, flip=integrator.flip)


__all__ = ["Explicit", "Implicit", "INTEGRATORS", "integrator_as", "critical_dt_for", "stability_factor", "DRY_FACTOR", "WET_FACTORS",
           "STEPS_PER_PERIOD", "UNROLL_MAX_POINTS", "FREE_DRAINING", "consolidating_soil"]
