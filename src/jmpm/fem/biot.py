"""Quasi-static Biot u-p finite elements, the project's independent reference.

Taylor-Hood quadrilaterals (biquadratic displacement Q2, bilinear pressure Q1) on a structured
mesh of the scene's rectangular body, assembled with scikit-fem; backward Euler in time; the
symmetric indefinite system is factorised once per time-step size (sparse LU) and back-substituted.
Time integration is backward Euler or (default) its second-order sibling, variable-step BDF2.

Small strain, plane strain or axisymmetric (`Scene.geometry`), linear elastic skeleton,
incompressible grains, compressible water:

    div(sigma' - p I) = 0,             sigma' = D : eps(u)      (tension positive, p compression)
    div(du/dt) + (n / Kf) dp/dt - div((k / gamma_w) grad p) = 0

Weak form with K = int eps(v):D:eps(u), C = int p div v, S = int (n/Kf) q p,
H = int (k/gamma_w) grad q . grad p, and backward Euler:

    [ K      -C         ] [u]^{n+1}   [ F^{n+1}              ]
    [ -C^T   -(S + dt H)] [p]       = [ -C^T u^n - S p^n      ]

Axisymmetric scenes (x the radius r): every form is weighted by r (per radian) and the strain holds
the hoop component u_r / r: K = int r [lambda tr(eps) tr(eps') + 2 mu eps : eps'] with the hoop
entry in eps, C = int p (r div v + v_r), S and H and the loads' and gauges' forms times r (a gauge
the mean over its annulus).

Boundary conditions follow the scene: a body edge on a grid wall takes that wall's mechanical kind
(fixed, roller, free) and drainage; every other edge is a free, drained surface (p = 0).
Surface loads act on the top edge.  Outputs mirror `jmpm.simulate`: settlement of each gauge
[m, positive downward], pore pressure at each sensor [kPa], optional nodal fields.
"""

from __future__ import annotations

import dataclasses
import time
from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from skfem import (
    Basis,
    BilinearForm,
    ElementQuad1,
    ElementQuad2,
    ElementVector,
    FacetBasis,
    LinearForm,
    MeshQuad,
    asm,
)
from skfem.helpers import ddot, div, dot, grad, sym_grad, trace
from skfem.models.elasticity import lame_parameters, linear_elasticity

from jmpm.discretisation import Params
from jmpm.kernels.grid import WALLS
from jmpm.laws.linear_elastic import Material
from jmpm.laws.registry import law_name
from jmpm.problem.scene import ConfigError, Rectangle, Scene

# the material parameters the Biot FEM reads (rho is not: no self-weight)
USED_PARAMETERS = ("E", "nu", "k", "porosity", "Kf", "rho_w")


@dataclasses.dataclass
class FEMResult:
    """Output of `jmpm.fem.simulate`, with the same names as `jmpm.Result`.

    times: (n_frames,) [s], the first at t = 0; settlements: (n_frames, n_gauges) [m, down positive];
    pore_pressure: (n_frames, n_sensors) [kPa]; fields: per-frame nodal fields when
    `scene.output.save_fields` ("u": (n_frames, n_u_nodes, 2) [m] at the Q2 nodes "x_u", "p":
    (n_frames, n_p_nodes) [kPa] at the mesh vertices "x_p"); wall_time [s]; mesh and time-step info;
    parameters: the material parameters the FEM used, by flat name (what its run file lists).
    """

    times: np.ndarray
    settlements: np.ndarray
    pore_pressure: np.ndarray
    fields: dict
    scene: Scene
    wall_time: float
    info: dict
    parameters: dict = dataclasses.field(default_factory=dict)

    @property
    def settlement(self) -> np.ndarray:
        """(n_frames,) settlement of the scene's first gauge [m, positive downward]."""
        return self.settlements[:, 0]


