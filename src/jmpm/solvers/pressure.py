"""Cell-centred pore pressure: the grid operators of the u-p scheme (README, "Method and signs") and the Schur pressure system.

Excess pore pressure ``p_E`` [kPa, compression positive] lives at the centres of the grid cells that
hold material ("active" cells); empty cells are outside the system (p = 0 there).  With total stress
``sigma = sigma' - p I``:

* ``G_EI = sum_{p in E} V_p grad N_I(x_p)`` [m] couples pressure and nodal motion:
  ``(G p)_I = sum_E G_EI p_E`` is the nodal force of the pressure [kN/m],
  ``(G^T v)_E = sum_I G_EI . v_I`` the volume rate of cell E [m2/s] (per unit thickness).
* ``(L p)_E = sum_faces T_f (p_nb - p_E)`` is the 5-point Darcy flux balance [m2/s], with
  ``T_f = (k / gamma_w) * face length / centroid distance``.  Between two active cells the
  distance is h; a face to an empty cell (the free surface) or to a drained wall takes p = 0 half a
  cell away (T = 2 k / gamma_w); an impermeable wall adds nothing.
* ``S_E = n V_E / Kf`` is the storage of the pore water [m2/kPa].

Continuity, backward Euler in p and Newmark in the motion (c = gamma dt - k / g):
``c G^T a + (S / dt - L) p = -G^T v* + (S / dt) p^n``, and momentum ``M a = f + G p``.
Eliminating a gives the symmetric positive definite (for c > 0) system
``A p = [c G^T M^-1 G + S / dt - L] p = -G^T v* + (S / dt) p^n - c G^T M^-1 f``,
solved with preconditioned CG (`pcg`, on the assembled 9-point stencil of `jmpm.solvers.multigrid`) for the
change ``p - p^n`` (so the tolerance is relative to what a step changes, not to the whole
right-hand side), preconditioned by a multigrid W-cycle (default) or Jacobi.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.ad_checkpoint import checkpoint_name

from jmpm.kernels.fusion import parts, small_sum
from jmpm.kernels.grid import LOCAL_NODES, WALLS, GridSpec, cell_of, neighbour
from jmpm.kernels.pytree import pytree
from jmpm.problem.options import AUTO_MULTIGRID_CELLS, Multigrid
from jmpm.solvers import multigrid


def cell_sum(spec: GridSpec, cell_p: jnp.ndarray, w_p: jnp.ndarray) -> jnp.ndarray:
    """Sum a per-particle quantity over the particles of each cell: (n_p, ...) -> (n_cells, ...)."""
    return jax.ops.segment_sum(w_p, cell_p, num_segments=spec.n_cells)


def gradient_operator(spec: GridSpec, cell_p, vol_p, dN_p) -> jnp.ndarray:
    """G_EI for the four nodes of each cell: (n_cells, 4, 2) [m]."""
    return cell_sum(spec, cell_p, vol_p[:, None, None] * dN_p)




def apply_G(spec: GridSpec, G_E, p_E) -> jnp.ndarray:
    """Nodal force of a cell pressure field, (G p)_I: (n_cells,) -> (n_nodes, 2) [kN/m].

    Scatter-free: on the structured grid each of a cell's four local nodes is a shifted copy of
    the (ny, nx) cell layout on the (ny + 1, nx + 1) node layout."""
    ny, nx = spec.ny, spec.nx
    w = parts((G_E * p_E[:, None, None]).reshape(ny, nx, 4, 2), 2)  # (`jmpm.kernels.fusion.parts`: reverse mode)
    out = 0.0
    for k, (dj, di) in enumerate(LOCAL_NODES):
        out = out + jnp.pad(w[k], ((dj, 1 - dj), (di, 1 - di), (0, 0)))
    return out.reshape(spec.n_nodes, 2)


def apply_GT(spec: GridSpec, G_E, v_I) -> jnp.ndarray:
    """Discrete divergence of a nodal vector field, (G^T v)_E: (n_nodes, 2) -> (n_cells,) [m2/s]."""
    ny, nx = spec.ny, spec.nx
    G_k = parts(G_E.reshape(ny, nx, 4, 2), 2)
    v = v_I.reshape(ny + 1, nx + 1, 2)
    out = 0.0
    for k, (dj, di) in enumerate(LOCAL_NODES):
        out = out + small_sum(G_k[k] * v[dj:dj + ny, di:di + nx, :], -1)
    return out.reshape(-1)


@pytree
class Faces:
    """Face transmissibilities of the active cells [m2/(kPa s)] on the (ny, nx) cell layout.

    couple: (4, ny, nx) T_f to an active neighbour, per face (left, right, bottom, top).
    sink: (ny, nx) sum of T_f to zero-pressure neighbours (free surface, drained walls).
    """

    couple: jnp.ndarray
    sink: jnp.ndarray


def cell_offsets(spec: GridSpec, centroid_E, active_E) -> jnp.ndarray:
    """Material centroid of each cell relative to its lower-left corner, in cell sizes: (n_cells, 2),
    (0.5, 0.5) for a full cell and for empty ones."""
    j, i = jnp.divmod(jnp.arange(spec.n_cells, dtype=jnp.int32), spec.nx)
    i, j = i.astype(centroid_E.dtype), j.astype(centroid_E.dtype)
    corner = jnp.stack([spec.x0 + i * spec.h, spec.y0 + j * spec.h], axis=1)
    return jnp.where(active_E[:, None], jnp.clip((centroid_E - corner) / spec.h, 0.0, 1.0), 0.5)


# limits of the flow distances [cell sizes] (a cell with a sliver of material at its surface is
# treated as if it held a tenth of a cell: its pressure is ~0 anyway, and the system stays well scaled)
MIN_SINK_DISTANCE = 0.05
COUPLING_DISTANCE = (0.25, 1.75)


def face_radii(spec: GridSpec) -> jnp.ndarray:
    """(4, ny, nx) NumPy array: the radius [m] that weights each cell's faces (`WALLS` order) in axisymmetry: a
    left or right face at its own radius x, a bottom or top face (an annulus from x_i to x_i + h)
    at the cell centre's, int r dr / h over it."""
    x_left = spec.x0 + spec.h * np.arange(spec.nx, dtype=float)
    row = np.stack([x_left, x_left + spec.h, x_left + 0.5 * spec.h, x_left + 0.5 * spec.h])
    return np.broadcast_to(row[:, None, :], (4, spec.ny, spec.nx))


