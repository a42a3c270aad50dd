"""A rigid strip or circular footing on an elastic-perfectly plastic layer: the FEM's collapse-load
reference.

Half model of a layer 0 <= x <= extent, -depth <= y <= 0 [m] (the surface at y = 0, the footing's
centre line the axis x = 0) on the graded P2 meshes of `footing_mesh`, with the soil and solver of
`jmpm.fem.plastic`: in plane strain a strip footing of half-width b, in axisymmetry (x the radius)
a circular footing of radius a, the same meshes with every form per radian.  The footing is
rigid: every node under it (0 <= x <= half_width at the surface) moves down by the same prescribed
settlement (displacement control), free to slide (smooth) or held horizontally (rough).  The axis
and the far side are rollers, the base is fixed.
Its pressure q [kPa] is the reaction of those nodes (the internal forces of the consistent
assembly, so that the nodal reactions integrate the traction exactly) divided by the loaded area:
half_width [m2 per m] in plane strain, the disc's a^2 / 2 [m2/rad] in axisymmetry (the reaction
then per radian [kN/rad], the whole footing's force 2 pi times it).
Signs: settlement positive downward, pressure positive in compression.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from skfem import Basis, ElementTriP2, MeshTri

from jmpm.fem.plastic import Model, MohrCoulombSoil, gravity_load, initial_state, newton
from jmpm.fem.updated import InvertedElement, UpdatedLagrangian


def graded(length: float, n: int, grading: float) -> np.ndarray:
    """(n + 1,) coordinates [m] from 0 to `length`, finest at 0: the fixed smooth map
    x(t) = length (e^{g t} - 1) / (e^g - 1) sampled at t = j / n (g = `grading`; 0: uniform), so
    that doubling n halves every element of the same mesh family."""
    t = np.linspace(0.0, 1.0, n + 1)
    return length * t if grading == 0 else length * np.expm1(grading * t) / math.expm1(grading)


def tensor_mesh(x, y, height=None) -> MeshTri:
    """Triangles on the tensor grid x (nx + 1,) by y (ny + 1,) [m], four per cell about its centre
    (the crossed pattern, free of a preferred diagonal).  height: optional callable of x scaling y
    column by column (y * height(x), the grid's y taken from 0 to 1)."""
    X, Y = np.meshgrid(x, y, indexing="ij")
    Xc, Yc = np.meshgrid(0.5 * (x[1:] + x[:-1]), 0.5 * (y[1:] + y[:-1]), indexing="ij")
    nx, ny = len(x) - 1, len(y) - 1
    p = np.concatenate([np.stack([X.ravel(), Y.ravel()]), np.stack([Xc.ravel(), Yc.ravel()])], 1)
    v = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    c = (nx + 1) * (ny + 1) + np.arange(nx * ny).reshape(nx, ny)
    a, b, d, e = v[:-1, :-1], v[1:, :-1], v[1:, 1:], v[:-1, 1:]  # counter-clockwise corners
    t = np.concatenate([np.stack([a, b, c]), np.stack([b, d, c]), np.stack([d, e, c]), np.stack([e, a, c])], 1)
    if height is not None:
        p[1] = p[1] * height(p[0])
    return MeshTri(p, t.reshape(3, -1))


def footing_mesh(half_width=1.0, refinement=1, extent=10.0, depth=6.0) -> MeshTri:
    """The graded mesh of the half model: x from 0 (the axis) to `extent` [m], y from -`depth`
    [m] to 0 (the surface).  Elements are finest at the footing's edge (x = half_width, y = 0) and
    grow geometrically away from it; `refinement` k multiplies every count of intervals (4k under
    the footing, 12k beyond it, 10k in depth), so that the meshes of k = 1, 2, 4, ... form one
    family with every element halved at each doubling."""
    b, k = half_width, refinement
    if not (0 < b < extent and depth > 0):
        raise ValueError(f"a footing mesh needs 0 < half_width < extent and depth > 0, got {b}, {extent}, {depth}")
    x = np.concatenate([b - graded(b, 4 * k, 2.0)[::-1], b + graded(extent - b, 12 * k, 4.1)[1:]])
    y = -graded(depth, 10 * k, 3.5)[::-1]
    return tensor_mesh(x, y)


class FootingProblem:
    """The rigid footing on `mesh` (surface at its top y = 0, axis at x = 0) in `soil`, at rest
    under the soil's own weight (if any) with the footing's nodes free; then pushed by `push_to`.
    axisymmetric: a circular footing of radius `half_width` (x the radius, forms per radian).
    updated: None (small strain), or "curved" or "straight": the updated-Lagrangian path of
    `jmpm.fem.updated.UpdatedLagrangian` with that geometry (weightless soil only), the footing's
    nodes those under it at the start.

    Attributes: settlement [m], pressure [kPa] and force (the pressure times `area`: [kN/m] of the
    half model in plane strain, [kN/rad] in axisymmetry) of the last converged state (all from
    the push's start), area the loaded area [m2 per m; m2/rad], u the nodal displacement (ndof,)
    [m] (2 * node + component), model, tol Newton's relative tolerance (default 1e-9).
    """

    def __init__(self, soil: MohrCoulombSoil, mesh: MeshTri, half_width: float, rough: bool = False,
                 bbar: bool = True, x_fixed_far: bool = True, axisymmetric: bool = False, updated: str | None = None):
        self.soil, self.half_width, self.axisymmetric = soil, half_width, axisymmetric
        if updated and soil.unit_weight > 0:
            raise ValueError("the updated-Lagrangian footing models a weightless soil only (unit_weight = 0)")
        self.updated = UpdatedLagrangian(soil, mesh, bbar, axisymmetric, updated) if updated else None
        self.area = 0.5 * half_width**2 if axisymmetric else half_width
        self.model = model = Model(mesh, bbar, axisymmetric)
        x, y = model.x[:, 0], model.x[:, 1]
        tol = 1e-9 * max(1.0, float(np.ptp(x)))
        self.top = np.abs(y - y.max()) < tol
        under = self.top & (x <= half_width + tol)
        fixed = np.zeros(model.ndof, bool)
        fixed[0::2] = (x < tol) | ((x > x.max() - tol) & x_fixed_far) | (y < y.min() + tol) | (under & rough)
        fixed[1::2] = y < y.min() + tol
        self.f_ext = model.weight(soil.unit_weight)
        state = initial_state(model, soil)
        if soil.unit_weight > 0:
            state = gravity_load(model, soil, state, fixed, self.f_ext)
            if state is None:
                raise RuntimeError("the layer does not carry its own weight")
        self.push = fixed.copy()
        self.push[1::2] |= under
        self.ydofs = 2 * np.flatnonzero(under) + 1
        self.state, self.u0 = state, state.u.copy()
        self.q0 = self._reaction()
        self.settlement, self.pressure, self.iterations = 0.0, 0.0, 0
        self.tol = 1e-9  # Newton's tolerance, relative to the forces (`plastic.newton`)
        # the elastic settlement scale [m] (infinite for an elastic soil: no steps needed)
        self.s_ref = soil.cohesion * (2 + math.pi) * half_width / soil.E

    @property
    def u(self) -> np.ndarray:
        return self.updated.u if self.updated else self.state.u - self.u0

    def _reaction(self) -> float:
        f_int = self.updated.reaction if self.updated else self.model.internal(self.state.stress)
        return float(-f_int[self.ydofs].sum() / self.area)

    def try_step(self, settlement: float) -> bool:
        """One Newton solve from the last converged state to the footing at `settlement` [m];
        True (and the state advanced) where it converges; `iterations` holds Newton's count.
        Updated-Lagrangian: one increment of `UpdatedLagrangian.step` (the footing's nodes move
        down by the settlement's increment, the mesh with them); the reaction is that of the
        configuration the increment was solved on."""
        if self.updated:
            du = np.zeros(self.model.ndof)
            du[self.ydofs] = self.settlement - settlement
            ok = self.updated.step(self.push, du, np.zeros(self.model.ndof), tol=self.tol)
            self.iterations = self.updated.iterations
            if ok:
                self.settlement, self.pressure = settlement, self._reaction() - self.q0
            return ok
        target = np.where(self.push, self.state.u, 0.0)
        target[self.ydofs] = self.u0[self.ydofs] - settlement
        new, self.iterations = newton(self.model, self.soil, self.state, self.push, target, self.f_ext, tol=self.tol)
        if new is None:
            return False
        self.state, self.settlement = new, settlement
        self.pressure = self._reaction() - self.q0
        return True

    @property
    def force(self) -> float:
        """The footing's force from the push's start [kN/m of the half model; kN/rad in axisymmetry]."""
        return self.pressure * self.area

    def push_to(self, settlement: float, ds_max: float, ds_min: float) -> None:
        """Move the footing to `settlement` [m] (down or back up) in increments of at most ds_max
        [m], each halved where Newton does not converge (RuntimeError below ds_min)."""
        ds = ds_max
        while abs(settlement - self.settlement) > 1e-12 * max(abs(settlement), min(self.s_ref, 1.0)):
            step = math.copysign(min(ds, abs(settlement - self.settlement)), settlement - self.settlement)
            if not self.try_step(self.settlement + step):
                ds = 0.5 * min(ds, abs(step))
                if ds < ds_min:
                    raise RuntimeError(f"Newton does not converge past a settlement of {self.settlement:.4g} m")
            else:
                ds = min(2 * ds, ds_max)

    def surface_settlement(self, x0: float, x1: float) -> float:
        """Mean settlement [m, down positive] of the surface over x0 <= x <= x1 (the value at x0
        where x1 = x0), integrated exactly on the P2 trace (Gauss-Legendre per surface edge); in
        axisymmetry the mean over the annulus (weighted by the radius)."""
        model = self.model
        basis = Basis(model.mesh, ElementTriP2())
        if x1 - x0 <= 1e-12:
            pts = np.array([[x0], [model.x[self.top, 1].max()]])
            return float(-(basis.probes(pts) @ self.u[1::2])[0])
        xv = np.unique(np.concatenate([[x0, x1], model.mesh.p[0][np.abs(model.mesh.p[1] - model.x[:, 1].max()) < 1e-9]]))
        xv = xv[(xv >= x0) & (xv <= x1)]
        g, w = np.polynomial.legendre.leggauss(3)
        xm, hw = 0.5 * (xv[1:] + xv[:-1]), 0.5 * np.diff(xv)
        xs = (xm[:, None] + hw[:, None] * g).ravel()
        ws = (hw[:, None] * w).ravel()
        length = x1 - x0
        if self.axisymmetric:  # per radian: the annulus r dr
            ws, length = ws * xs, 0.5 * (x1**2 - x0**2)
        pts = np.stack([xs, np.full_like(xs, model.x[self.top, 1].max())])
        return float(-(ws @ (basis.probes(pts) @ self.u[1::2])) / length)


@dataclasses.dataclass
class FootingResult:
    """A rigid strip or circular footing's load-settlement curve.

    settlement: (n,) [m, down positive], from 0; pressure: (n,) mean footing pressure q [kPa];
    collapse_pressure: the collapse load q_c [kPa] read by the plateau rule of `strip_footing`;
    plateau: whether the rule was met (False: q_c is the last converged point); n_dofs; mesh.
    """

    settlement: np.ndarray
    pressure: np.ndarray
    collapse_pressure: float
    plateau: bool
    n_dofs: int
    mesh: MeshTri


def strip_footing(soil: MohrCoulombSoil, half_width=1.0, rough=False, refinement=1, extent=10.0, depth=6.0,
                  plateau=1e-3, max_settlement=None, bbar=True, updated=None,
                  max_increment=None) -> FootingResult:
    """Push a rigid strip footing of half-width `half_width` [m] into a layer of `soil` (half model
    on `footing_mesh(half_width, refinement, extent * half_width, depth * half_width)`; extent
    and depth in half-widths) until it collapses.  A weighty soil first takes its own weight.

    The settlement increment starts at 1/20 of the elastic settlement scale s_ref = q_ref b / E
    (q_ref = c (2 + pi)) and grows by 1.25 per step up to 2 s_ref while Newton needs at most 12
    iterations, is kept up to 24 and halved beyond (and halved where Newton does not converge).
    Collapse rule, independent of the soil's stiffness: q_c is the pressure at the first step whose
    secant stiffness dq/ds falls below `plateau` times that of the first (elastic) step; the curve
    of a perfectly plastic small-strain model is then flat to that fraction.  The push stops there
    or at `max_settlement` [m] (default 200 s_ref).  Returns a `FootingResult`.

    updated: None (small strain), or large deformation on a mesh of that geometry, "curved" or
    "straight" (`jmpm.fem.updated`, weightless soil only): the mesh follows the soil, the curve
    is followed to `max_settlement` without the collapse rule (its pressure may keep rising with
    the geometry), and the push stops early where an element would turn inside out (plateau
    False, the curve up to there).  max_increment: the largest settlement increment
    [m] (default 2 s_ref; with `updated` an accuracy setting: the error is of first order in it).
    """
    return _push_to_collapse(soil, half_width, rough, refinement, extent, depth, plateau, max_settlement, bbar,
                             axisymmetric=False, updated=updated, max_increment=max_increment)


def circular_footing(soil: MohrCoulombSoil, radius=1.0, rough=False, refinement=1, extent=10.0, depth=6.0,
                     plateau=1e-3, max_settlement=None, bbar=True, updated=None,
                  max_increment=None) -> FootingResult:
    """Push a rigid circular footing of radius `radius` [m] into a layer of `soil` until it
    collapses: the axisymmetric twin of `strip_footing` (the same meshes, x the radius, extent and
    depth in radii, the same increments and collapse rule).  The pressure is the footing's force
    over its area, the reaction per radian [kN/rad] over a^2 / 2 [m2/rad].  On weightless Tresca
    soil q_c / s_u tends to Eason and Shield's (1960) 5.69 (smooth) and 6.05 (rough)."""
    return _push_to_collapse(soil, radius, rough, refinement, extent, depth, plateau, max_settlement, bbar,
                             axisymmetric=True, updated=updated, max_increment=max_increment)


def _push_to_collapse(soil, half_width, rough, refinement, extent, depth, plateau, max_settlement, bbar,
                      axisymmetric, updated=None, max_increment=None):
    mesh = footing_mesh(half_width, refinement, extent * half_width, depth * half_width)
    fp = FootingProblem(soil, mesh, half_width, rough, bbar, axisymmetric=axisymmetric, updated=updated)
    smax = 200 * fp.s_ref if max_settlement is None else max_settlement
    ds_max = 2 * fp.s_ref if max_increment is None else max_increment
    s, q, ds, k0 = [0.0], [0.0], min(fp.s_ref / 20, ds_max), None
    end = smax * (1 - 1e-12) if updated else smax  # (updated: the curve to max_settlement, its last step cut to it)
    while s[-1] < end:
        try:
            ok = fp.try_step(min(s[-1] + ds, smax) if updated else s[-1] + ds)
        except InvertedElement:  # (updated) the next increment would turn an element inside out
            break
        if not ok:
            ds *= 0.5
            if ds < 1e-6 * fp.s_ref:
                break
            continue
        s.append(fp.settlement)
        q.append(fp.pressure)
        slope = (q[-1] - q[-2]) / (s[-1] - s[-2])
        k0 = slope if k0 is None else k0
        if slope < plateau * k0 and not updated:
            return FootingResult(np.array(s), np.array(q), q[-1], True, fp.model.ndof, mesh)
        # the next increment: larger after an easy step, smaller after a hard one (near collapse the
        # plastic zone changes over a large increment, and Newton then converges only linearly)
        ds = min(1.25 * ds, ds_max) if fp.iterations <= 12 else ds * (0.5 if fp.iterations > 24 else 1.0)
    return FootingResult(np.array(s), np.array(q), q[-1], False, fp.model.ndof, mesh)