def check_scene(scene: Scene) -> None:
    """Refuse (ConfigError, with the reason) a scene with a part the FEM does not model: it solves
    the excess response of one rectangular, linear elastic, saturated body to surface loads, with
    the walls' supports and drainage; no self-weight, footings or other boundary contributions."""
    name = f"scene {scene.name!r}"
    if not scene.water:
        raise ConfigError(f"the FEM reference solves the saturated (u-p) problem; {name} is dry (water = false)")
    if scene.stages:
        raise ConfigError(f"the FEM reference does not model staged construction; {name} has {len(scene.stages)} "
                          "[[stages]]")
    if len(scene.bodies) != 1 or not isinstance(scene.bodies[0], Rectangle):
        raise ConfigError(f"the FEM reference supports scenes with a single rectangular body; {name} has "
                          f"{len(scene.bodies)} bodies ({', '.join(type(b).__name__ for b in scene.bodies)})")
    for where, mat in (("material", scene.material), ("bodies[0].material", scene.bodies[0].material)):
        if mat is not None and type(mat) is not Material:
            law = law_name(mat) or type(mat).__name__
            raise ConfigError(f"the FEM reference models a linear elastic skeleton only; {name} has {where} of "
                              f"model = {law!r} (model = \"linear_elastic\" gives the elastic reference)")
    if scene.bodies[0].material is not None and scene.bodies[0].material != scene.material:
        raise ConfigError(f"the FEM reference takes the scene's [material]; {name}'s body has a material of its own: "
                          "move it to [material]")
    if scene.footings:
        raise ConfigError(f"the FEM reference does not model rigid footings; {name} has {len(scene.footings)} "
                          "(use a surface load [[loads]] of the footing's pressure instead)")
    if scene.boundary:
        raise ConfigError(f"the FEM reference does not model boundary contributions; {name} has "
                          f"{', '.join(repr(getattr(c, 'name', type(c).__name__)) for c in scene.boundary)}")
    if scene.gravity or scene.water_table is not None:
        raise ConfigError(f"the FEM reference does not model self-weight; {name} has gravity = {scene.gravity}"
                          + ("" if scene.water_table is None else f", water_table = {scene.water_table:g}")
                          + ": set gravity = false and compare the response to the loads")
    if not scene.loads:
        raise ConfigError(f"the FEM reference is driven by surface loads; {name} has no [[loads]]")


def _body(scene: Scene) -> Rectangle:
    check_scene(scene)
    return scene.bodies[0]


def _material(params, scene):
    vals = {n: float(v) for n, v in (params if params is not None else Params()).filled(scene.material).items()}
    type(scene.material).check_values(vals, "params.")  # the rules of the material's law
    return vals


def _time_steps(scene: Scene, dt_max: float, dt_first: float, growth: float) -> np.ndarray:
    """Step end times: uniform dt_max, graded from dt_first after every jump of the load."""
    tab = [ld.q.table() for ld in scene.loads]
    jumps = [0.0] if any(abs(t.values[0]) > 0 for t in tab) else []
    frames = scene.frame_times[1:]
    t_end = frames[-1]
    out, t, dt = [], 0.0, (dt_first if jumps else dt_max)
    k = 0
    while t < t_end - 1e-9:
        nxt = min(t + dt, frames[k])
        out.append(nxt)
        t = nxt
        if abs(t - frames[k]) < 1e-9:
            k += 1
        dt = min(dt * growth, dt_max)
    return np.asarray(out)


