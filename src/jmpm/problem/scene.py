"""What the user describes: grid, bodies, material, walls, drainage, loads, sensors, timing.

A `Scene` is a plain, frozen, validated Python object (host side, no JAX).  `discretize(scene)`
turns it into the fixed-size arrays the compiled step works on (material points, tracers, masks).

Units: kN, m, s, Mg.  Stress and pressure in kPa, density in Mg/m3, permeability
(hydraulic conductivity) in m/s, bulk moduli in kPa.  Coordinates: x to the right, y upward.
Excess pore pressure is positive in compression.

Boundary conditions live on the four walls of the rectangular background grid:

* mechanics: each wall is ``"fixed"`` (both velocity components zero), ``"roller"`` (normal
  component zero) or ``"free"``;
* drainage: each wall is drained (excess pressure 0 on the wall) or impermeable.  Faces between a
  material cell and an empty cell are the body's free surface and are drained, unless an
  impermeable rigid body fills the empty cell (`jmpm.RigidBody`, impermeable unless drained=True).

A body that should touch a wall must have its edge on that grid line.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "ConfigError",
    "Grid",
    "Rectangle",
    "Polygon",
    "Material",
    "Walls",
    "Drainage",
    "Step",
    "Ramp",
    "Table",
    "SurfaceLoad",
    "SettlementGauge",
    "RigidFooting",
    "Stage",
    "Scene",
    "GEOMETRIES",
]

WALL_KINDS = ("fixed", "roller", "free")
GEOMETRIES = ("plane_strain", "axisymmetric")

from jmpm.boundary.base import Boundary, check_contributions  # noqa: E402,F401
from jmpm.integrators.table import INTEGRATORS, Explicit, Implicit, critical_dt_for, stability_factor  # noqa: E402,F401
from jmpm.kernels.grid import WALLS  # noqa: E402
from jmpm.laws.base import geometries_of  # noqa: E402
from jmpm.laws.linear_elastic import Material  # noqa: E402
from jmpm.laws.registry import Soil  # noqa: E402
from jmpm.problem.checks import ConfigError, as_items, finite_value, integer_in, require  # noqa: E402,F401
from jmpm.problem.options import (  # noqa: E402
    ANTI_LOCKING,
    CG,
    SHAPE_FUNCTIONS,
    Checkpoint,
    OutputOptions,
    component_field,
)
from jmpm.problem.stages import Stage, check_stages  # noqa: E402

MAX_CELLS = 50_000_000  # a grid beyond this does not fit in memory (arrays of several fields per cell)
MAX_FRAMES = 10_000_000


# --------------------------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Grid:
    """Rectangular background grid of square cells.

    Args:
        cell_size: edge length h of a cell [m].
        shape: number of cells (nx, ny).
        origin: lower-left corner (x0, y0) [m].
    """

    cell_size: float
    shape: tuple[int, int]
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        h = finite_value("grid.cell_size", self.cell_size)
        require(h > 0, f"grid.cell_size must be > 0 m, got {self.cell_size}")
        shape = self.shape if isinstance(self.shape, (list, tuple)) else ()
        require(len(shape) == 2, f"grid.shape must be two positive integers (nx, ny), got {self.shape!r}")
        nx = integer_in("grid.shape[0]", shape[0], 1, MAX_CELLS)
        ny = integer_in("grid.shape[1]", shape[1], 1, MAX_CELLS)
        require(nx * ny <= MAX_CELLS, f"grid.shape {nx} x {ny} has more than {MAX_CELLS} cells")
        origin = self.origin if isinstance(self.origin, (list, tuple)) else ()
        require(len(origin) == 2, f"grid.origin must be (x0, y0) in m, got {self.origin!r}")
        object.__setattr__(self, "cell_size", h)
        object.__setattr__(self, "shape", (nx, ny))
        object.__setattr__(self, "origin", (finite_value("grid.origin[0]", origin[0]), finite_value("grid.origin[1]", origin[1])))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) [m]."""
        x0, y0 = self.origin
        return (x0, y0, x0 + self.shape[0] * self.cell_size, y0 + self.shape[1] * self.cell_size)


