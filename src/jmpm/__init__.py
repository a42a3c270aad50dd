"""jmpm: a differentiable coupled two-phase MPM-FDM solver for saturated soil, in JAX.

The soil skeleton is a Material Point Method body on a fixed grid; the excess pore-water pressure
is a finite-difference field on the grid cells; both are solved together every step (Newmark-beta
for the motion, backward Euler for the pressure).  Units: kN, m, s, Mg (stress in kPa).

    import jmpm
    scene = jmpm.scenes.seed_column(dt=0.01)
    result = jmpm.simulate(jmpm.Params(E=4350.0, nu=0.45, k=5.52e-5), scene)
    result.times, result.settlement, result.pore_pressure
"""

from . import analytic, scenes
from .scenefile import dump_scene, load_scene
from .model import Params, discretize
from .scene import (
    ConfigError,
    Drainage,
    Grid,
    Material,
    Polygon,
    Ramp,
    Rectangle,
    Scene,
    SettlementGauge,
    Step,
    SurfaceLoad,
    Table,
    Walls,
)
from .simulate import Result, SimulationError, critical_dt, simulate, simulate_cache_size, stable_dt

__version__ = "0.1.0"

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
    "Polygon",
    "Ramp",
    "Rectangle",
    "Scene",
    "SettlementGauge",
    "Step",
    "SurfaceLoad",
    "Table",
    "Walls",
    "Result",
    "SimulationError",
    "simulate",
    "simulate_cache_size",
    "stable_dt",
    "critical_dt",
]