def simulate(params, scene: Scene, *, refine: int = 1, dt: float | None = None, dt_first: float = 1e-3,
             growth: float = 1.2, scheme: str = "bdf2") -> FEMResult:
    """Run the FEM reference for a rectangular scene.

    Args:
        params: `jmpm.Params` (None fields take the scene's material) or None.
        scene: the scene; its grid cell size sets the element size (divided by `refine`).
        refine: elements per grid cell along each axis.
        dt: largest time step [s] (default: output_interval / 20); the step after a load jump
            starts at `dt_first` [s] and grows by `growth` per step.
        scheme: "euler" (backward Euler, first order) or "bdf2" (variable-step BDF2, second
            order, Euler on the first step; the default: Euler needs ~20x smaller steps for the
            same settlement accuracy at early times).

    Returns:
        `FEMResult` with the same outputs as `jmpm.simulate`.
    """
    t_start = time.perf_counter()
    if isinstance(refine, bool) or not isinstance(refine, (int, np.integer)) or refine < 1:
        raise ConfigError(f"refine must be a whole number of elements per cell >= 1, got {refine!r}")
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt (the largest FEM time step) must be > 0 s, got {dt!r}")
    body = _body(scene)
    mat = _material(params, scene)
    mesh, xs, ny, on_wall = _mesh(scene, body, refine)
    eu, ep = ElementVector(ElementQuad2()), ElementQuad1()
    bu, bp = Basis(mesh, eu, intorder=4), Basis(mesh, ep, intorder=4)
    ops = _operators(scene, mat, mesh, eu, bu, bp)
    free = _free_dofs(scene, on_wall, bu, bp)
    if scheme not in ("euler", "bdf2"):
        raise ConfigError(f"scheme must be 'euler' or 'bdf2', got {scheme!r}")
    steps = _time_steps(scene, dt or scene.output_interval / 20, dt_first, growth)
    gauge_ops = [_gauge_operator(mesh, eu, bu, g, scene.axisymmetric) for g in scene.gauges]
    P_sensor = bp.probes(scene.sensor_positions.T) if scene.sensors else sp.csr_matrix((0, bp.N))
    out_s, out_p, out_u, out_pf = _march(scene, ops, free, steps, scheme, gauge_ops, P_sensor, bu.N, bp.N)
    fields = {}
    if scene.output.save_fields:
        U = np.asarray(out_u)
        fields = dict(
            x_u=bu.doflocs[:, bu.nodal_dofs[0]].T,
            u=np.stack([U[:, bu.nodal_dofs[0]], U[:, bu.nodal_dofs[1]]], axis=2),
            x_p=bp.doflocs.T,
            p=np.asarray(out_pf),
        )
    times = scene.frame_times
    return FEMResult(
        times=times,
        settlements=np.asarray(out_s).reshape(len(times), len(scene.gauges)),
        pore_pressure=np.asarray(out_p).reshape(len(times), len(scene.sensors)),
        fields=fields,
        scene=scene,
        wall_time=time.perf_counter() - t_start,
        info=dict(elements=(len(xs) - 1, int(ny)), n_u=int(bu.N), n_p=int(bp.N), n_steps=len(steps), refine=int(refine),
                  dt_max=float(np.max(np.diff(np.concatenate([[0.0], steps])))), scheme=scheme),
        parameters={k: mat[k] for k in USED_PARAMETERS},
    )


def _mesh(scene: Scene, body: Rectangle, refine: int):
    """The body's tensor mesh of quadrilaterals (element edges at load and gauge ends), the element
    node abscissae, the number of element rows, and which of the grid's walls the body touches."""
    h = scene.grid.cell_size / refine
    nx = int(round((body.x1 - body.x0) / h))
    ny = int(round((body.y1 - body.y0) / h))
    xs = np.linspace(body.x0, body.x1, nx + 1)
    ys = np.linspace(body.y0, body.y1, ny + 1)
    # keep load and gauge ends on element edges where they fall inside the body
    extra = sorted({v for ld in scene.loads for v in (ld.x0, ld.x1)} | {v for g in scene.gauges for v in (g.x0, g.x1)})
    xs = np.unique(np.concatenate([xs, [v for v in extra if body.x0 < v < body.x1]]))
    gx0, gy0, gx1, gy1 = scene.grid.extent
    tol = 1e-9 * max(1.0, gx1 - gx0, gy1 - gy0)
    on_wall = {
        "left": abs(body.x0 - gx0) < tol,
        "right": abs(body.x1 - gx1) < tol,
        "bottom": abs(body.y0 - gy0) < tol,
        "top": abs(body.y1 - gy1) < tol,
    }
    mesh = MeshQuad.init_tensor(xs, ys).with_boundaries(
        {
            "left": lambda x: np.isclose(x[0], body.x0),
            "right": lambda x: np.isclose(x[0], body.x1),
            "bottom": lambda x: np.isclose(x[1], body.y0),
            "top": lambda x: np.isclose(x[1], body.y1),
        }
    )
    return mesh, xs, ny, on_wall