@dataclass(frozen=True)
class Polygon:
    """A body outline: vertices [(x, y), ...] in metres, in either orientation, not closed.

    ``material``: this body's soil (a `jmpm.Material` or `jmpm.MohrCoulomb`), or None (the
    default) for the scene's material.  Where bodies overlap, the later one in `Scene.bodies`
    decides the material.  ``name``: a label that `Scene.stages` (`jmpm.Stage`) activates or
    deactivates it by ("" for none: in place throughout)."""

    vertices: tuple[tuple[float, float], ...]
    material: Material | None = None
    name: str = ""

    def __repr__(self) -> str:
        return _body_repr(self)

    def __post_init__(self):
        _check_body_material(self.material, "polygon")
        require(isinstance(self.name, str), f"polygon.name must be a string, got {self.name!r}")
        pts = as_items("polygon vertices", self.vertices)
        v = []
        for i, p in enumerate(pts):
            require(isinstance(p, (list, tuple)) and len(p) == 2, f"polygon vertex {i} must be (x, y) in m, got {p!r}")
            v.append((finite_value(f"polygon vertex {i} x", p[0]), finite_value(f"polygon vertex {i} y", p[1])))
        v = tuple(v)
        require(len(v) >= 3, f"a polygon needs at least 3 vertices, got {len(v)}")
        object.__setattr__(self, "vertices", v)
        require(abs(self.area) > 0, "polygon has zero area")

    @property
    def area(self) -> float:
        v = np.asarray(self.vertices)
        x, y = v[:, 0], v[:, 1]
        return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))

    def contains(self, pts: np.ndarray) -> np.ndarray:
        """Even-odd rule point-in-polygon for an (n, 2) array of points."""
        v = np.asarray(self.vertices)
        x, y = pts[:, 0][:, None], pts[:, 1][:, None]
        xa, ya = v[:, 0][None, :], v[:, 1][None, :]
        xb, yb = np.roll(v[:, 0], -1)[None, :], np.roll(v[:, 1], -1)[None, :]
        crosses = (ya > y) != (yb > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = xa + (y - ya) * (xb - xa) / (yb - ya)
        return (np.sum(crosses & (x < x_at), axis=1) % 2) == 1

    def distance(self, pts: np.ndarray) -> np.ndarray:
        """Distance [m] of each point (n, 2) to the polygon's boundary."""
        v = np.asarray(self.vertices)
        a, b = v[None, :, :], np.roll(v, -1, axis=0)[None, :, :]
        p = np.asarray(pts, float)[:, None, :]
        d = b - a
        t = np.clip(np.sum((p - a) * d, axis=2) / np.maximum(np.sum(d * d, axis=2), 1e-300), 0.0, 1.0)
        return np.min(np.linalg.norm(p - (a + t[:, :, None] * d), axis=2), axis=1)

    def top(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Highest boundary point above each x: (y_top, outward unit normal), NaN where none."""
        v = np.asarray(self.vertices)
        a, b = v, np.roll(v, -1, axis=0)
        x = np.asarray(x, dtype=float)[:, None]
        lo, hi = np.minimum(a[:, 0], b[:, 0])[None, :], np.maximum(a[:, 0], b[:, 0])[None, :]
        vertical = np.isclose(a[:, 0], b[:, 0])[None, :]
        on = (x >= lo - 1e-12) & (x <= hi + 1e-12) & ~vertical
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (x - a[:, 0][None, :]) / (b[:, 0] - a[:, 0])[None, :]
        y = a[:, 1][None, :] + t * (b[:, 1] - a[:, 1])[None, :]
        y = np.where(on, y, -np.inf)
        k = np.argmax(y, axis=1)
        y_top = y[np.arange(len(x)), k]
        d = b[k] - a[k]
        n = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.linalg.norm(d, axis=1)[:, None]
        n = np.where(n[:, 1:2] < 0, -n, n)  # the top of a body faces upward
        found = np.isfinite(y_top)
        return np.where(found, y_top, np.nan), np.where(found[:, None], n, np.nan)


@dataclass(frozen=True)
class Rectangle:
    """An axis-aligned body [x0, x1] x [y0, y1] in metres; ``material`` and ``name`` as for `Polygon`
    (None: the scene's material; "": no name)."""

    x0: float
    y0: float
    x1: float
    y1: float
    material: Material | None = None
    name: str = ""

    def __post_init__(self):
        _check_body_material(self.material, "rectangle")
        require(isinstance(self.name, str), f"rectangle.name must be a string, got {self.name!r}")
        for name in ("x0", "y0", "x1", "y1"):
            object.__setattr__(self, name, finite_value(f"rectangle.{name}", getattr(self, name)))
        require(self.x1 > self.x0 and self.y1 > self.y0, f"rectangle needs x1 > x0 and y1 > y0, got {self}")

    def __repr__(self) -> str:
        return _body_repr(self)

    def polygon(self) -> Polygon:
        return Polygon(((self.x0, self.y0), (self.x1, self.y0), (self.x1, self.y1), (self.x0, self.y1)),
                       material=self.material, name=self.name)


def _body_repr(self) -> str:
    """The dataclass repr without ``material=None`` and ``name=""`` (the defaults)."""
    parts = [f"{f.name}={getattr(self, f.name)!r}" for f in dataclasses.fields(self)
             if not (f.name == "material" and self.material is None) and not (f.name == "name" and not self.name)]
    return f"{type(self).__name__}({', '.join(parts)})"


def _check_body_material(material, what: str) -> None:
    require(material is None or isinstance(material, Soil),
             f"{what}.material must be a jmpm.Material (or another law's material, a jmpm.laws.Soil) or None (the "
             "scene's), got "
             f"{type(material).__name__}")


Shape = Rectangle | Polygon


def as_polygon(shape: Shape) -> Polygon:
    return shape.polygon() if isinstance(shape, Rectangle) else shape


# --------------------------------------------------------------------------------------------
# Material
# --------------------------------------------------------------------------------------------


# `Material` (linear elasticity) is `jmpm.laws.linear_elastic.Material`; every law's material derives
# from `jmpm.laws.registry.Soil` and declares its parameters in the law's own file.


# --------------------------------------------------------------------------------------------
# Boundary conditions
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Walls:
    """Mechanical condition on each grid wall: "fixed", "roller" or "free"."""

    left: str = "roller"
    right: str = "roller"
    bottom: str = "fixed"
    top: str = "free"

    def __post_init__(self):
        for side in WALLS:
            kind = getattr(self, side)
            require(kind in WALL_KINDS, f"walls.{side} must be one of {WALL_KINDS}, got {kind!r}")


@dataclass(frozen=True)
class Drainage:
    """Hydraulic condition on each grid wall: True = drained (p = 0), False = impermeable."""

    left: bool = False
    right: bool = False
    bottom: bool = False
    top: bool = True

    def __post_init__(self):
        for side in WALLS:
            require(isinstance(getattr(self, side), bool), f"drainage.{side} must be true or false")


# --------------------------------------------------------------------------------------------
# Loads: time functions and surface tractions
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Table:
    """Piecewise-linear time function through (t [s], value [kPa]) points, held constant after."""

    times: tuple[float, ...]
    values: tuple[float, ...]

    def __post_init__(self):
        t = tuple(finite_value("table time", x) for x in as_items("table times", self.times))
        v = tuple(finite_value("table value", x) for x in as_items("table values", self.values))
        require(len(t) == len(v) >= 1, "a load table needs as many times as values, at least one")
        require(all(b > a for a, b in zip(t, t[1:])), "load table times must increase strictly")
        require(t[0] >= 0, "load table times must be >= 0 s")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "values", v)

    def table(self) -> Table:
        return self

    def __call__(self, t):
        return np.interp(t, self.times, self.values) if len(self.times) > 1 else np.full_like(np.asarray(t, float), self.values[0])


@dataclass(frozen=True)
class Step:
    """A load q [kPa] applied at t = 0 and held."""

    q: float

    def __post_init__(self):
        object.__setattr__(self, "q", finite_value("step.q", self.q))

    def table(self) -> Table:
        return Table((0.0,), (float(self.q),))

    def __call__(self, t):
        return self.table()(t)


@dataclass(frozen=True)
class Ramp:
    """A load rising linearly from 0 at t = 0 to q [kPa] at t = t_ramp [s], then held."""

    q: float
    t_ramp: float

    def __post_init__(self):
        object.__setattr__(self, "q", finite_value("ramp.q", self.q))
        object.__setattr__(self, "t_ramp", finite_value("ramp.t_ramp", self.t_ramp))
        require(self.t_ramp > 0, f"ramp.t_ramp must be > 0 s, got {self.t_ramp}")

    def table(self) -> Table:
        return Table((0.0, float(self.t_ramp)), (0.0, float(self.q)))

    def __call__(self, t):
        return self.table()(t)


TimeFunction = Step | Ramp | Table


@dataclass(frozen=True)
class SurfaceLoad:
    """Pressure q(t) [kPa] normal to the body's top surface for x0 <= x <= x1 [m] (in axisymmetry on
    the annulus x0 <= r <= x1: its nodal forces per radian [kN/rad]).

    Positive q pushes into the body (a surcharge).  The load is carried by surface tracers that
    move with the body, so it stays on the deformed surface.
    """

    x0: float
    x1: float
    q: TimeFunction

    def __post_init__(self):
        object.__setattr__(self, "x0", finite_value("load.x0", self.x0))
        object.__setattr__(self, "x1", finite_value("load.x1", self.x1))
        require(self.x1 > self.x0, f"a load needs x1 > x0, got {self.x0}..{self.x1}")
        require(isinstance(self.q, (Step, Ramp, Table)), "load.q must be a Step, Ramp or Table time function")


@dataclass(frozen=True)
class SettlementGauge:
    """Mean settlement [m, positive downward] of the top surface over x0 <= x <= x1 [m] (in
    axisymmetry the mean over the annulus, weighted by the radius).

    x1 = x0 (the default) is a settlement plate at a single point.
    """

    x0: float
    x1: float | None = None
    name: str = ""

    def __post_init__(self):
        object.__setattr__(self, "x0", finite_value("gauge.x0", self.x0))
        object.__setattr__(self, "x1", self.x0 if self.x1 is None else finite_value("gauge.x1", self.x1))
        require(self.x1 >= self.x0, f"a settlement gauge needs x1 >= x0, got {self.x0}..{self.x1}")
        require(isinstance(self.name, str), f"gauge.name must be a string, got {self.name!r}")


@dataclass(frozen=True)
class RigidFooting:
    """A rigid strip footing on the body's top surface over x0 <= x <= x1 [m], driven at a
    prescribed settlement rate (displacement control, ``velocity=``) or pushed by a prescribed
    force (force control, ``force=``).

    In each of its columns the two grid nodes of the cell its base is in move so that the soil at the
    base moves with the footing (`jmpm.footing`), pushed by the footing's force at the base:
    vertically at `velocity`, and for a rough footing (``rough=True``) not at all horizontally (a
    smooth one, the default, leaves the soil free to slide).  The surface under it must be flat and lie on a grid line at the start.
    `Result.footing_force` is the vertical reaction the soil gives (kN per metre out of plane,
    compression positive; a half model gives half) and `Result.footing_settlement` the footing's
    settlement [m, positive downward].  In an axisymmetric scene the footing is circular: a disc of
    radius x1 when x0 = 0 (on the axis), an annulus otherwise, and its force is per radian [kN/rad]
    (the whole footing's force 2 pi times it; `jmpm.analysis.bearing.loaded_area`).

    Under force control the footing has no mass of its own and the soil's reaction R is the force
    F(t) at every step: in the explicit mode the footing's rate over the step is solved within the
    step, with the accelerations and the pore pressure (`jmpm.boundary.footing.BasePairs`), in the
    implicit mode its settlement increment is an unknown of the Newton system; a force beyond the
    soil's capacity makes the footing run away (the run then stops when material leaves the grid).
    Apply the force slowly against the wave transit time for a quasi-static response.

    Args:
        x0, x1: the footing's extent [m], x1 > x0.
        velocity: settlement rate [m/s], positive downward: a number (constant from t = 0) or a
            `Step`, `Ramp` or `Table` time function of it.  The default (neither velocity nor force):
            0, a footing held in place.
        force: instead of `velocity`, the vertical force on the soil [kN per metre out of plane,
            compression positive, of the modelled part: half of it in a half model; kN/rad in
            axisymmetry]: a number or a time function.
        rough: tie the horizontal motion of the soil under the footing too.
        name: a label.
        drained: whether water passes through the footing: False (the default, a concrete or steel
            footing): the faces from the soil under it to the empty cells above its base are
            impermeable (the cells of its columns whose centre lies above the base); True: its base
            is the drained free surface, as the soil's surface anywhere else.
    """

    x0: float
    x1: float
    velocity: float | TimeFunction | None = None
    rough: bool = False
    name: str = ""
    force: float | TimeFunction | None = None
    drained: bool = False

    def __post_init__(self):
        object.__setattr__(self, "x0", finite_value("footing.x0", self.x0))
        object.__setattr__(self, "x1", finite_value("footing.x1", self.x1))
        require(self.x1 > self.x0, f"a footing needs x1 > x0, got {self.x0}..{self.x1}")
        require(self.velocity is None or self.force is None,
                 "a footing is driven by velocity= (displacement control) or force= (force control), not both")
        if self.force is not None:
            if not isinstance(self.force, (Step, Ramp, Table)):
                object.__setattr__(self, "force", Step(finite_value("footing.force", self.force)))
        elif self.velocity is None:
            object.__setattr__(self, "velocity", Step(0.0))
        elif not isinstance(self.velocity, (Step, Ramp, Table)):
            object.__setattr__(self, "velocity", Step(finite_value("footing.velocity", self.velocity)))
        require(isinstance(self.rough, bool), f"footing.rough must be True or False, got {self.rough!r}")
        require(isinstance(self.drained, bool), f"footing.drained must be True or False, got {self.drained!r}")
        require(isinstance(self.name, str), f"footing.name must be a string, got {self.name!r}")

    @property
    def force_controlled(self) -> bool:
        return self.force is not None

    @property
    def program(self):
        """The time function that drives it: `force` [kN/m] or `velocity` [m/s]."""
        return self.force if self.force is not None else self.velocity


# --------------------------------------------------------------------------------------------
# Scene
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Scene:
    """Everything the solver needs to know about a problem, validated on construction.

    Args:
        grid: the background grid.
        bodies: rectangles and/or polygons filled with material points (their union).  A body may
            carry its own material (layered ground); `materials` lists them.
        material: the soil of every body without a material of its own (default values of
            `jmpm.Params`).
        points_per_cell: n, so that each full cell holds n x n material points.
        dt: time step [s], or "auto" (the default): the largest step within `Explicit.safety` x the
            integrator's stability limit (for the scene's grid and material) that divides
            `output_interval`.  `scene.dt` stays what was asked for; `scene.time_step` is the step
            used (a pure function of the scene, so `replace(grid=...)` picks a new one); runs log
            the choice (logger "jmpm").
        t_end: end time [s]; a whole number of output intervals (anything else is refused).
        output_interval: time between saved frames [s]; a multiple of dt.  Frames are saved at
            t = 0, output_interval, 2 output_interval, ..., t_end.
        walls, drainage: boundary conditions on the grid walls.
        loads: surface loads.
        gravity: apply the buoyant weight (rho - rho_w) g (rho g for a dry scene) and start from
            geostatic effective stress (K0 = nu / (1 - nu)); off by default.
        water: True (default): saturated soil, the coupled u-p scheme.  False: a dry skeleton, no
            pore water at all; the compiled step has no pressure solve, `material.rho` is the dry
            density and k, porosity, Kf, rho_w are not used (pore pressures are reported as 0).
        g: gravitational acceleration [m/s2] (also enters Darcy's law through k / g).
        gauges: settlement gauges (the first is `Result.settlement`); each must lie entirely over
            the bodies.
        sensors: pore-pressure sensors, points (x, y) [m] in the initial configuration, inside a
            body or on its boundary; they move with the soil.
        footings: rigid footings (`jmpm.RigidFooting`), each on the top surface, on a grid line.
        boundary: further boundary contributions (`jmpm.Boundary` objects, e.g. a spring foundation
            or a traction defined by the user): each one object with its own state, asked by both
            integrators' steps (`jmpm.boundary.base`); hashable, with distinct names.  They act
            after the footings, in this order.
        water_table: with gravity and water, the height y [m] of the phreatic surface: below it the
            pore water is hydrostatic (rho_w g (y_w - y)) plus the excess pressure the solver
            computes and the soil carries its buoyant weight (rho - rho_w) g; above it the soil carries
            its full weight rho g (no suction is modelled; the pores there are still solved as
            saturated, drained at the surface).  None (default): at or above the ground everywhere.
        initial_state: with gravity, how the run starts: "k0" (the default: the geostatic stress of
            horizontal layers, `jmpm.integrators.explicit.geostatic_stress`, from the material above
            each point), "k0_far_field" (the same stress, from the layers of the far side, the
            largest x, at each point's level: for a cone, pile or plate wished in place, whose faces
            carry the stress of the undisturbed ground; `jmpm.discretisation.far_field_overburden`)
            or "settled" (a drained, damped gravity loading from the K0 state to rest first,
            `jmpm.settle_under_gravity`: sloping ground, levees).
        shape_functions: "gimp" (the default: a domain per material point, continuous as points
            cross cell faces, cell volumes that follow the material; `jmpm.kernels.shape`) or
            "linear" (the paper's MPM: the Q4 functions at the point).
        anti_locking: "none" (the default) or "bbar": the volumetric part of each point's strain
            increment is replaced by its mean over the material of the cells its domain covers
            (B-bar; `jmpm.integrators.explicit.cell_averaged_volumetric`), which lifts the
            volumetric locking of nearly isochoric (plastic or nearly incompressible) flow.  The
            points' deformation gradients and volumes follow the averaged increment, and the nodal
            forces are its transpose (each point's in-plane mean stress replaced by its cells'
            mean, `jmpm.integrators.explicit.cell_averaged_mean_stress`), so that they derive from
            the internal work.  In axisymmetry the volumetric strain and the mean stress hold the
            hoop components too.
        integrator: the time integrator the step is built from: `jmpm.Explicit(...)` (the default:
            the paper's scheme, dt bound by its stability limit) or `jmpm.Implicit(...)`
            (displacement and pressure solved together by Newton's method each step: no stability
            limit, dt = "auto" from the consolidation time H^2 / c_v; quasi-static, or implicit
            Newmark with ``dynamics="newmark"``), or the name of either ("explicit", "implicit")
            for its defaults.
        pressure_solver: the explicit step's pressure solve (`jmpm.CG`: tolerance, iteration cap,
            preconditioner).
        adjoint: what reverse mode keeps of the time loop (`jmpm.Checkpoint`).
        output: what is stored besides gauges and sensors (`jmpm.OutputOptions(save_fields=...)`).
        name: a label.
        stages: staged construction (`jmpm.Stage`: bodies placed or removed by their names during
            the run, `jmpm.problem.stages`): an inactive body has no mass, stiffness, weight or pore
            pressure; one being placed has its weight ramped in over the stage's duration, its points
            starting from the stress of their own weight.  With gravity, the start is the K0 one of the
            bodies in place at t = 0 (initial_state = "settled" is refused with stages).
        geometry: "plane_strain" (the default: per unit thickness, the out-of-plane strain zero) or
            "axisymmetric": x is the radius r >= 0 and y the axial coordinate, everything per radian
            of the circumference: point volumes [m3/rad] = area x r, masses [Mg/rad], nodal forces
            and surface loads' forces [kN/rad], the boundary contributions' forces taken as per
            radian too, flows [m3/s/rad]; the out-of-plane component (``zz`` of the stress) is the
            hoop one and the laws see the hoop strain increment du_r / r.  A grid whose left wall
            is at x0 = 0 has the axis there: its wall must be "roller" (u_r = 0) or "fixed" and
            impermeable; with x0 > 0 the left wall is an inner cylindrical face (a drain, a
            cavity) with the conditions given.  A rigid footing is circular (its x0..x1 an annulus
            or, from the axis, a disc; its force per radian) and B-bar averages the volumetric
            strain with the hoop strain in it.  Every material's law must declare the geometry
            (`jmpm.laws.base.geometries_of`).

    The numerics are components (`jmpm.problem.options`), each validated on construction and
    static in the compiled program.
    """

    grid: Grid
    bodies: tuple[Shape, ...]
    material: Material = field(default_factory=Material)
    points_per_cell: int = 2
    dt: float | str = "auto"
    t_end: float = 3000.0
    output_interval: float = 10.0
    walls: Walls = field(default_factory=Walls)
    drainage: Drainage = field(default_factory=Drainage)
    loads: tuple[SurfaceLoad, ...] = ()
    gravity: bool = False
    water: bool = True
    g: float = 9.81
    gauges: tuple[SettlementGauge, ...] = ()
    sensors: tuple[tuple[float, float], ...] = ()
    footings: tuple[RigidFooting, ...] = ()
    boundary: tuple[Boundary, ...] = ()
    water_table: float | None = None
    initial_state: str = "k0"
    shape_functions: str = "gimp"
    anti_locking: str = "none"
    integrator: Explicit | Implicit = field(default_factory=Explicit)
    pressure_solver: CG = field(default_factory=CG)
    adjoint: Checkpoint = field(default_factory=Checkpoint)
    output: OutputOptions = field(default_factory=OutputOptions)
    name: str = "scene"
    stages: tuple[Stage, ...] = ()
    geometry: str = "plane_strain"

    parts = {"integrator": (INTEGRATORS, ()), "pressure_solver": ((CG,), ()), "adjoint": ((Checkpoint,), ()),
             "output": ((OutputOptions,), ())}

    def __post_init__(self):
        self._as_tuples()
        self._check_components()
        self._check_times()
        self._check_start_and_fluid()
        self._check_geometry()
        self._check_placement()

    def _as_tuples(self):
        """The sequences as tuples (lists accepted; a single body alone too), the boundary contributions
        checked (`check_contributions`), each sensor an (x, y) pair of finite floats [m]."""
        bodies = as_items("bodies", self.bodies, single=(Rectangle, Polygon))
        object.__setattr__(self, "bodies", bodies)
        object.__setattr__(self, "loads", as_items("loads", self.loads))
        object.__setattr__(self, "gauges", as_items("gauges", self.gauges))
        object.__setattr__(self, "footings", as_items("footings", self.footings))
        object.__setattr__(self, "boundary", check_contributions(self.boundary))
        object.__setattr__(self, "stages", check_stages(self.stages, tuple(getattr(b, "name", "") for b in bodies)))
        sensors = []
        for i, s in enumerate(as_items("sensors", self.sensors)):
            pt = as_items(f"sensors[{i}]", s)
            require(len(pt) == 2, f"sensors[{i}] must be an (x, y) point in m, got {s!r}")
            sensors.append((finite_value(f"sensors[{i}][0]", pt[0]), finite_value(f"sensors[{i}][1]", pt[1])))
        object.__setattr__(self, "sensors", tuple(sensors))

    def _check_components(self):
        """Each field of the right type: grid, material, walls, drainage, bodies, points per cell, the
        numerics' components (`parts`), shape functions and anti-locking among their choices, the flags."""
        require(isinstance(self.grid, Grid), "scene.grid must be a jmpm.Grid")
        require(isinstance(self.material, Soil), "scene.material must be a jmpm.Material (a jmpm.laws.Soil)")
        require(isinstance(self.walls, Walls), "scene.walls must be a jmpm.Walls")
        require(isinstance(self.drainage, Drainage), "scene.drainage must be a jmpm.Drainage")
        require(len(self.bodies) >= 1, "a scene needs at least one body")
        require(all(isinstance(b, (Rectangle, Polygon)) for b in self.bodies), "bodies must be Rectangle or Polygon")
        object.__setattr__(self, "points_per_cell", integer_in("points_per_cell", self.points_per_cell, 1, 8))
        for name, (kinds, strings) in self.parts.items():
            component_field(self, name, kinds, strings)
        for name, choices in (("shape_functions", SHAPE_FUNCTIONS), ("anti_locking", ANTI_LOCKING)):
            value = getattr(self, name)
            require(isinstance(value, str) and value in choices,
                     f"Scene.{name} must be one of {', '.join(repr(c) for c in choices)}, got {value!r}")
        for name in ("gravity", "water"):
            require(isinstance(getattr(self, name), bool), f"{name} must be True or False, got {getattr(self, name)!r}")
        require(isinstance(self.name, str), f"name must be a string, got {self.name!r}")

    def _check_times(self):
        """t_end, output_interval, g and a numeric dt finite floats [s], [m/s2]; t_end a whole number
        (at most MAX_FRAMES) of output intervals, the output interval a whole multiple of a numeric dt."""
        for name in ("t_end", "output_interval", "g"):
            object.__setattr__(self, name, finite_value(name, getattr(self, name)))
        require(self.output_interval > 0, f"output_interval must be > 0 s, got {self.output_interval}")
        require(self.t_end > 0, f"t_end must be > 0 s, got {self.t_end}")
        if isinstance(self.dt, str):
            require(self.dt == "auto", f"dt must be a number of seconds or 'auto', got {self.dt!r}")
        else:
            dt = finite_value("dt", self.dt)
            require(dt > 0, f"dt must be > 0 s, got {self.dt}")
            object.__setattr__(self, "dt", dt)
        n_int = self.t_end / self.output_interval
        require(n_int <= MAX_FRAMES, f"t_end / output_interval = {n_int:.3g} frames: at most {MAX_FRAMES} "
                 "(raise output_interval)")
        if abs(n_int - round(n_int)) > 1e-9 * max(1.0, n_int) or round(n_int) < 1:
            lo, hi = math.floor(n_int) * self.output_interval, math.ceil(n_int) * self.output_interval
            choices = f"{hi:.12g}" if lo <= 0 else f"{lo:.12g} or {hi:.12g}"
            raise ConfigError(f"t_end ({self.t_end:.12g} s) must be a whole number of output intervals "
                              f"({self.output_interval:.12g} s): use t_end = {choices} s")
        if isinstance(self.dt, float):
            ratio = self.output_interval / self.dt
            require(ratio >= 1 - 1e-9 and abs(ratio - round(ratio)) < 1e-6 * max(1.0, ratio),
                     f"output_interval ({self.output_interval} s) must be a whole multiple of dt ({self.dt} s)")
        require(self.g > 0, f"g must be > 0 m/s2, got {self.g}")

    def _check_start_and_fluid(self):
        """The initial state ("k0", "k0_far_field", or "settled" with gravity), the water table [m], one pore fluid
        (Kf, rho_w) for every material, and a step dt = "auto" can find (`time_step`)."""
        require(self.initial_state in ("k0", "k0_far_field", "settled"),
                 f"initial_state must be 'k0', 'k0_far_field' or 'settled', got {self.initial_state!r}")
        require(self.initial_state != "settled" or self.gravity, "initial_state = 'settled' needs gravity=True")
        require(self.initial_state != "k0_far_field" or not self.stages,
                "initial_state = 'k0_far_field' with stages: use initial_state = 'k0' (each staged body starts "
                "from the geostatic stress at its placement)")
        require(self.initial_state != "settled" or not self.stages,
                 "initial_state = 'settled' with stages: the settling phase would place the staged bodies too; "
                 "use initial_state = 'k0' (the bodies in place at t = 0 start from their geostatic stress)")
        if self.water_table is not None:
            object.__setattr__(self, "water_table", finite_value("water_table", self.water_table))
            # (without gravity there is no hydrostatic pressure nor buoyant weight for it to set)
            require(self.gravity, f"water_table = {self.water_table} m needs gravity = true (it sets the hydrostatic "
                    "pore pressure and the buoyant weight below it); remove it, or turn gravity on")
        for i, m in enumerate(self.materials[1:], start=1):
            for name in ("Kf", "rho_w"):  # the pore water is one fluid
                require(getattr(m, name) == getattr(self.material, name),
                         f"materials[{i}].{name} = {getattr(m, name):g} differs from the scene material's "
                         f"{getattr(self.material, name):g}: the pore water is one fluid, give every material "
                         f"the same {name}")
        _ = self.time_step  # dt = "auto" must be possible for this grid and material (computed once, cached)

    @property
    def axisymmetric(self) -> bool:
        """Whether `geometry` is "axisymmetric" (x the radius r, quantities per radian)."""
        return self.geometry == "axisymmetric"

    def describe_geometry(self) -> str:
        """The geometry in words, with the units of its extensive quantities (the summaries a run and
        ``jmpm info`` print)."""
        if not self.axisymmetric:
            return "plane strain (per metre out of plane: forces kN/m, flows m2/s)"
        return "axisymmetric (x = radius r, per radian: forces kN/rad, flows m3/s/rad)"

    def _check_geometry(self):
        """`geometry` one of `GEOMETRIES`; in axisymmetry the radius x >= 0 everywhere (grid and
        bodies), the axis (a left wall at x0 = 0) a roller or fixed, impermeable wall, and laws that
        declare the geometry (`jmpm.laws.base.geometries_of`)."""
        require(isinstance(self.geometry, str) and self.geometry in GEOMETRIES,
                 f"Scene.geometry must be one of {', '.join(repr(g) for g in GEOMETRIES)}, got {self.geometry!r}")
        if not self.axisymmetric:
            return
        x0 = self.grid.origin[0]
        require(x0 >= 0, f"geometry = 'axisymmetric': x is the radius r >= 0, but the grid starts at x0 = {x0:g} m "
                 "(put the axis at x0 = 0, or an inner face at x0 > 0)")
        for i, b in enumerate(self.bodies):
            x_min = float(np.asarray(as_polygon(b).vertices)[:, 0].min())
            require(x_min >= 0, f"geometry = 'axisymmetric': bodies[{i}] reaches x = {x_min:g} m < 0, but x is the "
                     "radius r >= 0 (model the half r >= 0 only)")
        if x0 == 0:
            require(self.walls.left in ("roller", "fixed"),
                     f"geometry = 'axisymmetric' with x0 = 0: the left wall is the axis (radial displacement zero), "
                     f"walls.left must be 'roller' (or 'fixed'), got {self.walls.left!r}")
            require(not self.drainage.left, "geometry = 'axisymmetric' with x0 = 0: the left wall is the axis (no "
                    "flow across it), drainage.left must be false")
        for i, m in enumerate(self.materials):
            law = m.law
            require("axisymmetric" in geometries_of(law),
                     f"geometry = 'axisymmetric': materials[{i}]'s law {type(law).__name__} does not declare "
                     f"'axisymmetric' in its `geometries` (it would not see the hoop strain increment "
                     f"grad_du[2, 2] = du_r / r; `jmpm.laws.base`)")

    def _check_placement(self):
        """Bodies within the grid; loads, gauges and footings on the top surface (a footing on a grid
        line, over nodes); each boundary contribution's own check (`Boundary.validate`); sensors in
        the grid and in the soil."""
        x_min, y_min, x_max, y_max = self.grid.extent
        tol = 1e-9 * max(1.0, abs(x_max) + abs(y_max))
        for i, b in enumerate(self.bodies):
            v = np.asarray(as_polygon(b).vertices)
            require(
                v[:, 0].min() >= x_min - tol and v[:, 0].max() <= x_max + tol
                and v[:, 1].min() >= y_min - tol and v[:, 1].max() <= y_max + tol,
                f"bodies[{i}] {b} lies (partly) outside the grid [{x_min}, {x_max}] x [{y_min}, {y_max}] m",
            )
        for i, ld in enumerate(self.loads):
            require(isinstance(ld, SurfaceLoad), f"loads[{i}] must be a jmpm.SurfaceLoad")
            self._require_on_surface(f"loads[{i}] on x = {ld.x0:g}..{ld.x1:g} m", ld.x0, ld.x1)
        for i, gg in enumerate(self.gauges):
            require(isinstance(gg, SettlementGauge), f"gauges[{i}] must be a jmpm.SettlementGauge")
            self._require_on_surface(f"gauges[{i}] ({gg.name or 'unnamed'}) on x = {gg.x0:g}..{gg.x1:g} m",
                                     gg.x0, gg.x1)
        for i, ft in enumerate(self.footings):
            require(isinstance(ft, RigidFooting), f"footings[{i}] must be a jmpm.RigidFooting")
            where = f"footings[{i}] ({ft.name or 'unnamed'}) on x = {ft.x0:g}..{ft.x1:g} m"
            self._require_on_surface(where, ft.x0, ft.x1)
            self.footing_row(i)  # on a grid line, over grid nodes
        for c in self.boundary:
            c.validate(self)
        for i, s in enumerate(self.sensors):
            require(x_min <= s[0] <= x_max and y_min <= s[1] <= y_max, f"sensors[{i}] at {s} m is outside the grid")
            require(bool(self.in_material(np.array([s]))[0]),
                     f"sensors[{i}] at {s} m is not in the soil (it would read 0 kPa in air): place it inside a "
                     f"body or on its boundary")

    # -- derived quantities --------------------------------------------------------------------

    @functools.cached_property
    def materials(self) -> tuple[Material, ...]:
        """The distinct materials of the scene: ``materials[0]`` is `material` (every body without
        its own), then each body's own material in the order of `bodies` (equal values counted
        once).  `jmpm.Params` addresses material i > 0 as ``Params(materials={i: Params(...)})``."""
        out = [self.material]
        for b in self.bodies:
            if b.material is not None and b.material not in out:
                out.append(b.material)
        return tuple(out)

    def body_material_index(self, i: int) -> int:
        """Index in `materials` of body i's material."""
        m = self.bodies[i].material
        return 0 if m is None else self.materials.index(m)

    def footing_row(self, i: int) -> tuple[int, np.ndarray]:
        """(grid row j, node columns (n,)) of the nodes under footing i: the surface must be flat and
        on a grid line there, and the footing must cover at least one node."""
        ft = self.footings[i]
        gr = self.grid
        h, (x0g, y0g) = gr.cell_size, gr.origin
        where = f"footings[{i}] ({ft.name or 'unnamed'}) on x = {ft.x0:g}..{ft.x1:g} m"
        xs = np.linspace(ft.x0, ft.x1, 9)
        y, _ = self.top_surface(xs)
        require(np.ptp(y) <= 1e-9 * max(1.0, abs(y[0])), f"{where}: the surface under a rigid footing must be flat")
        j = (y[0] - y0g) / h
        require(abs(j - round(j)) <= 1e-6, f"{where}: the surface under it (y = {y[0]:g} m) must be on a grid line "
                 f"(y0 + j * {h:g} m)")
        tol = 1e-9 * max(1.0, abs(ft.x0) + abs(ft.x1))
        cols = np.arange(gr.shape[0] + 1)
        xn = x0g + cols * h
        cols = cols[(xn >= ft.x0 - tol) & (xn <= ft.x1 + tol)]
        require(len(cols) >= 1, f"{where} covers no grid node: widen it or refine the grid")
        return int(round(j)), cols

    @property
    def sensor_positions(self) -> np.ndarray:
        """(n_sensors, 2) initial sensor positions [m] (columns of `Result.pore_pressure`)."""
        return np.asarray(self.sensors, dtype=float).reshape(-1, 2)

    # -- the numerics -----------------------------------------------------------------------------

    @functools.cached_property
    def time_step(self) -> float:
        """The step [s] a run takes: `dt`, or for dt = "auto" the integrator's choice (a pure
        function of grid, material, points per cell and solver options)."""
        if not isinstance(self.dt, str):
            return self.dt
        if self.integrator.implicit:  # no stability limit: the consolidation time scale
            return self.integrator.auto_dt_for(self)[0]
        m, limit = self.material, self.stability_limit()
        try:
            dt, _ = self.integrator.auto_dt(self.output_interval, limit, self.integrator.safety)
        except ValueError as e:
            E = type(m).time_step_stiffness(m.values())[0]
            raise ConfigError(f"dt='auto': the stability limit ({limit:.3g} s for material E = {E:g} kPa, "
                              f"rho = {m.rho:g} Mg/m3) would need {e}: check the material or shorten "
                              "output_interval") from None
        return dt

    def stability_limit(self, values: dict | list | None = None) -> float:
        """The smallest of `stability_limits`."""
        return min(self.stability_limits(values))

    def stability_limits(self, values: dict | list | None = None) -> list[float]:
        """The integrator's stability limit [s] for this grid and each material's values (`values`:
        floats by name for `material`, or a list of such dicts, one per entry of `materials`;
        default the scene's).  Each material's stiffness is its law's
        `time_step_stiffness` (E, nu) of these values."""
        if values is None:
            values = [m.values() for m in self.materials]
        elif isinstance(values, dict):
            values = [values] + [m.values() for m in self.materials[1:]]
        limits = []
        for m, v in zip(self.materials, values):
            E, nu = type(m).time_step_stiffness(v)
            limits.append(self.integrator.critical_dt(self.grid.cell_size, self.points_per_cell, E, nu, v["rho"],
                                                      water=self.water, Kf=v["Kf"], porosity=v["porosity"], k=v["k"],
                                                      rho_w=v["rho_w"], g=self.g))
        if self.axisymmetric:
            limits = [dt * self.hoop_stability_factor for dt in limits]
        return limits

    @property
    def hoop_stability_factor(self) -> float:
        """The explicit limit's factor in axisymmetry (1 in plane strain): the hoop stiffness
        (lambda + 2 mu) V S_I^2 / r^2 adds to a node's radial stiffness about 0.4 (h / r_1)^2 of its
        in-plane one at the innermost radially free nodes, r_1 = x0 (an inner face) or h (the first
        column beside the axis; the estimate for 2 x 2 points per cell), so the highest frequency
        grows by the square root of 1 plus that."""
        if not self.axisymmetric:
            return 1.0
        h, x0 = self.grid.cell_size, self.grid.origin[0]
        r_1 = x0 if x0 > 0 else h
        return 1.0 / math.sqrt(1.0 + 0.4 * (h / r_1) ** 2)

    def describe_time_step(self) -> str:
        """One line on how the step was chosen (logged by runs with dt = "auto")."""
        if not isinstance(self.dt, str):
            return f"dt = {self.dt:.6g} s"
        if self.integrator.implicit:
            _, n, t_c = self.integrator.auto_dt_for(self)
            extra = ", and 1/40 of the first mode's period (Newmark)" if self.integrator.dynamic else ""
            return (f"dt='auto' (implicit): dt = {self.time_step:.6g} s, {n} steps per output interval (at most "
                    f"H^2/c_v / {self.integrator.steps_per_consolidation_time:g}, H^2/c_v = {t_c:.4g} s{extra})")
        limit = self.stability_limit()
        return (f"dt='auto': dt = {self.time_step:.6g} s ({100 * self.time_step / limit:.0f}% of the measured "
                f"stability limit {limit:.4g} s for h = {self.grid.cell_size:g} m, {self.points_per_cell}x"
                f"{self.points_per_cell} points per cell; {self.save_every} steps per output interval)")

    @property
    def save_every(self) -> int:
        """Time steps per output interval (graded implicit steps: the most any interval takes; the
        others end with steps that do nothing)."""
        schedule = self.step_schedule
        if schedule is not None:
            return int(schedule.shape[1])
        return int(round(self.output_interval / self.time_step))

    @functools.cached_property
    def step_schedule(self):
        """Graded implicit steps, (n_intervals, save_every) sizes [s] with zeros after each interval's
        last step (`jmpm.Implicit(steps=jmpm.Graded(...))`, `jmpm.Implicit.step_schedule`), or
        None for uniform steps of `time_step`."""
        if not self.integrator.implicit:
            return None
        return self.integrator.step_schedule(self)

    @property
    def n_steps_taken(self) -> int:
        """Steps that advance time (`n_steps` less the empty ones of graded steps)."""
        schedule = self.step_schedule
        return self.n_steps if schedule is None else int(np.count_nonzero(schedule))

    @property
    def n_intervals(self) -> int:
        """Output intervals computed (frames after t = 0)."""
        return max(1, int(round(self.t_end / self.output_interval)))

    @property
    def n_frames(self) -> int:
        """Saved frames, the initial one at t = 0 included."""
        return self.n_intervals + 1

    @property
    def frame_times(self) -> np.ndarray:
        """(n_frames,) output times [s]: 0, output_interval, ..., t_end."""
        return self.output_interval * np.arange(self.n_frames, dtype=float)

    @property
    def n_steps(self) -> int:
        return self.save_every * self.n_intervals

    def _require_on_surface(self, what: str, x0: float, x1: float) -> None:
        """The rule for loads and gauges: every x of [x0, x1] has a body below it (the union of the
        bodies' horizontal extents covers the stretch); nothing is clipped."""
        spans = sorted((float(v[:, 0].min()), float(v[:, 0].max()))
                       for v in (np.asarray(as_polygon(b).vertices) for b in self.bodies))
        tol = 1e-9 * max(1.0, abs(x0) + abs(x1))
        reach, started = x0, False
        for a, b in spans:
            if b < reach - tol:
                continue  # wholly left of what is still to be covered
            if a > reach + tol:
                break  # a gap
            reach, started = max(reach, b), True
        if not started or reach < x1 - tol:
            covered = ", ".join(f"{a:g}..{b:g}" for a, b in spans)
            first = max(reach, x0)
            raise ConfigError(f"{what} is not entirely on a body's top surface (nothing below x = {first:g} m; "
                              f"the bodies span x = {covered} m): shorten it to the body")

    def in_material(self, pts: np.ndarray) -> np.ndarray:
        """Whether each point (n, 2) [m] lies inside a body or on its boundary (within 1e-9 of the scale)."""
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        x_min, y_min, x_max, y_max = self.grid.extent
        tol = 1e-9 * max(1.0, abs(x_max - x_min) + abs(y_max - y_min))
        inside = np.zeros(len(pts), bool)
        for b in self.bodies:
            poly = as_polygon(b)
            inside |= poly.contains(pts) | (poly.distance(pts) <= tol)
        return inside

    def top_surface(self, x: np.ndarray, bodies=None) -> tuple[np.ndarray, np.ndarray]:
        """Top of the union of bodies (`bodies`, default the scene's) above each x: (y [m], outward
        normal), NaN where none."""
        best_y = np.full(len(x), -np.inf)
        best_n = np.full((len(x), 2), np.nan)
        for b in self.bodies if bodies is None else bodies:
            y, n = as_polygon(b).top(x)
            better = np.nan_to_num(y, nan=-np.inf) > best_y
            best_y = np.where(better, y, best_y)
            best_n = np.where(better[:, None], n, best_n)
        return np.where(np.isfinite(best_y), best_y, np.nan), best_n

    def replace(self, **changes) -> Scene:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)
