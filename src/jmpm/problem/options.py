"""How a scene is solved and what is written out: `SolverOptions` and `OutputOptions`.

A `jmpm.Scene` is the physical problem; these two values hold the numerics and the outputs.
Every field is static: it is part of the compiled program's key, so changing one compiles a new
program (and never silently reuses an old one, as module-level knobs read at trace time would).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from jmpm.problem.checks import ConfigError, _finite, _integer, _require

INTEGRATORS = ("explicit", "implicit")
IMPLICIT_DYNAMICS = ("quasi_static", "newmark")  # the implicit momentum balance (jmpm.implicit)
LINEAR_SOLVERS = ("auto", "dense", "sparse")  # the implicit step's linear solves (jmpm.implicit)
NEWTON_LINEAR = ("auto", "direct", "gmres")  # how each Newton step is solved (jmpm.implicit)
SHAPE_FUNCTIONS = ("gimp", "linear")  # = jmpm.kernels.shape.SHAPE_FUNCTIONS (checked there)
PRECONDITIONERS = ("auto", "multigrid", "jacobi")
ANTI_LOCKING = ("none", "bbar")
CHECKPOINTS = ("auto", "steps", "frames")  # reverse mode's checkpointing of the time loop (jmpm.simulate)


@dataclass(frozen=True)
class SolverOptions:
    """Numerics of the coupled solve.

    Args:
        integrator: the time integrator the step is built from.  "explicit" (the default, the
            paper's scheme): explicit effective stress at the Newmark predictor, implicit pore
            pressure; its dt is bound by a measured stability limit.  "implicit": quasi-static,
            momentum and continuity solved together for the displacement increment and the cell
            pressures by Newton's method (`jmpm.implicit`): no stability limit, dt is chosen for
            accuracy (dt = "auto": `steps_per_consolidation_time` steps per H^2 / c_v).
        implicit_scheme: the implicit continuity's time discretisation: "bdf2" (the default: second
            order, L-stable, backward Euler on the first step) or "euler" (backward Euler, first order).
        implicit_dynamics: the implicit momentum balance: "quasi_static" (the default: inertia
            dropped, for consolidation) or "newmark" (inertia kept, implicit Newmark with `beta` and
            `gamma` on the grid: dynamic problems with steps beyond the explicit limit; dt = "auto"
            then also resolves the bodies' first vertical mode, `jmpm.implicit`).
        newton_tol, newton_maxiter: the implicit step's Newton iteration: relative residual to reach
            (each block against the magnitude of its terms) and iteration cap.
        linear_solver: the implicit step's linear solves: "dense" (LU in JAX), "sparse" (SuperLU on
            the host, through `jax.pure_callback`) or "auto" (dense up to `dense_max` unknowns).
        newton_linear: how the implicit step solves each Newton step: "direct" (with the lagged
            Newton matrix: a chord iteration, the matrix rebuilt when an iteration contracts little),
            "gmres" (Newton-Krylov: GMRES on the exact Jacobian's products, `jax.jvp`, preconditioned
            by the lagged matrix's factors; `jmpm.integrators.implicit.krylov_step`) or "auto" (the default:
            "direct" for linear elasticity, where it is the faster, "gmres" for every other law, where
            the lagged matrix of a plastic mechanism contracts little: a c-phi footing takes a
            third of the chord's iterations).  gmres_restart: GMRES iterations per Newton step at most.
        steps_per_consolidation_time: implicit dt = "auto" takes dt <= H^2 / (c_v x this), H the
            height of the bodies, c_v = k M / gamma_w the largest consolidation coefficient.
        dt_growth: implicit steps only: 1 (the default) takes uniform steps; above 1 the steps are
            graded (`jmpm.integrators.implicit.ImplicitQuasiStatic.step_schedule`): after t = 0 and each kink of
            a load history they restart at a tenth of the time the water needs to drain one cell and
            grow by this factor per step up to the uniform dt (`dt`, or dt = "auto"'s).  E.g. 1.3.
        pressure_jump: the implicit step's pressure-jump stabilisation of the Q1-P0 pair (cell
            pressures with Q4 displacements), alpha in c = alpha h^2 / M on the jumps of the pressure
            change across faces (`jmpm.integrators.implicit.pressure_jump_faces`; M the softest material's
            constrained modulus).  Nearly undrained steps otherwise grow a checkerboard in partly
            filled surface cells (index 0.39 -> 0.008 at 0.05 on bank_load, k = 5.5e-11 m/s); the default
            0.1 changes the Terzaghi column's settlement by under 0.1%.  0 turns it off.
        beta, gamma: Newmark parameters (the paper's damped 0.3025, 0.6; the explicit stability
            table, `jmpm.integrators.table`, was bisected with these).
        shape_functions: "gimp" (the default: a domain per material point, continuous as points
            cross cell faces, cell volumes that follow the material; `jmpm.shape`) or "linear" (the
            paper's MPM: the Q4 functions at the point).
        anti_locking: "none" (the default) or "bbar": the volumetric part of each point's strain
            increment is replaced by its mean over the material of the cells its domain covers
            (B-bar; `jmpm.integrators.explicit.cell_averaged_volumetric`), which lifts the volumetric locking of
            nearly isochoric (plastic or nearly incompressible) flow.  The points' deformation
            gradients and volumes follow the averaged increment, and the nodal forces are its
            transpose (each point's in-plane mean stress replaced by its cells' mean,
            `jmpm.integrators.explicit.cell_averaged_mean_stress`), so that they derive from the internal work.
        flip: FLIP fraction of the particle velocity update (1 = pure FLIP, 0 = pure PIC).
        cg_tol: relative tolerance of the pressure solve (on the pressure change of a step).
        cg_maxiter: iteration cap of the pressure solve (None: 2 x cells + 20).
        preconditioner: "auto" (a direct solve on columns one cell wide and on grids of at most
            `multigrid_dense_max` cells, Jacobi below `auto_multigrid_cells` cells where it is the
            fastest on a CPU, multigrid above), "multigrid" (one cycle of `jmpm.multigrid`: about 8
            CG iterations per step on any grid) or "jacobi" (iterations grow with the grid).
        auto_multigrid_cells: grid size [cells] from which "auto" takes multigrid.
        multigrid_cycle: "W" or "V".  multigrid_sweeps: l1-Jacobi sweeps before and after each
            coarse correction.  multigrid_dense_max: unknowns of the coarsest level, solved by a
            dense inverse.
        unroll: time steps per iteration of the compiled loop (None: 4 for scenes of at most
            `unroll_max_points` material points, else 1; transformed runs always use 1).
        safety: the fraction of the stability limit that dt = "auto" and `jmpm.stable_dt` take.
        damping: local (non-viscous) damping alpha in [0, 1): each nodal force component of the
            skeleton loses alpha |f| against the node's motion (Cundall's damping: it removes kinetic
            energy without a viscosity, for quasi-static phases such as `jmpm.settle_under_gravity`).
            0 (the default): the paper's scheme, undamped.
        checkpoint: what reverse mode (`jax.grad` through `jmpm.simulate`) keeps of the time loop's
            forward pass (`jmpm.run.simulate.checkpoint_plan`): "steps" keeps every step's state (and
            its pressure solution), so the backward pass reruns each step once: the gradient costs
            the forward run, the steps rerun (without the pressure solve) and the transposed steps
            (`benchmarks/gradient.py` gives the ratio to the forward); memory grows as steps x state
            size.  "frames" keeps the state at each output frame only; the
            backward pass reruns a frame to recover its step states, then each step: one forward
            run more, memory frames x state + one frame's steps (10^6 steps of seed_column in 21
            MiB).  "auto" (the default) takes "steps" when the kept states fit in
            `checkpoint_memory_mib`, else "frames".
        checkpoint_memory_mib: the memory [MiB] "auto" lets the kept step states take (a batch
            counts all its members).
    """

    integrator: str = "explicit"
    beta: float = 0.3025
    gamma: float = 0.6
    shape_functions: str = "gimp"
    anti_locking: str = "none"
    flip: float = 0.99
    cg_tol: float = 1e-6
    cg_maxiter: int | None = None
    preconditioner: str = "auto"
    auto_multigrid_cells: int = 3000
    multigrid_cycle: str = "W"
    multigrid_sweeps: int = 1
    multigrid_dense_max: int = 48
    unroll: int | None = None
    unroll_max_points: int = 1000
    safety: float = 0.9
    damping: float = 0.0
    newton_tol: float = 1e-8
    newton_maxiter: int = 30
    linear_solver: str = "auto"
    dense_max: int = 250
    newton_linear: str = "auto"
    gmres_restart: int = 20
    steps_per_consolidation_time: float = 200.0
    implicit_scheme: str = "bdf2"
    implicit_dynamics: str = "quasi_static"
    pressure_jump: float = 0.1
    dt_growth: float = 1.0
    checkpoint: str = "auto"
    checkpoint_memory_mib: float = 1024.0

    def __post_init__(self):
        _require(self.integrator in INTEGRATORS, f"solver.integrator must be one of {INTEGRATORS}, got {self.integrator!r}")
        _require(self.shape_functions in SHAPE_FUNCTIONS,
                 f"solver.shape_functions must be one of {SHAPE_FUNCTIONS}, got {self.shape_functions!r}")
        _require(self.anti_locking in ANTI_LOCKING,
                 f"solver.anti_locking must be one of {ANTI_LOCKING}, got {self.anti_locking!r}")
        _require(self.implicit_scheme in ("bdf2", "euler"),
                 f"solver.implicit_scheme must be 'bdf2' or 'euler', got {self.implicit_scheme!r}")
        _require(self.implicit_dynamics in IMPLICIT_DYNAMICS,
                 f"solver.implicit_dynamics must be one of {IMPLICIT_DYNAMICS}, got {self.implicit_dynamics!r}")
        _require(self.linear_solver in LINEAR_SOLVERS,
                 f"solver.linear_solver must be one of {LINEAR_SOLVERS}, got {self.linear_solver!r}")
        _require(self.newton_linear in NEWTON_LINEAR,
                 f"solver.newton_linear must be one of {NEWTON_LINEAR}, got {self.newton_linear!r}")
        _require(self.checkpoint in CHECKPOINTS,
                 f"solver.checkpoint must be one of {CHECKPOINTS}, got {self.checkpoint!r}")
        for name in ("beta", "gamma", "flip", "cg_tol", "safety", "damping", "newton_tol", "pressure_jump", "dt_growth",
                     "steps_per_consolidation_time", "checkpoint_memory_mib"):
            object.__setattr__(self, name, _finite(f"solver.{name}", getattr(self, name)))
        _require(0 < self.gamma <= 1 and 0 <= self.beta <= 0.5,
                 f"Newmark needs 0 < gamma <= 1 and 0 <= beta <= 0.5, got beta = {self.beta}, gamma = {self.gamma}")
        _require(self.beta > 0 or self.integrator != "implicit" or self.implicit_dynamics != "newmark",
                 "implicit Newmark needs beta > 0 (beta = 0 is the explicit central difference)")
        _require(1.0 <= self.dt_growth <= 2.0, f"solver.dt_growth must be in [1, 2], got {self.dt_growth}")
        _require(self.dt_growth == 1.0 or self.integrator == "implicit",
                 "solver.dt_growth grades implicit steps: it needs integrator = 'implicit'")
        _require(self.checkpoint_memory_mib >= 0,
                 f"solver.checkpoint_memory_mib must be >= 0, got {self.checkpoint_memory_mib}")
        _require(self.pressure_jump >= 0, f"solver.pressure_jump must be >= 0, got {self.pressure_jump}")
        _require(0 <= self.flip <= 1, f"solver.flip must be in [0, 1], got {self.flip}")
        _require(self.cg_tol > 0, f"solver.cg_tol must be > 0, got {self.cg_tol}")
        _require(0 < self.safety <= 1, f"solver.safety must be in (0, 1], got {self.safety}")
        _require(0 <= self.damping < 1, f"solver.damping must be in [0, 1), got {self.damping}")
        _require(0 < self.newton_tol < 1, f"solver.newton_tol must be in (0, 1), got {self.newton_tol}")
        _require(self.steps_per_consolidation_time > 0,
                 f"solver.steps_per_consolidation_time must be > 0, got {self.steps_per_consolidation_time}")
        if self.cg_maxiter is not None:
            object.__setattr__(self, "cg_maxiter", _integer("solver.cg_maxiter", self.cg_maxiter, 1, 10**7))
        _require(self.preconditioner in PRECONDITIONERS,
                 f"solver.preconditioner must be one of {PRECONDITIONERS}, got {self.preconditioner!r}")
        _require(self.multigrid_cycle in ("W", "V"), f"solver.multigrid_cycle must be 'W' or 'V', got {self.multigrid_cycle!r}")
        for name, lo, hi in (("auto_multigrid_cells", 1, 10**9), ("multigrid_sweeps", 1, 16),
                             ("multigrid_dense_max", 1, 4096), ("unroll_max_points", 0, 10**9),
                             ("newton_maxiter", 1, 1000), ("dense_max", 0, 10**6),
                             ("gmres_restart", 1, 1000)):
            object.__setattr__(self, name, _integer(f"solver.{name}", getattr(self, name), lo, hi))
        if self.unroll is not None:
            object.__setattr__(self, "unroll", _integer("solver.unroll", self.unroll, 1, 64))

    def unroll_for(self, n_points: int) -> int:
        """Steps per loop iteration for a scene of `n_points` material points."""
        if self.unroll is not None:
            return self.unroll
        if self.integrator == "implicit":  # a step is a Newton solve: nothing to gain
            return 1
        return 4 if n_points <= self.unroll_max_points else 1


@dataclass(frozen=True)
class OutputOptions:
    """What a run stores besides the gauge settlements and sensor pressures (always kept).

    Args:
        save_fields: also store particle fields (positions, displacement, pressure, effective
            stress, volume) and the cell pressure, every frame.
    """

    save_fields: bool = False

    def __post_init__(self):
        _require(isinstance(self.save_fields, bool), f"output.save_fields must be True or False, got {self.save_fields!r}")


SOLVER_KEYS = ("beta", "gamma", "flip", "cg_tol", "cg_maxiter", "preconditioner")
OUTPUT_KEYS = ("save_fields",)


def split_legacy(kwargs: dict) -> dict:
    """Move the solver and output keywords a `Scene` takes besides its own fields (beta, gamma,
    flip, cg_tol, cg_maxiter, preconditioner, save_fields, and time_integration for
    `solver.integrator`) into `solver=` and `output=`, on top of any `solver`/`output` given."""
    kw = dict(kwargs)
    s = {k: kw.pop(k) for k in SOLVER_KEYS if k in kw}
    if "time_integration" in kw:  # Scene(time_integration="implicit") names solver.integrator
        s["integrator"] = kw.pop("time_integration")
    o = {k: kw.pop(k) for k in OUTPUT_KEYS if k in kw}
    if s:
        base = kw.get("solver") or SolverOptions()
        _require(isinstance(base, SolverOptions), "solver must be a jmpm.SolverOptions")
        kw["solver"] = dataclasses.replace(base, **s)
    if o:
        base = kw.get("output") or OutputOptions()
        _require(isinstance(base, OutputOptions), "output must be a jmpm.OutputOptions")
        kw["output"] = dataclasses.replace(base, **o)
    return kw


__all__ = ["SolverOptions", "OutputOptions", "split_legacy", "ConfigError"]