def _operators(scene: Scene, mat: dict, mesh, eu, bu, bp) -> SimpleNamespace:
    """The u-p system's matrices: stiffness K (n_u, n_u) [kN/m], coupling C (n_u, n_p) (div v
    against p), flow H (n_p, n_p) (k / gamma_w grad p . grad q), storage S (n_p, n_p) (n / K_f), and
    the nodal force vector of each surface load per unit of its pressure [kN/m per kPa]."""
    lam, mu = lame_parameters(mat["E"], mat["nu"])
    kw = mat["k"] / (mat["rho_w"] * scene.g)
    storage = mat["porosity"] / mat["Kf"]
    axi = scene.axisymmetric

    def weight(w):  # per radian in axisymmetry: the radius; 1 per metre in plane strain
        return w.x[0] if axi else 1.0

    @BilinearForm
    def coupling(p, v, w):
        return p * (w.x[0] * div(v) + v[0]) if axi else p * div(v)

    @BilinearForm
    def flow(p, q, w):
        return weight(w) * kw * dot(grad(p), grad(q))

    @BilinearForm
    def store(p, q, w):
        return weight(w) * storage * p * q

    fb = FacetBasis(mesh, eu, facets=mesh.boundaries["top"], intorder=4)
    unit_loads = []
    for ld in scene.loads:
        @LinearForm
        def traction(v, w, a=ld.x0, b=ld.x1):
            inside = (w.x[0] >= a - 1e-12) & (w.x[0] <= b + 1e-12)
            return -weight(w) * inside.astype(float) * v[1]  # pressure q pushes down on the top edge

        unit_loads.append(asm(traction, fb))
    K = asm(_axisymmetric_elasticity(lam, mu) if axi else linear_elasticity(lam, mu), bu)
    return SimpleNamespace(K=K, C=asm(coupling, bp, bu), H=asm(flow, bp), S=asm(store, bp), unit_loads=unit_loads)


def _axisymmetric_elasticity(lam: float, mu: float):
    """The per-radian stiffness form int r [lambda tr(eps_u) tr(eps_v) + 2 mu eps_u : eps_v] of
    linear elasticity [kPa], eps holding the hoop strain u_r / r (the radius r = x)."""

    @BilinearForm
    def stiffness(u, v, w):
        r = w.x[0]
        eu, ev = sym_grad(u), sym_grad(v)
        hu, hv = u[0] / r, v[0] / r
        return r * (lam * (trace(eu) + hu) * (trace(ev) + hv) + 2 * mu * (ddot(eu, ev) + hu * hv))

    return stiffness


def _free_dofs(scene: Scene, on_wall: dict, bu, bp) -> np.ndarray:
    """Indices of the unknowns [u, p] not held by a wall (displacement) or a drained face (p = 0);
    a face of the body off the grid's walls is free and drained."""
    fixed_u = []
    for side in WALLS:
        kind = getattr(scene.walls, side) if on_wall[side] else "free"
        dofs = bu.get_dofs(side)
        if kind == "fixed":
            fixed_u.append(dofs.all())
        elif kind == "roller":
            fixed_u.append(dofs.all("u^1" if side in ("left", "right") else "u^2"))
    fixed_p = []
    for side in WALLS:
        drained = getattr(scene.drainage, side) if on_wall[side] else True
        if drained:
            fixed_p.append(bp.get_dofs(side).all())
    fixed_u = np.unique(np.concatenate(fixed_u)) if fixed_u else np.zeros(0, int)
    fixed_p = np.unique(np.concatenate(fixed_p)) if fixed_p else np.zeros(0, int)
    fixed = np.concatenate([fixed_u, bu.N + fixed_p])
    return np.setdiff1d(np.arange(bu.N + bp.N), fixed)