def transmissibilities(spec: GridSpec, active_E, drained, k_over_gw, offset_E=None, radius=None,
                       open_walls=(False, False, False, False), sealed_E=None) -> Faces:
    """Face transmissibilities T_f = (k / gamma_w) (face length h) / (flow distance) from the active-cell mask.

    The pressure of a cell sits at the centroid of its material (`cell_offsets`; the centre when
    `offset_E` is None or the cell is full), so the distances are:
    * to an active neighbour: between the two centroids, along the face normal (h for full cells);
    * to an empty neighbour (the free, drained surface, p = 0): from the centroid to the far side of
      the material, taking the cell as filled from the opposite face (h/2 for a full cell; a cell
      a fifth full at the top of a settling column drains over h/10: the drained condition is where
      the surface is now, not at the cell face); no flow where an impermeable body fills that
      neighbour (`sealed_E`);
    * to a drained wall: from the centroid to the wall (h/2 for a full cell); at the top wall, the
      nearer of the wall and the material's far side, as to an empty neighbour: soil that heaves
      into the top row, or settles in it, drains at its own surface, so the answer does not depend
      on how many empty rows lie above the soil (at the other walls a centroid off the cell's centre
      need not mean the material left the wall);
    * to an open wall (`open_walls`: a free wall no body touched at the start, beyond which there is
      no material): as to an empty neighbour, whatever `drained` says.

    Args:
        spec: the grid.
        active_E: (n_cells,) bool, cells holding material.
        drained: 4 Python bools, drained walls (left, right, bottom, top).
        k_over_gw: k / gamma_w [m2/(kPa s)] (m/s divided by kN/m3): a scalar, or (n_cells,) for layers;
            between two cells of different k the face takes the series (harmonic) mean over the two
            centroid-to-face distances, k_f = d / (d_1 / k_1 + d_2 / k_2).
        offset_E: (n_cells, 2) material centroids in cell sizes from each cell's lower-left corner.
        radius: axisymmetry: (4, ny, nx) the radius [m] of each face (`face_radii`); every face's
            T_f is multiplied by it (per radian, [m3/(kPa s rad)]).  None: plane strain.
        open_walls: 4 Python bools, the open walls (left, right, bottom, top).
        sealed_E: (n_cells,) bool, the cells impermeable bodies fill (`Boundary.sealed_cells`), or
            None: a face from a soil cell to an empty one of them is impermeable.
    """
    act = active_E.reshape(spec.ny, spec.nx)
    actf = act.astype(jnp.result_type(k_over_gw))
    per_cell = jnp.ndim(k_over_gw) > 0
    if per_cell:
        k_over_gw = k_over_gw.reshape(spec.ny, spec.nx)
    ones = jnp.ones_like(actf)
    if offset_E is None:
        o_axis = (0.5 * ones, 0.5 * ones)
    else:
        o_axis = (offset_E[:, 0].reshape(spec.ny, spec.nx).astype(actf.dtype),
                  offset_E[:, 1].reshape(spec.ny, spec.nx).astype(actf.dtype))
    couple, sink = [], jnp.zeros_like(actf)
    open_E = ones if sealed_E is None else 1.0 - sealed_E.reshape(spec.ny, spec.nx).astype(actf.dtype)
    for face in range(4):
        o = o_axis[face // 2]
        upper = face % 2 == 1  # right or top
        # 0 across a grid wall; across an open wall the outside is an empty neighbour (the free surface)
        inside = neighbour(ones, face, 1.0 if open_walls[face] else 0.0)
        nb_active = neighbour(actf, face, 0)
        nb_o = neighbour(o, face, 0.5)
        d_couple = jnp.clip(1.0 + (nb_o - o if upper else o - nb_o), *COUPLING_DISTANCE)
        d_free = jnp.maximum(o if upper else 1.0 - o, MIN_SINK_DISTANCE)
        d_wall = jnp.maximum(1.0 - o if upper else o, MIN_SINK_DISTANCE)
        k_face = k_over_gw
        if per_cell:
            k_nb = neighbour(k_over_gw, face, 0)
            d_own, d_nb = (1.0 - o, nb_o) if upper else (o, 1.0 - nb_o)
            den = d_own * k_nb + d_nb * k_over_gw
            k_face = jnp.where(den > 0, k_over_gw * k_nb * (d_own + d_nb) / jnp.where(den > 0, den, 1.0), 0.0)
        free = (1 - nb_active) if sealed_E is None else (1 - nb_active) * neighbour(open_E, face, 1.0)
        if WALLS[face] == "top":  # material leaves the top wall only by settling: its far side is its surface
            d_wall = jnp.minimum(d_wall, d_free)
        to_zero = inside * free / d_free + ((1 - inside) / d_wall if drained[face] else 0.0)
        if radius is not None:  # axisymmetric: the face's area per radian, h r_f
            r_f = radius[face].astype(actf.dtype)
            couple.append(k_face * actf * nb_active / d_couple * r_f)
            sink = sink + k_over_gw * actf * to_zero * r_f
            continue
        couple.append(k_face * actf * nb_active / d_couple)
        sink = sink + k_over_gw * actf * to_zero
    return Faces(couple=jnp.stack(couple), sink=sink)


def apply_laplacian(spec: GridSpec, faces: Faces, p_E) -> jnp.ndarray:
    """(L p)_E = sum_f T_f (p_nb - p_E), zero-pressure neighbours included: (n_cells,) [m2/s]."""
    p = p_E.reshape(spec.ny, spec.nx)
    out = -faces.sink * p
    for face in range(4):
        out = out + faces.couple[face] * (neighbour(p, face, 0) - p)
    return out.reshape(-1)


@pytree
class PressureSystem:
    """The Schur complement operator A for one step (README, "Method and signs");
    `jmpm.solvers.multigrid.assemble_stencil` assembles it."""

    G_E: jnp.ndarray  # (n_cells, 4, 2) [m]
    minv_I: jnp.ndarray  # (n_nodes, 2) inverse lumped mass, 0 on fixed / massless dofs [1/Mg]
    storage_over_dt: jnp.ndarray  # (n_cells,) S_E / dt [m2/(kPa s)]
    faces: Faces
    active_E: jnp.ndarray  # (n_cells,) bool
    c: jnp.ndarray  # gamma dt - k / g [s]
    # constraints of boundary contributions on the nodal accelerations (`jmpm.boundary.base.Boundary.constraint`,
    # e.g. the rigid footings' base pairs): the accelerations M^-1 (f + G p) are projected on them (a
    # low-rank change, not in the stencil)
    constraints: tuple = ()

    def matvec(self, spec: GridSpec, q_E):
        """A q: (n_cells,) -> (n_cells,); the identity on inactive cells."""
        coupling = apply_GT(spec, self.G_E, self.minv_I * apply_G(spec, self.G_E, q_E))
        out = self.c * coupling + self.storage_over_dt * q_E - apply_laplacian(spec, self.faces, q_E)
        if self.constraints:
            out = out + self.constraint_correction(spec, q_E)
        return jnp.where(self.active_E, out, q_E)

    def constraint_correction(self, spec: GridSpec, q_E):
        """c G^T (P - I) M^-1 G q on the active cells, P the projection on the constraints (each
        contribution's ``change``; they act on different nodes, so their changes add)."""
        f = apply_G(spec, self.G_E, q_E)
        changes = [con.change(spec, self.minv_I, f) for con in self.constraints]
        change = functools.reduce(lambda a, b: a + b, changes)
        return jnp.where(self.active_E, self.c * apply_GT(spec, self.G_E, change), 0.0)


PRESSURE_SOLUTION = "jmpm_pressure_solution"  # `jax.ad_checkpoint.checkpoint_name` of the solve's result (CG or direct)


def pcg(matvec, b, x0, precondition, tol, atol, maxiter):
    """Preconditioned conjugate gradients that also counts its iterations.

    Stops when ||b - A x|| <= max(tol ||b||, atol) or after `maxiter` iterations (atol None:
    10 eps ||b||).  Wrapped in `jax.lax.custom_linear_solve`, so gradients go through the
    implicit function theorem (one more solve with A, symmetric) rather than through the
    iterations.  That adjoint solve starts
    from zero and stops at tol relative to its own right-hand side (a cotangent: its scale has
    nothing to do with b's, so b's threshold and warm start would mean too few or too many
    iterations); atol there is 10 eps of its right-hand side.

    Returns:
        x, and the number of iterations taken (int32).
    """

    def run(mv, rhs, x, atol_):
        if atol_ is None:
            atol_ = 10 * jnp.finfo(rhs.dtype).eps * jnp.linalg.norm(rhs)
        thresh2 = jnp.maximum(tol * jnp.linalg.norm(rhs), atol_) ** 2
        r = rhs - mv(x)
        z = precondition(r)
        rz = jnp.vdot(r, z)

        def cond(c):
            _, r, _, _, k = c
            return (jnp.vdot(r, r) > thresh2) & (k < maxiter)

        def body(c):
            x, r, p, rz, k = c
            Ap = mv(p)
            alpha = rz / jnp.vdot(p, Ap)
            x = x + alpha * p
            r = r - alpha * Ap
            # the token lets a preconditioner keep its result in memory (`multigrid.cycle`: otherwise
            # every consumer here recomputes the cycle's prolongation chain; `jmpm.kernels.fusion`)
            z = precondition(r, k)
            rz_new = jnp.vdot(r, z)
            return x, r, z + (rz_new / rz) * p, rz_new, k + 1

        x, _, _, _, k = jax.lax.while_loop(cond, body, (x, r, z, rz, jnp.zeros((), jnp.int32)))
        return x, k

    def solve(mv, rhs):
        return run(mv, rhs, x0, atol)

    def adjoint_solve(_, rhs):  # A is symmetric: its own matvec, not the transposed one JAX offers
        return run(matvec, rhs, jnp.zeros_like(rhs), None)

    return jax.lax.custom_linear_solve(matvec, b, solve, transpose_solve=adjoint_solve, has_aux=True)


def auto_preconditioner(spec: GridSpec):
    """The preconditioner `CG.preconditioner` = "auto" picks for a grid: `Multigrid()` where it
    solves directly (one cell wide, or small enough for one level) or where the grid has at least
    `AUTO_MULTIGRID_CELLS` cells, else "jacobi".

    Why: on a CPU one W-cycle costs about as much as 20 Jacobi iterations on grids of 10^2-10^3
    cells, where kernel launches, not flops, set the cost; the two break even near 3300 cells
    (benchmarks/scaling.py)."""
    default = Multigrid()
    if multigrid.solves_directly(spec.ny, spec.nx, default.dense_max) or spec.n_cells >= AUTO_MULTIGRID_CELLS:
        return default
    return "jacobi"


def solve_pressure(spec: GridSpec, system: PressureSystem, rhs_E, p_guess_E, tol: float, maxiter: int,
                   delta_guess_E=None, preconditioner="multigrid"):
    """Solve A p = rhs for p as p_guess + delta with preconditioned CG on the assembled stencil.

    preconditioner: a `jmpm.Multigrid` (one cycle of `jmpm.solvers.multigrid` with its settings:
    iterations nearly independent of the grid size; a grid small enough for one level, or one cell
    wide, is solved directly by it and reported as one iteration), "multigrid" (`Multigrid()`),
    "jacobi" (diag(A); iterations grow like the number of cells along the grid) or "auto"
    (`auto_preconditioner`).

    CG's tolerance is relative to the right-hand side of the delta system, i.e. to what a step
    changes; `delta_guess_E` (e.g. the previous step's change) warm-starts it.

    Returns:
        p_E: (n_cells,) new cell pressure [kPa].
        rel_residual: ||rhs - A p|| / max(||rhs - A p_guess||, tiny), measured after the solve.
        converged: bool, the measured residual met the tolerance.
        iterations: int32 CG iterations taken.
    """
    shape = (spec.ny, spec.nx)
    stencil = multigrid.assemble_stencil(spec, system)

    def operator(ops):
        st, sy = ops

        def matvec(q):
            out = multigrid.stencil_apply(st, q.reshape(shape)).reshape(-1)
            return out + sy.constraint_correction(spec, q) if sy.constraints else out
        return matvec

    if preconditioner == "auto":
        preconditioner = auto_preconditioner(spec)
    if preconditioner == "multigrid":
        preconditioner = Multigrid()
    if not (preconditioner == "jacobi" or isinstance(preconditioner, Multigrid)):
        raise ValueError(f"unknown preconditioner {preconditioner!r}")
    mg = preconditioner if isinstance(preconditioner, Multigrid) else None

    def preconditioner_of(ops):
        st, sy = ops
        if preconditioner == "jacobi":
            inv_diag = 1.0 / st[multigrid.CENTRE].reshape(-1)
            return lambda r, token=None: inv_diag * r
        hierarchy = multigrid.build(st, sy.active_E.reshape(shape), mg.dense_max, mg.cycle, mg.sweeps)
        return lambda r, token=None: multigrid.cycle(hierarchy, r.reshape(shape), token).reshape(-1)

    def tangent_rhs(ops, d_ops, db, x):
        """The right-hand side of a solve's tangent: d(A x = b) gives A dx = db - dA x."""
        return db - jax.jvp(lambda o: operator(o)(x), (ops,), (d_ops,))[1]

    ops = (stencil, system)
    matvec = operator(ops)
    r0 = rhs_E - matvec(p_guess_E)
    eps = jnp.finfo(rhs_E.dtype).eps
    atol = 10 * eps * jnp.linalg.norm(rhs_E)
    if mg is not None and not system.constraints and multigrid.solves_directly(
            spec.ny, spec.nx, mg.dense_max):  # the preconditioner is the inverse
        @jax.custom_jvp
        def direct(ops, b):
            return preconditioner_of(ops)(b)

        @direct.defjvp
        def _direct_jvp(primals, tangents):
            # as CG's below: the solution kept by name, the tangent one more direct solve
            ops, b = primals
            d_ops, db = tangents
            x = checkpoint_name(direct(ops, b), PRESSURE_SOLUTION)
            return x, direct(ops, tangent_rhs(ops, d_ops, db, x))

        delta = direct(ops, r0)
        iterations = jnp.ones((), jnp.int32)
    else:
        x0 = jnp.zeros_like(r0) if delta_guess_E is None else jnp.where(system.active_E, delta_guess_E, 0.0)

        @jax.custom_jvp
        def cg(ops, b, x0, atol):
            return pcg(operator(ops), b, x0, preconditioner_of(ops), tol, atol, maxiter)

        @cg.defjvp
        def _cg_jvp(primals, tangents):
            # the tangent from the solution by name: reverse mode keeps it with the step's state
            # (`jmpm.simulate`), so that the step rerun for its cotangent does not run CG again
            ops, b, x0, atol = primals
            d_ops, db = tangents[:2]
            x, k = cg(ops, b, x0, atol)
            x = checkpoint_name(x, PRESSURE_SOLUTION)
            dx, _ = pcg(operator(ops), tangent_rhs(ops, d_ops, db, x), jnp.zeros_like(b), preconditioner_of(ops), tol,
                        None, maxiter)
            return (x, k), (dx, np.zeros((), jax.dtypes.float0))

        delta, iterations = cg(ops, r0, x0, atol)
    r_final = jnp.linalg.norm(r0 - matvec(delta))
    r0_norm = jnp.linalg.norm(r0)
    converged = r_final <= 100 * jnp.maximum(tol * r0_norm, atol) + jnp.finfo(rhs_E.dtype).tiny
    return p_guess_E + delta, r_final / jnp.maximum(r0_norm, jnp.finfo(rhs_E.dtype).tiny), converged, iterations


def sample_cell_field(spec: GridSpec, faces_drained_mask, p_E, active_E, x, sealed_E=None):
    """Pressure at points, reconstructed from the cell values with the stencil's boundaries.

    Inside cell E at offset (xi, eta) from its centre (in cell sizes, |xi|, |eta| <= 1/2), each
    direction is linear between the centre value p_E and the value on the face the point is
    closer to, reached at |xi| = 1/2:

    * a face to an active neighbour: (p_E + p_nb) / 2 (linear between the two centres);
    * a drained face (a drained wall or a face to an empty cell): 0;
    * an impermeable wall (no flux, zero normal gradient): p_w = p_E - (p_in - p_E) / 8, the wall
      value of the even quadratic p_w + c s^2 (s the distance from the wall) through p_E at h/2 and
      the inward neighbour's p_in at 3h/2; p_E where that neighbour is not active;
    * a face to an empty cell an impermeable body fills (`sealed_E`): as an impermeable wall.

    Smooth fields are read to O(h^2) up to the walls (a quadratic with zero slope at a wall
    exactly), where the cell value alone is off by O(h^2) times the curvature.  A point at a cell
    centre reads the cell value exactly.

    Args:
        faces_drained_mask: 4 Python bools, drained walls (left, right, bottom, top).
        p_E: (n_cells,) [kPa]; active_E: (n_cells,) bool; x: (n, 2) points [m].
        sealed_E: (n_cells,) bool, the cells impermeable bodies fill, or None (`transmissibilities`).

    Returns:
        (n,) pressure [kPa]; 0 at points in empty cells.
    """
    p = jnp.where(active_E, p_E, 0.0).reshape(spec.ny, spec.nx)
    act = active_E.reshape(spec.ny, spec.nx).astype(p.dtype)
    ones = jnp.ones_like(p)
    inside = [neighbour(ones, face, 0) for face in range(4)]  # (left, right, bottom, top)
    to_nb = [inside[f] * neighbour(act, f, 0) * (neighbour(p, f, 0) - p) for f in range(4)]
    diffs = []  # twice (the face value - p_E) toward each face: the change over a whole cell
    sealed = None if sealed_E is None else sealed_E.reshape(act.shape).astype(p.dtype)
    for face in range(4):
        drained = inside[face] * (1 - neighbour(act, face, 0)) + (1 - inside[face]) * float(faces_drained_mask[face])
        wall = (1 - inside[face]) * (0.0 if faces_drained_mask[face] else 1.0)
        if sealed is not None:  # a face to an empty cell an impermeable body fills: as a wall
            closed = inside[face] * (1 - neighbour(act, face, 0)) * neighbour(sealed, face, 0)
            drained, wall = drained - closed, wall + closed
        opposite = face ^ 1  # the inward neighbour of a wall cell: the one across the cell
        diffs.append((to_nb[face] - 2.0 * drained * p - wall * to_nb[opposite] / 4).reshape(-1))
    s, ij, cell = cell_of(spec, x)
    off = s - ij - 0.5
    px = jnp.where(off[:, 0] > 0, off[:, 0] * diffs[1][cell], -off[:, 0] * diffs[0][cell])
    py = jnp.where(off[:, 1] > 0, off[:, 1] * diffs[3][cell], -off[:, 1] * diffs[2][cell])
    return jnp.where(active_E[cell], p.reshape(-1)[cell] + px + py, 0.0)


def checkerboard_index(spec: GridSpec, p_E, active_E, scale: float | None = None) -> float:
    """How much of a cell pressure field is the Q1-P0 checkerboard, the mode (-1)^(i+j): along each
    axis the third difference d_i = (-p_{i-1} + 3 p_i - 3 p_{i+1} + p_{i+2}) / 8 (a checkerboard of
    amplitude a gives d = +-a, alternating; any quadratic trend 0) is taken where it alternates in
    sign over four consecutive positions (seven active cells: a checkerboard persists, a kink gives
    two alternating values and a jump three), as the smallest |d| of the four; the index is the largest such
    amplitude over the grid divided by `scale` [kPa] (default max |p|).  0 for a field without the
    mode, 1 for a pure checkerboard."""
    p = np.asarray(p_E, np.float64).reshape(spec.ny, spec.nx)
    act = np.asarray(active_E, bool).reshape(spec.ny, spec.nx)
    scale = float(np.max(np.abs(np.where(act, p, 0.0)))) if scale is None else float(scale)
    worst = 0.0
    for q, a in ((p, act), (p.T, act.T)):
        if q.shape[1] < 7:
            continue
        d = (-q[:, :-3] + 3 * q[:, 1:-2] - 3 * q[:, 2:-1] + q[:, 3:]) / 8
        ok = a[:, :-3] & a[:, 1:-2] & a[:, 2:-1] & a[:, 3:]
        m = d.shape[1] - 3
        ds = [d[:, r:r + m] for r in range(4)]
        alternating = ok[:, 0:m] & ok[:, 1:m + 1] & ok[:, 2:m + 2] & ok[:, 3:m + 3]
        for r in range(3):
            alternating &= ds[r] * ds[r + 1] < 0
        amp = np.min(np.abs(np.stack(ds)), axis=0)
        if alternating.any():
            worst = max(worst, float(np.max(amp[alternating])))
    return worst / scale if scale > 0 else 0.0


def drained_tuple(drainage) -> tuple[bool, bool, bool, bool]:
    """Scene drainage -> the (left, right, bottom, top) flags used by the operators."""
    return tuple(bool(getattr(drainage, f)) for f in WALLS)


__all__ = [
    "face_radii",
    "checkerboard_index",
    "cell_offsets",
    "gradient_operator",
    "apply_G",
    "apply_GT",
    "Faces",
    "transmissibilities",
    "apply_laplacian",
    "PressureSystem",
    "solve_pressure",
    "pcg",
    "sample_cell_field",
    "cell_sum",
    "drained_tuple",
]
