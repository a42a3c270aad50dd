"""jmpm: a differentiable coupled two-phase MPM-FDM solver for saturated soil, in JAX.

The soil skeleton is a Material Point Method body on a fixed grid; the excess pore-water pressure
is a finite-difference field on the grid cells; both are solved together every step (Newmark-beta
for the motion, backward Euler for the pressure).  Units: kN, m, s, Mg (stress in kPa).

    import jmpm
    scene = jmpm.scenes.seed_column(dt=0.01)
    result = jmpm.simulate(jmpm.Params(E=4350.0, nu=0.45, k=5.52e-5), scene)
    result.times, result.settlement, result.pore_pressure

Precision: `import jmpm` turns on JAX's 64-bit mode (``jax_enable_x64``), so every entry point
computes in float64 unless float32 is asked for explicitly (``jmpm.simulate(..., dtype="float32")``,
``jmpm run --float32``); `Result.precision` says which one ran.  The switch is process-wide; to
keep JAX's float32 default, set the environment variable ``JMPM_X64=0`` before the import and pass
``dtype="float32"`` to the entry points (float64 without the x64 mode is refused with a message).

XLA options: on a CPU the step runs fastest with XLA's YNNPACK fusion of reductions turned off;
`jmpm.xla.tune()` sets that option, and must be called before the first JAX computation of the
process.  The command line (`jmpm ...`) calls it; a Python program that wants the same speed calls
it right after ``import jmpm``.  Importing jmpm changes no XLA option.

Submodules (`jmpm.inverse`, `jmpm.fem`, `jmpm.io`, `jmpm.plotting`, `jmpm.compare`, ...) are
imported on first use, so `import jmpm; jmpm.inverse.calibrate(...)` works without importing
optax or scikit-fem up front.
"""

import importlib as _importlib
import os as _os

import jax as _jax

if _os.environ.get("JMPM_X64", "1") != "0":  # the documented opt-out (module docstring)
    _jax.config.update("jax_enable_x64", True)

from jmpm.analysis import analytic
from jmpm.boundary.base import Boundary
from jmpm.boundary.cell_pressure import CellPressure
from jmpm.boundary.rigid_body import RigidBody
from jmpm.discretisation import Params, discretize
from jmpm.integrators.status import Status
from jmpm.integrators.table import Explicit, Implicit
from jmpm.laws.cam_clay import CamClay
from jmpm.laws.mohr_coulomb import MohrCoulomb
from jmpm.problem import scenes
from jmpm.problem.options import CG, GMRES, Checkpoint, Direct, Graded, Multigrid, Newton, OutputOptions, Uniform
from jmpm.problem.scene import (
    ConfigError,
    Drainage,
    Grid,
    Material,
    Polygon,
    Ramp,
    Rectangle,
    RigidFooting,
    Scene,
    SettlementGauge,
    Stage,
    Step,
    SurfaceLoad,
    Table,
    Walls,
)
from jmpm.problem.scenefile import dump_scene, load_scene
from jmpm.run.batch import simulate_batch
from jmpm.run.geostatic import settle_under_gravity
from jmpm.run.simulate import (
    CompiledRun,
    Result,
    SimulationError,
    compile_run,
    critical_dt,
    describe_status,
    raise_on_status,
    simulate,
    simulate_cache_size,
    stable_dt,
    validate_run,
)

# Public modules imported on first use (optax, scikit-fem and matplotlib only when needed); the
# layers (problem, laws, boundary, kernels, solvers, integrators, run, analysis, io, fem) are
# subpackages, imported on first use too.
_LAZY = {"inverse": "jmpm.analysis.inverse", "plotting": "jmpm.analysis.plotting", "compare": "jmpm.analysis.compare",
         "fem": "jmpm.fem", "io": "jmpm.io", "cli": "jmpm.cli", "discretisation": "jmpm.discretisation", "xla": "jmpm.xla",
         **{layer: f"jmpm.{layer}" for layer in ("problem", "laws", "boundary", "kernels", "solvers", "integrators", "run",
                                                 "analysis")}}


def __getattr__(name):
    if name in _LAZY:
        return _importlib.import_module(_LAZY[name])
    raise AttributeError(f"module 'jmpm' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))

__version__ = "0.2.0"

__all__ = [
    "load_scene",
    "dump_scene",
    "analytic",
    "scenes",
    "Params",
    "discretize",
    "ConfigError",
    "Drainage",
    "Grid",
    "Material",
    "MohrCoulomb",
    "CamClay",
    "settle_under_gravity",
    "RigidFooting",
    "RigidBody",
    "CellPressure",
    "Boundary",
    "Polygon",
    "Ramp",
    "Rectangle",
    "Scene",
    "SettlementGauge",
    "Stage",
    "Step",
    "SurfaceLoad",
    "Table",
    "Walls",
    "Result",
    "SimulationError",
    "simulate",
    "simulate_batch",
    "simulate_cache_size",
    "stable_dt",
    "critical_dt",
    "validate_run",
    "compile_run",
    "CompiledRun",
    "Explicit",
    "Implicit",
    "Newton",
    "Direct",
    "GMRES",
    "Uniform",
    "Graded",
    "CG",
    "Multigrid",
    "Checkpoint",
    "OutputOptions",
    "Status",
    "raise_on_status",
    "describe_status",
]