def _march(scene: Scene, ops, free, steps, scheme, gauge_ops, P_sensor, n_u: int, n_p: int):
    """Step the u-p system through the step end times `steps`: per step
    [K, -C; -C^T, -(S + dt_eff H)] [u; p]^{n+1} = [F^{n+1}; C^T u_hist + S p_hist] with the BDF2 (or
    Euler) history terms; the factors are kept while dt_eff does not change.  Returns the gauge
    settlements, sensor pressures and (with scene.output.save_fields) the u and p fields at each frame,
    the frame at t = 0 first."""
    frames = scene.frame_times[1:]
    u = np.zeros(n_u)
    p = np.zeros(n_p)
    u_old, p_old = u, p  # the step before (BDF2)
    t_prev, dt_prev = 0.0, None
    lu, lu_key = None, None
    # the frame at t = 0: at rest, no load yet (as jmpm.simulate)
    out_s, out_p = [[0.0 for _ in gauge_ops]], [P_sensor @ p]
    out_u, out_pf = [u.copy()], [p.copy()]
    tables = [ld.q for ld in scene.loads]
    k_frame = 0
    for t in steps:
        dt_n = t - t_prev
        # d/dt y ~ (a0 y^{n+1} + a1 y^n + a2 y^{n-1}) / dt  (variable-step BDF2; Euler on a first step)
        if scheme == "bdf2" and dt_prev is not None:
            w = dt_n / dt_prev
            a0, a1, a2 = (1 + 2 * w) / (1 + w), -(1 + w), w**2 / (1 + w)
        else:
            a0, a1, a2 = 1.0, -1.0, 0.0
        dt_eff = dt_n / a0
        key = round(dt_eff, 12)
        if lu is None or key != lu_key:
            A = sp.bmat([[ops.K, -ops.C], [-ops.C.T, -(ops.S + dt_eff * ops.H)]], format="csr")
            # symmetric quasi-definite: a symmetric ordering without pivoting keeps the fill low
            lu = spla.splu(A[free][:, free].tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
            lu_key = key
        F = np.zeros(n_u)
        for q, f in zip(tables, ops.unit_loads):
            F += float(q(t)) * f
        hist_u = (a1 * u + a2 * u_old) / a0
        hist_p = (a1 * p + a2 * p_old) / a0
        rhs = np.concatenate([F, ops.C.T @ hist_u + ops.S @ hist_p])
        x = np.zeros(n_u + n_p)
        x[free] = lu.solve(rhs[free])
        u_old, p_old = u, p
        u, p = x[:n_u], x[n_u:]
        t_prev, dt_prev = t, dt_n
        if k_frame < len(frames) and abs(t - frames[k_frame]) < 1e-9:
            out_s.append([-(op @ u) for op in gauge_ops])
            out_p.append(P_sensor @ p)
            if scene.output.save_fields:
                out_u.append(u.copy())
                out_pf.append(p.copy())
            k_frame += 1
    return out_s, out_p, out_u, out_pf


def _gauge_operator(mesh, eu, bu, gauge, axisymmetric: bool = False):
    """Row vector g with g @ u = mean vertical displacement of the top over the gauge [m] (in
    axisymmetry the mean over its annulus)."""
    if gauge.x1 - gauge.x0 <= 1e-12:
        y_top = mesh.p[1].max()
        P = bu.probes(np.array([[gauge.x0], [y_top]]))
        return np.asarray(sp.csr_matrix(P)[1].todense()).ravel()
    fb = FacetBasis(mesh, eu, facets=mesh.boundaries["top"], intorder=4)
    axi = axisymmetric
    length = (gauge.x1**2 - gauge.x0**2) / 2 if axi else gauge.x1 - gauge.x0  # its annulus per radian

    @LinearForm
    def mean_uy(v, w):
        inside = (w.x[0] >= gauge.x0 - 1e-12) & (w.x[0] <= gauge.x1 + 1e-12)
        return (w.x[0] if axi else 1.0) * inside.astype(float) * v[1] / length

    return asm(mean_uy, fb)
