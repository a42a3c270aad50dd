"""A slope's factor of safety by strength reduction on the elasto-plastic FEM (`jmpm.fem.plastic`).

The slope is a body on a fixed base y = 0 whose top surface is the polyline `ground` through the
points (x_i, y_i) [m], with rollers on its vertical sides x = x_0 and x = x_n: the mesh is a
tensor grid of P2 triangles (`jmpm.fem.footing.tensor_mesh`) with a column edge at every kink of
the ground, each column scaled to the ground's height there.  The soil first takes its own weight
(load control) with its full strength; then the strength is divided by a factor F raised step by
step from 1 (c / F, tan(phi) / F, the dilation angle not above the reduced friction angle: the
strength reduction of Griffiths & Lane 1999, Geotechnique 49(3)), each step solved by Newton from
the state before.  The factor of safety is where no equilibrium is found any more: the step on F
is halved at each failure until it is below `rtol` F.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from skfem import MeshTri

from jmpm.fem.footing import tensor_mesh
from jmpm.fem.plastic import Model, MohrCoulombSoil, gravity_load, initial_state, newton


def slope_mesh(ground, refinement=1, cell=0.5) -> MeshTri:
    """The slope's mesh: `ground` is ((x_0, y_0), ..., (x_n, y_n)) [m] with x increasing and
    y > 0; column edges at every x_i, about `cell` / `refinement` [m] apart, and as many element
    rows as the highest column needs at that spacing."""
    gx, gy = np.asarray(ground, float).T
    if np.any(np.diff(gx) <= 0) or np.any(gy <= 0):
        raise ValueError("the ground needs increasing x and heights y > 0")
    h = cell / refinement
    x = np.unique(np.concatenate([np.linspace(a, b, max(1, round((b - a) / h)) + 1) for a, b in zip(gx, gx[1:])]))
    y = np.linspace(0.0, 1.0, max(1, round(gy.max() / h)) + 1)
    return tensor_mesh(x, y, height=lambda xs: np.interp(xs, gx, gy))


@dataclasses.dataclass
class SlopeResult:
    """factor_of_safety: the largest strength-reduction factor with an equilibrium found (the slope
    fails between it and factor_failed); factors: every factor that converged, in order; n_dofs;
    the displacement u (ndof,) [m] and plastic strain (nel, nq, 4) of the last converged state."""

    factor_of_safety: float
    factor_failed: float
    factors: list
    n_dofs: int
    u: np.ndarray
    plastic_strain: np.ndarray


def slope_factor_of_safety(soil: MohrCoulombSoil, ground, refinement=1, cell=0.5, dF=0.1, rtol=2e-3,
                           bbar=True) -> SlopeResult:
    """The factor of safety of the slope under `ground` (see `slope_mesh`) in `soil` (unit_weight >
    0) by strength reduction: F from 1 in steps of `dF`, each halved where Newton finds no
    equilibrium, until the step is below rtol * F.  Returns a `SlopeResult`."""
    if soil.unit_weight <= 0:
        raise ValueError("a slope's factor of safety needs a soil with weight (unit_weight > 0)")
    mesh = slope_mesh(ground, refinement, cell)
    model = Model(mesh, bbar)
    x, y = model.x[:, 0], model.x[:, 1]
    tol = 1e-9 * float(np.ptp(x))
    fixed = np.zeros(model.ndof, bool)
    fixed[0::2] = (x < x.min() + tol) | (x > x.max() - tol) | (y < tol)
    fixed[1::2] = y < tol
    f = model.weight(soil.unit_weight)
    state = gravity_load(model, soil, initial_state(model, soil), fixed, f)
    if state is None:
        raise RuntimeError("the slope does not carry its own weight with its full strength (F < 1)")
    F, step, factors = 1.0, dF, [1.0]
    while step > rtol * F:
        new, _ = newton(model, soil.reduced(F + step), state, fixed, state.u, f)
        if new is None:
            step *= 0.5
            continue
        state, F = new, F + step
        factors.append(F)
    return SlopeResult(F, F + step, factors, model.ndof, state.u, state.eps_p)
