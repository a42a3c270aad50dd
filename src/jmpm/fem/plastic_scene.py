"""A scene's rigid strip (or, in an axisymmetric scene, circular) footing on a dry elasto-plastic
body, solved by the FEM of `jmpm.fem.footing` (the reference `jmpm fem` writes for footing scenes).

What it models: one rectangular, dry body of linear elastic or Mohr-Coulomb (Tresca) soil (without
a tension cutoff; cohesionless only without the opening state, opening_strain = None), with or
without its own weight, on a fixed base between roller walls; one rigid footing at the body's
left edge (the half model's axis) under displacement control, smooth or rough.  In an
axisymmetric scene (`Scene.geometry`) the body and the grid start at the axis r = 0 and the
footing is a disc of radius x1 on it; everything is per radian.  Small strain,
quasi-static: the answer at each frame is the equilibrium at the footing's settlement then (the
integral of its velocity), whatever the rate.  Gauges read the surface's mean
settlement [m, down positive] (in axisymmetry the mean over the gauge's annulus); the footing's
force is the vertical reaction of the modelled half [kN/m, compression positive; in axisymmetry of
the whole disc per radian, kN/rad: 2 pi times it is the footing's force] as in
`jmpm.Result.footing_force`; sensors read 0 (dry soil).
Everything else is refused by `check_scene` with the reason.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from jmpm.discretisation import Params
from jmpm.fem.biot import FEMResult
from jmpm.fem.footing import FootingProblem, footing_mesh
from jmpm.fem.plastic import MohrCoulombSoil
from jmpm.laws.linear_elastic import Material
from jmpm.laws.mohr_coulomb import MohrCoulomb
from jmpm.laws.registry import law_name
from jmpm.problem.scene import ConfigError, Rectangle, Scene


@dataclasses.dataclass
class FootingFEMResult(FEMResult):
    """`FEMResult` with the footing's histories (n_frames, 1) of `jmpm.Result`: footing_force
    [kN/m, compression positive, of the modelled half; kN/rad in axisymmetry] and
    footing_settlement [m, down positive]."""

    footing_force: np.ndarray = None
    footing_settlement: np.ndarray = None


def check_scene(scene: Scene) -> None:
    """Refuse (ConfigError, with the reason) a footing scene with a part this reference does not
    model (see the module docstring)."""
    name = f"scene {scene.name!r}"
    what = "the elasto-plastic FEM reference"
    if len(scene.footings) != 1:
        raise ConfigError(f"{what} models one rigid footing; {name} has {len(scene.footings)}")
    if scene.stages:
        raise ConfigError(f"{what} does not model staged construction; {name} has {len(scene.stages)} [[stages]]")
    if scene.water:
        raise ConfigError(f"{what} is drained (dry soil): a footing on saturated soil is not modelled; {name} has "
                          "water = true")
    if len(scene.bodies) != 1 or not isinstance(scene.bodies[0], Rectangle):
        raise ConfigError(f"{what} supports a single rectangular body; {name} has {len(scene.bodies)} bodies "
                          f"({', '.join(type(b).__name__ for b in scene.bodies)})")
    body, mat = scene.bodies[0], scene.material
    if body.material is not None and body.material != mat:
        raise ConfigError(f"{what} takes the scene's [material]; {name}'s body has a material of its own: move it "
                          "to [material]")
    if type(mat) not in (Material, MohrCoulomb):
        raise ConfigError(f"{what} models linear elastic and Mohr-Coulomb (Tresca) soil; {name} has material of "
                          f"model = {law_name(mat) or type(mat).__name__!r}")
    if getattr(mat, "tension_cutoff", None) is not None:
        raise ConfigError(f"{what} does not model a tension cutoff; {name} has tension_cutoff = {mat.tension_cutoff:g}")
    if isinstance(mat, MohrCoulomb) and mat.law.opening:
        raise ConfigError(f"{what} does not model the opening of cohesionless points; {name} has cohesion = 0 and "
                          f"opening_strain = {mat.opening_strain:g} (opening_strain = None, or inf in a scene file: the plain law)")
    for part, present in (("surface loads", scene.loads), ("boundary contributions", scene.boundary)):
        if present:
            raise ConfigError(f"{what} does not model {part} beside the footing; {name} has {len(present)}")
    if scene.water_table is not None:
        raise ConfigError(f"{what} does not model a water table; {name} has water_table = {scene.water_table:g}")
    _check_geometry(scene, body, scene.footings[0], name, what)


def _check_geometry(scene, body, footing, name, what):
    gx0, gy0, gx1, _ = scene.grid.extent
    tol = 1e-9 * max(1.0, gx1 - gx0)
    walls = scene.walls
    if (walls.left, walls.right, walls.bottom) != ("roller", "roller", "fixed") or abs(body.x0 - gx0) > tol \
            or abs(body.x1 - gx1) > tol or abs(body.y0 - gy0) > tol:
        raise ConfigError(f"{what} models a body between roller walls on a fixed base (the half model: the "
                          f"footing's centre line on the left wall); {name} has walls left {walls.left!r}, right "
                          f"{walls.right!r}, bottom {walls.bottom!r} and a body {body.x0:g}..{body.x1:g} x "
                          f"{body.y0:g}..{body.y1:g} in a grid {gx0:g}..{gx1:g} wide from y = {gy0:g}")
    if footing.force_controlled:
        raise ConfigError(f"{what} pushes the footing by displacement (velocity =); {name}'s footing is force "
                          "controlled")
    if scene.axisymmetric and abs(gx0) > tol:
        raise ConfigError(f"{what} models a circular footing on the axis (a disc: grid and body from r = 0); {name} "
                          f"is axisymmetric with its grid from r = {gx0:g} (an inner face, an annular footing)")
    if abs(footing.x0 - body.x0) > tol or footing.x1 >= body.x1 - tol:
        raise ConfigError(f"{what} models a footing from the half model's axis (x0 = {body.x0:g}) to inside the "
                          f"body; {name}'s footing spans {footing.x0:g}..{footing.x1:g}")


def soil_of(params, scene: Scene) -> tuple[MohrCoulombSoil, dict]:
    """The FEM soil of the scene's material (with `params`' values where given) and the parameters
    it used (flat names: what the output file lists)."""
    vals = {n: float(v) for n, v in (params if params is not None else Params()).filled(scene.material).items()}
    type(scene.material).check_values(vals, "params.")
    used = {k: vals[k] for k in ("E", "nu")}
    if type(scene.material) is MohrCoulomb:
        used |= {k: vals[k] for k in ("cohesion", "friction_angle", "dilation_angle")}
    if scene.gravity:
        used["rho"] = vals["rho"]
    soil = MohrCoulombSoil(E=used["E"], nu=used["nu"], cohesion=used.get("cohesion", math.inf),
                           friction_angle=used.get("friction_angle", 0.0), dilation_angle=used.get("dilation_angle", 0.0),
                           unit_weight=used.get("rho", 0.0) * scene.g)
    return soil, used


def footing_settlements(footing, times) -> np.ndarray:
    """(n,) the footing's settlement [m] at `times` [s]: the exact integral of its piecewise-linear
    velocity table (held after its last point) from t = 0."""
    tab = footing.velocity.table()
    t = np.unique(np.concatenate([[0.0], [x for x in tab.times if x < times[-1]], times]))
    v = tab(t)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    return np.interp(times, t, s)


def simulate(params, scene: Scene, *, refine: int = 1) -> FootingFEMResult:
    """The footing scene's FEM reference on the graded mesh of refinement `refine` (see
    `jmpm.fem.footing.footing_mesh`): its histories at the scene's frames."""
    t_start = time.perf_counter()
    if isinstance(refine, bool) or not isinstance(refine, (int, np.integer)) or refine < 1:
        raise ConfigError(f"refine must be a whole number >= 1, got {refine!r}")
    check_scene(scene)
    soil, used = soil_of(params, scene)
    body, footing = scene.bodies[0], scene.footings[0]
    b = footing.x1 - footing.x0
    # the mesh in the body's own frame: x from its left edge (the axis), y = 0 at its top
    mesh = footing_mesh(b, int(refine), body.x1 - body.x0, body.y1 - body.y0)
    fp = FootingProblem(soil, mesh, b, footing.rough, axisymmetric=scene.axisymmetric)
    times = scene.frame_times
    s_frames = footing_settlements(footing, times)
    force, settle, gauges = [], [], []
    for s in s_frames:
        fp.push_to(float(s), ds_max=2 * fp.s_ref, ds_min=1e-6 * fp.s_ref)
        force.append(fp.force)
        settle.append(fp.settlement)
        gauges.append([fp.surface_settlement(g.x0 - body.x0, g.x1 - body.x0) for g in scene.gauges])
    n = len(times)
    return FootingFEMResult(
        times=times, settlements=np.asarray(gauges, float).reshape(n, len(scene.gauges)),
        pore_pressure=np.zeros((n, len(scene.sensors))), fields={}, scene=scene,
        wall_time=time.perf_counter() - t_start,
        info=dict(model="elasto-plastic P2 footing", n_dofs=int(fp.model.ndof), n_elements=int(mesh.t.shape[1]),
                  refine=int(refine), rough=bool(footing.rough), geometry=scene.geometry,
                  footing_force_unit="kN/rad (per radian)" if scene.axisymmetric else "kN/m (of the half model)"),
        parameters=used, footing_force=np.asarray(force).reshape(n, 1), footing_settlement=np.asarray(settle).reshape(n, 1))
