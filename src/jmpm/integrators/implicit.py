"""The implicit time integrator: quasi-static u-p consolidation with steps chosen for accuracy.

Each step solves momentum (inertia dropped) and continuity (backward Euler) together for the
nodal displacement increment du [m] and the cell pressures p^{n+1} [kPa]:

    R_u = sum_p V_p sigma'(du) . grad N_I - f_ext - G p = 0         (free node components)
    R_p = -(G^T du + S (p - p^n) + dt T p) = 0                       (active cells)

(backward Euler in the continuity; the default is BDF2, second order and L-stable:
zeta^n - zeta^{n-1} / 3 + (2/3) dt T p = 0 with zeta = G^T du + S (p - p^n) the change of the
cell's fluid content, backward Euler on the first step)

with the operators of the explicit scheme (`jmpm.pressure`: G_EI, the storage S_E = n V_E / Kf,
the transmissibilities T = -L of the 5-point Darcy stencil), the effective stress from the
scene's law (`jmpm.constitutive`) on the mid-step gradient of du with the Jaumann rotation, as in
the explicit step, and the configuration of the step's start (updated Lagrangian: the grid,
volumes and G are those of t^n).  For linear elasticity the Jacobian is the symmetric
quasi-definite ``[[K, -G], [-G^T, -(S + dt T)]]``.  There is no stability limit: dt is chosen for
accuracy (`jmpm.Implicit.auto_dt_for`).

With ``jmpm.Implicit(dynamics="newmark")`` the momentum balance keeps the
inertia of the skeleton, implicit Newmark on the grid with the scene's beta and gamma:

    R_u = M_I a^{n+1}(du) + (the quasi-static R_u),
    a^{n+1} = (du - dt v^n - dt^2 (1/2 - beta) a^n) / (beta dt^2),   v^{n+1} = v^n + dt ((1 - gamma) a^n + gamma a^{n+1})

(v^n from the particles' momentum, a^n the nodes' last acceleration, as in the explicit step; the
particles take v^{n+1} with the scene's FLIP fraction).  beta = 1/4, gamma = 1/2 is the trapezoidal
rule (no numerical damping); the paper's 0.3025, 0.6 damp the high modes.

Boundary contributions (`jmpm.boundary.base.Boundary`) add external forces that depend on du
(`implicit_force`), replace the rows of node components by constraint rows and change the force
balance of others (`implicit_terms`), and may carry unknowns of their own after du and p (the
border below).  Rigid footings under displacement control (`jmpm.RigidFooting(velocity=...)`): each driven node
component's row is the footing's constraint instead of a force balance, w_I du_I + (1 - w_I) du_J =
-ds (`jmpm.boundary.footing.driven_constraint`: the increment interpolated at the base is the footing's
settlement increment, the exact integral of its rate table over the step); the footing pushes at
its base, w_I lambda on I and (1 - w_I) lambda on J, so J's force balance takes (1 - w_I) / w_I of
I's (the multiplier eliminated; J's row reads I's forces, one node and one cell further:
`model_pattern`), and the footing force is the sum of the lambdas, integrated over the step by the
trapezoid.  Under force control (any footing with ``force=``) each footing's settlement increment ds
is one more unknown, with the equation reaction = F(t^{n+1}) (ds = its prescribed value for a
displacement-controlled one): a dense border of the coloured system, J = [[A, B], [C, D]], solved by block elimination with
A's factors (`bordered_matrix`, `solve_newton`; its columns by forward products, its rows by one
reverse product each).

Newton's method on (du, p): the Jacobian is assembled exactly by forward-mode AD, one `jax.jvp`
per colour of a structured-grid colouring (no two unknowns of one colour touch the same residual
row, so the products are the columns of the sparse Jacobian, compressed; `jacobian_pattern`),
which gives the consistent tangent of any law (return mappings included).  It is factorised
directly: a dense LU in JAX on small problems, SuperLU (scipy, through `jax.pure_callback`) on
larger ones, and kept (lagged) over iterations and steps.  With linear elasticity each Newton step
is a solve with it (a chord iteration); with plastic laws (`newton_linear_for`) a Newton-Krylov step:
GMRES on the exact Jacobian's products, one `jax.linearize` per iteration, preconditioned by the
lagged factors (`krylov_step`).  With ``GMRES(preconditioner=Multigrid())`` (the "multigrid" kind,
above the dense LU's size) nothing leaves JAX: the lagged matrix is kept as a block multigrid
preconditioner of the u-p system (`jmpm.solvers.stencil`), each Newton step is solved by restarted
GMRES with Eisenstat-Walker forcing (`jmpm.solvers.krylov`, `_Newton.multigrid_direction`), and the
implicit function theorem's solves are GMRES with the same preconditioner (transposed for J^T);
`State.newton["krylov"]` counts its GMRES iterations: nearly flat with refinement, with fewer Newton
iterations per step than the chord's (`benchmarks/newton_krylov.py`).  Each Newton step is
damped by a backtracking line search where the full step would raise the residual (squared, each
block over its magnitude: `_merit`): at a plastic mechanism (Prandtl's, measured) the full steps of
the lagged matrix diverge.  Nodes over little material
move with their neighbours, or are held (`thin_nodes`); on those just past that, whose force balance
has little stiffness, Newton's first directions are damped (`thin_nodes`, `_Newton.solve`).
Gradients of a run go through the implicit function theorem at each converged step:
the Newton iterations run on constants, then one more Newton correction x = x* - J*^{-1} R(x*)
with the differentiable residual (zero in value) carries dx*/dtheta = -J*^{-1} dR/dtheta
(`jax.lax.custom_linear_solve`, whose transpose solve is the transposed factorisation).
"""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from jax.scipy.sparse.linalg import gmres
from scipy.sparse.linalg import splu

from jmpm.discretisation import (
    Model,
    Params,
    activation_weights,
    gimp_volumes,
    per_particle,
    presence,
    radii,
    with_weights,
)
from jmpm.integrators.explicit import (
    State,
    cell_averaged_mean_stress,
    cell_fields,
    law_strain,
    point_strain,
    surface_pressure,
    tracer_loads,
    weight_force,
    with_surface_pressure,
)
from jmpm.integrators.status import NEWTON_NOT_CONVERGED, step_status
from jmpm.integrators.table import Implicit
from jmpm.kernels.fusion import small_sum
from jmpm.kernels.shape import support
from jmpm.kernels.transfer import (
    cells_at_pieces,
    gather_from_nodes,
    internal_force,
    interpolate,
    interpolate_gradient,
    mass_and_momentum,
    scatter_to_nodes,
)
from jmpm.laws import kinematics as mat
from jmpm.laws.base import LinearElastic, MixedLaw, update_particles
from jmpm.problem.options import GMRES, Direct
from jmpm.solvers import krylov, stencil
from jmpm.solvers.pressure import Faces, apply_G, apply_GT, apply_laplacian, face_radii, transmissibilities

# The lagged Newton matrix is rebuilt when an iteration reduces the residual by less than this factor:
# a rebuild costs about 2 chord iterations on small (dense) problems, about 30 on large (SuperLU) ones,
# where a lagged matrix also contracts less (0.3-0.4 per iteration measured on strip_footing: a few
# slow modes, while the first iteration gains 40x)
CONTRACTION = {"dense": 0.03, "sparse": 0.6}
# Newton-Krylov (`jmpm.GMRES`): each step is solved to a relative tolerance of about the
# residual itself, so an iteration contracts quadratically while the preconditioner (the lagged matrix)
# lets GMRES converge within its iterations; it is rebuilt when an iteration contracts by less than this
KRYLOV_CONTRACTION = 0.25
# The Newton matrix's diagonal is raised by this fraction of its row's largest entry (`newton_matrix`)
REGULARISATION = 1e-8
# A lagged SuperLU or multigrid matrix built for a structure (`_structure`) that differs from the step's
# in at most this many rows is kept rather than assembled and factorised again (the surface of a settling
# body crosses cells a few at a time, each a change of a row's kind): SuperLU factors are corrected
# in those rows by the Sherman-Morrison-Woodbury formula (`row_update`), the multigrid preconditioner
# serves GMRES on the exact products as it is.  A dense matrix is rebuilt at any change (cheap there).
STRUCTURE_KEPT = 8


# ----------------------------------------------------------------------------------------------
# The sparsity of the Jacobian and its colouring
# ----------------------------------------------------------------------------------------------


def initial_newton(model, dtype) -> dict:
    """`State.newton` before the first implicit step: no Newton matrix yet (``ready`` False), zero
    increments; shaped like the step's (`newton_matrix` plus ``du``)."""
    spec = model.spec
    seeds, _, _ = model_pattern(model)
    n = seeds.shape[1]
    kind = _solver_kind(model.integrator, model.law, n)
    if kind == "multigrid":  # the preconditioner's arrays, zero (built before their first use)
        out = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype),
                                     jax.eval_shape(lambda v: _multigrid_matrix(model, v, None, None),
                                                    jnp.zeros(seeds.shape, dtype)))
        out["krylov"] = jnp.zeros((), jnp.int32)
    else:
        out = {"vals": jnp.zeros(seeds.shape, dtype), "token": jnp.zeros((), jnp.int32)} if kind == "sparse" else {
            "lu": jnp.zeros((n, n), dtype), "perm": jnp.arange(n, dtype=jnp.int32)}
    n_structure = 4 * spec.n_nodes + (spec.n_cells if _has_pressure(model) else 0)
    n_f = n_extra(model)
    if _row_updates(kind):
        out.update(no_row_update(n + n_f, dtype))
    if n_f:  # the border of the boundary's own unknowns (`bordered_matrix`)
        out.update(B=jnp.zeros((n, n_f), dtype), C=jnp.zeros((n_f, n), dtype), D=jnp.zeros((n_f, n_f), dtype),
                   Y=jnp.zeros((n, n_f), dtype), S=jnp.zeros((n_f, n_f), dtype))
        out["extra"] = jnp.zeros((n_f,), dtype)
    return dict(out, ready=jnp.asarray(False), du=jnp.zeros((2 * spec.n_nodes,), dtype),
                structure=jnp.zeros((n_structure,), jnp.bool_), dt_prev=jnp.zeros((), dtype))


def newton_linear_for(integrator, law):
    """The linear solver of the Newton steps (a `jmpm.Direct` or `jmpm.GMRES`): the integrator's
    `Newton.linear`; "auto": `Direct()` where every material is linear elastic (the lagged matrix is
    then nearly exact and its solves are the cheaper), `GMRES()` for any other law (a plastic
    mechanism's lagged matrix contracts little: c-phi Prandtl at h = B/10 takes less than half the
    Newton iterations with GMRES)."""
    laws = law.laws if isinstance(law, MixedLaw) else (law,)
    return integrator.newton.linear_for(all(isinstance(m, LinearElastic) for m in laws))


def _solver_kind(integrator, law, n_unknowns: int) -> str:
    """"dense" or "sparse": how the lagged Newton matrix of `n_unknowns` is factorised (the `Direct`
    solver's, or the one of the `GMRES` preconditioner); "multigrid": not factorised, a block
    multigrid preconditioner (`GMRES(preconditioner=Multigrid())`, `jmpm.solvers.stencil`)."""
    return newton_linear_for(integrator, law).kind_for(n_unknowns)


def coloured_products(lin, seeds):
    """The compressed Jacobian's values (n_seeds, n): the linear map `lin` (a `jax.linearize`d residual)
    applied to each colour's seed vector (`jacobian_pattern`), one product after the other.  In turn
    rather than batched (`jax.vmap`): a batched product carries every colour's per-point intermediates
    at once, n_seeds times the memory traffic of one product, and the products are memory-bound; the
    values are the same."""
    return jax.lax.map(lin, seeds)


def _multigrid_matrix(model, vals, keep, structure) -> dict:
    """The lagged Newton matrix of the "multigrid" kind from compressed values (n_seeds, n):
    {"mg": `jmpm.solvers.stencil.Saddle`}, built for the moving unknowns `keep` (`moving_unknowns`)
    and the solved cells of `structure` (`_structure`; both None: all, for `initial_newton`'s shapes)."""
    spec = model.spec
    _, cols, valid = model_pattern(model)
    has_p = _has_pressure(model)
    index = stencil.layout(cols, valid, spec.nx, spec.ny, _pattern_reach(model), has_p)
    n2 = 2 * spec.n_nodes
    if structure is None:
        keep, solved = jnp.ones((n2,), vals.dtype), jnp.ones((spec.ny, spec.nx), bool)
    else:
        keep = keep[:n2].astype(vals.dtype)
        solved = structure[4 * spec.n_nodes:].reshape(spec.ny, spec.nx) if has_p else None  # (dry: no cells)
    mgo = newton_linear_for(model.integrator, model.law).preconditioner
    vals = jnp.where(valid, vals, 0.0)
    row_max = jnp.max(jnp.abs(vals), axis=0)  # GMRES's row weights: each row over its largest entry
    return {"mg": stencil.build_saddle(vals, index, keep, solved if has_p else None, spec.nx, spec.ny, mgo.dense_max,
                                       mgo.cycle, mgo.sweeps),
            "w": 1.0 / jnp.where(row_max > 0, row_max, 1.0)}


def _pattern_reach(model) -> int:
    """The node reach of `model_pattern`'s colouring."""
    extra = max((c.node_reach for c in model.boundary), default=0)
    return node_reach(model.shape_functions, model.anti_locking, extra)


def node_reach(shape_functions: str, anti_locking: str, extra: int = 0) -> int:
    """How many nodes apart (per axis) two nodes can be and still share a residual row: one
    particle's nodes span 2 ("linear") or 3 ("gimp") per axis; B-bar couples the particles of a
    cell, which adds one more with GIMP for each of its two averages, the strain's and the force's (with
    "linear" all of a cell's points have the same nodes); `extra` more through the boundary
    (`Boundary.node_reach`: a footing column's other node's row also reads the driven node's forces)."""
    if shape_functions == "linear":
        return 1 + extra
    return (4 if anti_locking == "bbar" else 2) + extra  # B-bar averages twice: the strain, and (transposed) the forces


def _axis_columns(ref, colour, period, n, reach):
    """Per row (its position `ref` along one axis), the index of colour `colour` within `reach` of it,
    for items coloured index % period (period = min(2 reach + 1, n)), and whether it exists."""
    if period == n:
        col = np.full_like(ref, colour)
    else:
        col = ref + (colour - ref + reach) % period - reach
    return np.clip(col, 0, n - 1), (col >= 0) & (col < n)


def model_pattern(model):
    """`jacobian_pattern` of a model: its node reach (`node_reach`) and cell reach, each as far as its
    boundary contributions take them (`Boundary.node_reach`, `cell_reach`: with footings one node and
    one cell further, the other node of a footing column reading the driven node's forces and the
    pressure forces of the cells around it), and the pressure columns where it has them."""
    extra = max((c.node_reach for c in model.boundary), default=0)
    cell_reach = max((c.cell_reach for c in model.boundary), default=1)
    return jacobian_pattern(model.spec.nx, model.spec.ny,
                            node_reach(model.shape_functions, model.anti_locking, extra),
                            _has_pressure(model), cell_reach)


@lru_cache(maxsize=32)
def jacobian_pattern(nx: int, ny: int, reach: int, with_pressure: bool, cell_reach: int = 1):
    """The colouring of the unknowns x = (du_I (node-major, x and y), p_E) of an nx x ny grid and the
    column of each compressed entry; a node's row reaches nodes `reach` apart and cells `cell_reach`
    apart (1: the four cells around it and the 5-point stencil of a cell's row).

    Returns (numpy): seeds (n_seeds, n) 0/1 colour vectors; cols (n_seeds, n) int, the unknown whose
    column seed k carries in row r; valid (n_seeds, n) bool (False: no unknown of that colour can
    touch row r; the product is zero there)."""
    n_nodes, n_cells = (nx + 1) * (ny + 1), nx * ny
    n = 2 * n_nodes + (n_cells if with_pressure else 0)
    jn, iN = np.divmod(np.arange(n_nodes), nx + 1)
    jc, ic = np.divmod(np.arange(n_cells), nx)
    # each row's position (node or cell indices) and kind
    row_i = np.concatenate([np.repeat(iN, 2)] + ([ic] if with_pressure else []))
    row_j = np.concatenate([np.repeat(jn, 2)] + ([jc] if with_pressure else []))
    period = 2 * reach + 1
    px, py = min(period, nx + 1), min(period, ny + 1)
    qx, qy = min(2 * cell_reach + 1, nx), min(2 * cell_reach + 1, ny)  # cells
    seeds, cols, valid = [], [], []
    for cj in range(py):
        for ci in range(px):
            for comp in range(2):
                s = np.zeros(n)
                s[2 * (jn * (nx + 1) + iN)[(iN % px == ci) & (jn % py == cj)] + comp] = 1
                ci_col, ok_i = _axis_columns(row_i, ci, px, nx + 1, reach)
                cj_col, ok_j = _axis_columns(row_j, cj, py, ny + 1, reach)
                seeds.append(s)
                cols.append(2 * (cj_col * (nx + 1) + ci_col) + comp)
                valid.append(ok_i & ok_j)
    if with_pressure:
        for cj in range(qy):
            for ci in range(qx):
                s = np.zeros(n)
                s[2 * n_nodes + (jc * nx + ic)[(ic % qx == ci) & (jc % qy == cj)]] = 1
                ci_col, ok_i = _axis_columns(row_i, ci, qx, nx, cell_reach)
                cj_col, ok_j = _axis_columns(row_j, cj, qy, ny, cell_reach)
                seeds.append(s)
                cols.append(2 * n_nodes + cj_col * nx + ci_col)
                valid.append(ok_i & ok_j)
    return np.stack(seeds), np.stack(cols), np.stack(valid)


# ----------------------------------------------------------------------------------------------
# Linear solves with the compressed Jacobian
# ----------------------------------------------------------------------------------------------


class _HostFactors:
    """SuperLU factorisations of Newton matrices on the host, each under the token `factorise`
    issued for it (an integer that travels with the matrix's values in `State.newton`).

    A matrix is factorised once, when it is built, and then serves every solve with it, within the
    step and in the steps after (the lagged Newton matrix of `implicit_step`), the transposed solves
    of the reverse pass included.  Only the last `size` are kept: a solve whose token is no longer
    held (a reverse pass over many steps, a batch's members) factorises the values it is given
    again, so an answer never depends on what is held.

    All SuperLU work (factorising, solving, releasing factors) runs on one worker thread of its own
    (`on_worker`), whichever of XLA's threads makes the callback: scipy's SuperLU keeps its
    allocations in per-thread records, and factors made on one thread and released on another are
    never given back: the memory of a process that runs a calibration (many runs, each factorising
    anew) would grow without end."""

    def __init__(self, size: int = 4):
        self.size, self.entries, self.issued = size, {}, 0
        self._worker = None

    def on_worker(self, fn, *args, **kw):
        """fn(*args, **kw) on the worker thread (started at the first call, and again in a forked
        process, which inherits the executor but not its thread), its result returned."""
        if self._worker is None or self._worker[0] != os.getpid():
            self._worker = (os.getpid(), ThreadPoolExecutor(max_workers=1, thread_name_prefix="jmpm-superlu"))
        return self._worker[1].submit(fn, *args, **kw).result()

    @staticmethod
    def _lu(vals, cols):
        vals = np.asarray(vals, np.float64)
        n = vals.shape[1]
        rows = np.broadcast_to(np.arange(n)[None, :], cols.shape)
        keep = vals != 0
        return _factorise(sp.csc_matrix((vals[keep], (rows[keep], cols[keep])), shape=(n, n)), splu)

    def batched(self, fn, n_batch: int, *arrays, **kw):
        """`fn` (`factorise` or `solve`) of each member of a batch: the arrays' first `n_batch` axes
        are the batch's (a vmapped step's callback receives the whole batch at once); the results
        stacked in the batch's shape.  At least two factorisations per member are held (a member's
        current and lagged matrices), so that a batch does not factorise again what it holds."""
        if n_batch == 0:
            return fn(*arrays, **kw)
        shape = np.shape(arrays[0])[:n_batch]
        count = int(np.prod(shape))
        self.size = max(self.size, 2 * count)
        flat = [np.reshape(np.asarray(a), (count,) + np.shape(a)[n_batch:]) for a in arrays]
        out = np.stack([fn(*(a[i] for a in flat), **kw) for i in range(count)])
        return out.reshape(shape + out.shape[1:])

    def _hold(self, token: int, lu) -> None:
        if len(self.entries) >= self.size:
            self.entries.pop(next(iter(self.entries)))
        self.entries[token] = lu

    def factorise(self, vals, cols) -> np.ndarray:
        """Factorise the matrix of compressed values `vals` (pattern `cols`); its token (int32, >= 1)."""
        self.issued = self.issued % (2**31 - 2) + 1
        self._hold(self.issued, self._lu(vals, cols))
        return np.asarray(self.issued, np.int32)

    def solve(self, token, vals, b, cols, transpose):
        """A^-1 b (A^-T b) with the factors of `token`, or of `vals` where the token is not held."""
        token = int(token)
        lu = self.entries.get(token)
        if lu is None:
            lu = self._lu(vals, cols)
            self._hold(token, lu)
        if lu is False:
            return np.full(b.shape, np.nan)
        return lu.solve(np.asarray(b, np.float64), trans="T" if transpose else "N")


def _factorise(A, splu):
    """SuperLU factors of A, first in its symmetric mode (a minimum-degree ordering of A + A^T, pivots
    on the diagonal): the Jacobian's pattern is symmetric and its matrix nearly so (quasi-definite for
    linear elasticity), and the symmetric ordering fills less (about half the entries of the default
    column ordering on a footing's Jacobian, and faster).  Where those pivots fail
    (a backward error above 1e-10 on a random right-hand side) the default partial pivoting is used;
    False where A is singular."""
    try:
        lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
        b = np.random.default_rng(0).standard_normal(A.shape[0])
        x = lu.solve(b)
        scale = abs(A).max() * np.abs(x).max() + np.abs(b).max()
        if np.all(np.isfinite(x)) and np.abs(A @ x - b).max() <= 1e-10 * scale:
            return lu
    except RuntimeError:
        pass
    try:
        return splu(A)
    except RuntimeError:  # exactly singular: NaN, reported as such by the step
        return False


_FACTORS = _HostFactors()


def newton_matrix(vals, cols, valid, kind: str) -> dict:
    """The Newton matrix from compressed Jacobian values (n_seeds, n) (pattern of `jacobian_pattern`),
    ready for solves: "dense": its LU factors in JAX ({"lu": (n, n), "perm": (n,)}, P J = L U);
    "sparse": the values and the token of their SuperLU factors on the host ({"vals", "token"},
    `_HostFactors`).

    Each diagonal entry is raised by `REGULARISATION` times its row's largest entry.  A mode the points
    do not see has no stiffness: a column one cell wide at one point per cell has one (vertical motions of
    each node row's two nodes in opposite senses, alternating from row to row so that every point's
    gradient cancels), and an exactly singular matrix leaves the step to the LU's rounding in that mode,
    which throws the iterate far off.  Raised, the mode takes a motion of the order of the residual's
    rounding over the small pivot; the residual itself is unchanged, so the iteration converges to the
    same solution (a lagged matrix is an approximation in any case)."""
    vals = jnp.where(valid, vals, 0.0)
    diagonal = cols == np.arange(cols.shape[1])[None, :]
    vals = vals + jnp.where(diagonal, REGULARISATION * jnp.max(jnp.abs(vals), axis=0), 0.0)
    if kind == "sparse":
        # batched (a vmapped run, `jmpm.batch`): one callback factorises every member (`_HostFactors.batched`)
        token = jax.pure_callback(lambda v: _FACTORS.on_worker(_FACTORS.batched, _FACTORS.factorise, v.ndim - 2, v,
                                                                cols=cols),
                                  jax.ShapeDtypeStruct((), jnp.int32), vals, vmap_method="expand_dims")
        return {"vals": vals, "token": token}
    n = vals.shape[1]
    rows = np.broadcast_to(np.arange(n)[None, :], cols.shape)
    A = jnp.zeros((n, n), vals.dtype).at[rows.ravel(), cols.ravel()].add(vals.ravel())
    lu, _, perm = jax.lax.linalg.lu(A)
    return {"lu": lu, "perm": perm}


def newton_solve(matrix: dict, cols, b, transpose: bool = False):
    """J^{-1} b (or J^{-T} b) with a `newton_matrix`."""
    tri = jax.lax.linalg.triangular_solve
    if "mg" in matrix:  # not a factorisation: the block multigrid preconditioner's approximate solve
        return stencil.apply_saddle(matrix["mg"], b, transpose)
    if "lu" in matrix:
        lu, perm = matrix["lu"], matrix["perm"]
        if not transpose:  # L U x = b[perm]
            y = tri(lu, b[perm][:, None], left_side=True, lower=True, unit_diagonal=True)
            return tri(lu, y, left_side=True, lower=False)[:, 0]
        z = tri(lu, b[:, None], left_side=True, lower=False, transpose_a=True)  # U^T z = b
        w = tri(lu, z, left_side=True, lower=True, unit_diagonal=True, transpose_a=True)[:, 0]  # L^T w = z
        return jnp.zeros_like(b).at[perm].set(w)

    def host(token, v, rhs):
        return _FACTORS.on_worker(_FACTORS.batched, _FACTORS.solve, token.ndim, token, v, rhs, cols=cols,
                                  transpose=transpose).astype(rhs.dtype)

    return jax.pure_callback(host, jax.ShapeDtypeStruct(b.shape, b.dtype), matrix["token"], matrix["vals"], b,
                             vmap_method="broadcast_all")


def bordered_matrix(fac, cols, B, C, D) -> dict:
    """The Newton matrix of the system bordered by the boundary's own unknowns (the footings' settlement
    increments under force control): J = [[A, B], [C, D]], A the coloured Jacobian (factorised: `fac`),
    B (n, n_f) the columns of those unknowns, C (n_f, n) and D (n_f, n_f) their rows.  Kept with A's
    factors: Y = A^-1 B and the Schur complement S = D - C Y."""
    Y = jnp.stack([newton_solve(fac, cols, B[:, k]) for k in range(B.shape[1])], axis=1)
    return dict(fac, B=B, C=C, D=D, Y=Y, S=D - C @ Y)


def _row_updates(kind: str) -> bool:
    """Whether Newton matrices of this kind carry a `row_update` (SuperLU factors; `STRUCTURE_KEPT` > 0)."""
    return kind == "sparse" and STRUCTURE_KEPT > 0


ROW_UPDATE = ("row_Z", "row_W", "row_C", "row_s", "row_rows", "row_token")  # `row_update`'s entries of a Newton matrix


def no_row_update(n: int, dtype) -> dict:
    """The entries of `row_update` that change nothing (Z = 0, W = 0, C = I), for n unknowns."""
    r = STRUCTURE_KEPT
    return {"row_Z": jnp.zeros((n, r), dtype), "row_W": jnp.zeros((r, n), dtype), "row_C": jnp.eye(r, dtype=dtype),
            "row_s": jnp.zeros((r,), dtype), "row_rows": jnp.full((r,), -1, jnp.int32),
            "row_token": jnp.zeros((), jnp.int32)}


def row_update(fac, cols, rows, changed, row_at):
    """Slots for a correction of the factorised Newton matrix A0 in a few rows (`rows`, bool (n,), at
    most `STRUCTURE_KEPT` true; `with_shift` adds a diagonal shift there): in the rows `changed` (a
    subset) A0's row is replaced by `row_at(e)` (e (n,) a unit row; the exact Jacobian's row there, by
    a reverse product).  A = A0 + E^T W with E the slots' unit rows and W the new rows less A0's (zero
    in the other slots), solved by the Sherman-Morrison-Woodbury formula, A^-1 b = y - Z C^-1 W y,
    y = A0^-1 b, Z = A0^-1 E^T, C = I + W Z (r x r; `solve_newton`).  A0's rows are read from its
    compressed values (and its border's columns B).  A column of Z is one solve with A0's factors,
    kept from the last update while the factors and the slot's row are the same (``row_rows``,
    ``token``); unused slots have E = 0, W = 0, Z = 0."""
    r = STRUCTURE_KEPT
    n = fac["vals"].shape[1]
    n_all = rows.shape[0]
    dtype = fac["vals"].dtype
    used = jnp.arange(r) < jnp.sum(rows)
    idx = jnp.where(used, jnp.nonzero(rows, size=r, fill_value=0)[0], -1).astype(jnp.int32)
    E = jax.nn.one_hot(idx, n_all, dtype=dtype)  # (zero rows where idx = -1)
    at = jnp.maximum(idx, 0)
    replaced = used & changed[at]
    old = jnp.zeros((r, n_all), dtype).at[jnp.arange(r)[:, None], jnp.asarray(cols)[:, at].T].add(fac["vals"][:, at].T)
    if "B" in fac:
        old = old.at[:, n:].set(fac["B"][at])
    plain = {k: v for k, v in fac.items() if k not in ROW_UPDATE}
    same = (idx == fac["row_rows"]) & (fac["row_token"] == fac["token"])

    def slot(j):
        row = jax.lax.cond(replaced[j], lambda: row_at(E[j]) - old[j], lambda: jnp.zeros((n_all,), dtype))
        z = jax.lax.cond(used[j] & ~same[j], lambda: solve_newton(plain, cols, E[j]),
                         lambda: jnp.where(used[j], fac["row_Z"][:, j], 0.0))
        return row, z

    W, Zt = jax.lax.map(slot, jnp.arange(r))
    Z = Zt.T
    return dict(fac, row_Z=Z, row_W=W, row_C=jnp.eye(r, dtype=dtype) + W @ Z, row_s=jnp.zeros((r,), dtype),
                row_rows=idx, row_token=fac["token"])


def row_slots(fac, n: int):
    """The unknowns of a `row_update`'s slots (bool (n,))."""
    idx = fac["row_rows"]
    return jnp.zeros((n,), bool).at[jnp.where(idx >= 0, idx, n)].set(True, mode="drop")


def with_shift(fac, shift):
    """A `row_update`d matrix with `shift` (n,) added to the diagonal in its slots (A + diag(shift)
    there; the shift elsewhere is not seen: `row_slots` tells where it is)."""
    idx = fac["row_rows"]
    at = jnp.maximum(idx, 0)
    s = jnp.where(idx >= 0, shift[at], 0.0)  # W + diag(s) E: C = I + W Z gains diag(s) E Z, E Z being Z's rows
    return dict(fac, row_s=s, row_C=fac["row_C"] + s[:, None] * fac["row_Z"][at, :])


def _changed_rows(model, built_for, structure):
    """The unknowns whose row differs in kind between two structures (`_structure`): a node component
    whose free or following state changed, a cell whose solved state changed (bool over all unknowns)."""
    nn = 2 * model.spec.n_nodes
    d = built_for != structure
    return jnp.concatenate([d[:nn] | d[nn:2 * nn], d[2 * nn:], jnp.zeros((n_extra(model),), bool)])


def _small_solve(A, b):
    """A^-1 b for a small dense A (the border's Schur complement): LU by lax (jnp.linalg.solve is a
    custom linear solve itself, which does not nest inside the implicit function theorem's)."""
    lu, _, perm = jax.lax.linalg.lu(A)
    tri = jax.lax.linalg.triangular_solve
    y = tri(lu, b[perm][:, None], left_side=True, lower=True, unit_diagonal=True)
    return tri(lu, y, left_side=True, lower=False)[:, 0]


def solve_newton(fac, cols, b, transpose: bool = False):
    """J^{-1} b (or J^{-T} b) with a `newton_matrix`, bordered (`bordered_matrix`) where it has a border:
    block elimination, x_f = S^-1 (b_f - C A^-1 b_a), x_a = A^-1 b_a - Y x_f (transposed: the same with
    A^T, C^T for B, B^T for C; A^-T C^T solved here); corrected in a few rows where it carries a
    `row_update` (not in the transposed solve: there the factors are an approximate inverse only, which
    the implicit function theorem's solves refine)."""
    if "row_Z" in fac:  # the factors corrected in a few rows (`row_update`)
        y = solve_newton({k: v for k, v in fac.items() if k not in ROW_UPDATE}, cols, b, transpose)
        if transpose:
            return y
        idx = fac["row_rows"]
        wy = fac["row_W"] @ y + fac["row_s"] * y[jnp.maximum(idx, 0)]  # (W + diag(s) E) y
        return y - fac["row_Z"] @ _small_solve(fac["row_C"], wy)
    if "S" not in fac:
        return newton_solve(fac, cols, b, transpose)
    n_f = fac["S"].shape[0]
    b_a, b_f = b[:-n_f], b[-n_f:]
    y = newton_solve(fac, cols, b_a, transpose)
    if not transpose:
        x_f = _small_solve(fac["S"], b_f - fac["C"] @ y)
        return jnp.concatenate([y - fac["Y"] @ x_f, x_f])
    Z = jnp.stack([newton_solve(fac, cols, fac["C"][k], True) for k in range(n_f)], axis=1)
    x_f = _small_solve(fac["D"].T - fac["B"].T @ Z, b_f - fac["B"].T @ y)
    return jnp.concatenate([y - Z @ x_f, x_f])


def krylov_step(linear, precondition, R, keep, n_blocks, rtol, restart: int):
    """The Newton step dx with J dx = R by GMRES (`jax.scipy.sparse.linalg.gmres`, left-preconditioned,
    one cycle of at most `restart` iterations, each checked), J by its products (`linear`: the
    linearised residual, `jax.linearize`), started from the chord step M R (M = `precondition`, the
    lagged Newton matrix's solve: exact where the matrix is current, when GMRES has nothing to do).

    The unknowns are scaled by the chord step's magnitude in each block (`n_blocks`: `_block_slices`,
    du, p and the footings' increments), so that the displacements [m] and pressures [kPa] weigh
    alike in the preconditioned residual GMRES minimises.  `keep` (0 on the fixed unknowns, whose
    rows are the identity): the preconditioner there is the identity.  rtol: the relative tolerance
    on the preconditioned residual (the forcing term of the inexact Newton iteration)."""

    def apply_m(r):
        return keep * precondition(r) + (1 - keep) * r

    chord = apply_m(R)
    tiny = jnp.finfo(R.dtype).tiny
    scale = jnp.concatenate([jnp.full((b - a,), jnp.maximum(jnp.max(jnp.abs(chord[a:b])), tiny), R.dtype)
                             for a, b, _ in n_blocks])
    y, _ = gmres(lambda y: linear(scale * y), R, x0=chord / scale, tol=rtol, atol=0.0, restart=restart, maxiter=1,
                 M=lambda r: apply_m(r) / scale, solve_method="incremental")
    return scale * y


def refined_solve(matvec, precondition, b, tol, maxiter, restart: int = 20):
    """Solve A y = b (A by `matvec`) by iterative refinement preconditioned with an approximate
    inverse: y += M (b - A y) until ||b - A y|| <= tol ||b|| (at most `maxiter` corrections).

    Refinement converges only while M is close enough to A's inverse (the spectral radius of
    I - M A below one); a lagged Newton matrix need not be (the Newton iterations that converge by
    Krylov steps do not refresh it).  Where a correction does not lower the residual, or `maxiter`
    corrections do not reach `tol`, the rest is GMRES preconditioned by the same M
    (`jmpm.solvers.krylov.gmres`, `restart` iterations a cycle, at most 20 cycles) from the best y."""
    b_norm = jnp.max(jnp.abs(b))

    def cond(c):
        _, r, k, stalled = c
        return (jnp.max(jnp.abs(r)) > tol * b_norm) & (k < maxiter) & ~stalled

    def body(c):
        y, r, k, _ = c
        y_new = y + precondition(r)
        r_new = b - matvec(y_new)
        stalled = ~(jnp.max(jnp.abs(r_new)) < jnp.max(jnp.abs(r)))
        return jnp.where(stalled, y, y_new), jnp.where(stalled, r, r_new), k + 1, stalled

    y, r, _, _ = jax.lax.while_loop(cond, body, (jnp.zeros_like(b), b, jnp.zeros((), jnp.int32), jnp.zeros((), bool)))
    return jax.lax.cond(jnp.max(jnp.abs(r)) <= tol * b_norm, lambda: y,
                        lambda: krylov.gmres(matvec, b, precondition, x0=y, rtol=tol, restart=restart,
                                             max_cycles=20)[0])


# ----------------------------------------------------------------------------------------------
# The step
# ----------------------------------------------------------------------------------------------


def _setup(params: Params, model: Model, state):
    """What is constant within a step: the support at t^n, the external forces at t^{n+1}, the cell
    operators, the free components."""
    spec = model.spec
    dt, t_next = step_time(model, state)
    x_p = model.x0_p + state.u_p
    sup = support(model.shape_functions, spec, x_p, state.F_p, *gimp_volumes(model, x_p, state.vol_p))
    pp = per_particle(params, model)
    w_p = activation_weights(model, t_next)  # staged construction: the points' shares at t^{n+1} (None: all 1)
    on_p = presence(w_p)  # (a placed body's mass and pore space from its stage's start, its weight ramped in)
    m_true, mv_I, floor_I = mass_and_momentum(spec, sup, pp.rho * with_weights(model.vol0_p, on_p), state.v_p)
    # nodes over little material (`thin_nodes`): held, or moving with their neighbours.  The fill is by
    # the material's area over a node (in axisymmetry of its cells' area, not of their per-radian volume):
    # the mass share over the density with one material; the area share itself in layered soil, where a
    # dense layer's nodes are no fuller than a light one's (by mass over the densest, a clay under a
    # ballast twenty times as dense would be thin everywhere)
    area0_p = gimp_volumes(model, x_p, state.vol_p)[0] if model.axisymmetric else model.vol0_p
    if model.layered:
        fill = mass_and_momentum(spec, sup, with_weights(area0_p, on_p), state.v_p)[2] / spec.h**2
    else:
        if model.axisymmetric:
            floor_I = mass_and_momentum(spec, sup, pp.rho * with_weights(area0_p, on_p), state.v_p)[2]
        fill = floor_I / (jnp.max(pp.rho) * spec.h**2)
    free_I, extend = thin_nodes(spec, model.free_I, m_true, fill)
    boundary = {}
    for c in model.boundary:  # what the boundary holds in the step; its constrained components: not force balances
        more = dict(free_I=free_I) if c.reads_free_components else {}
        b = boundary[c.name] = c.implicit_setup(model, state.boundary[c.name], t_next, dt, **more)
        if b is not None and "mask" in b:
            free_I = jnp.where(b["mask"] > 0, 0.0, free_I)
            extend = dict(extend, mask=jnp.where(b["mask"] > 0, 0.0, extend["mask"]))
    nodes_t, N_t, out_t, force_t = tracer_loads(model, state, t_next)
    f_ext = jnp.zeros((spec.n_nodes, 2), x_p.dtype)
    if model.has_loads:
        f_ext = scatter_to_nodes(spec.n_nodes, nodes_t, N_t[:, :, None] * force_t[:, None, :])
    if model.gravity:
        weight_I = weight_force(params, model, pp, x_p, sup, m_true, w_p)
        f_ext = f_ext + weight_I[:, None] * jnp.array([0.0, 1.0], x_p.dtype)[None, :]
    cf = cell_fields(params, model, state, sup, on_p) if _has_pressure(model) else None
    out = dict(sup=sup, pp=pp, free_I=free_I, f_ext=f_ext, cf=cf, nodes_t=nodes_t, N_t=N_t, out_t=out_t, dt=dt, t_next=t_next,
               bdf2=_bdf2_weights(model, state, dt), boundary=boundary, extend=extend,
               # the force balances whose Newton direction is damped (`thin_nodes`; 0 elsewhere)
               damp=jax.lax.stop_gradient((extend["band"][:, None] * free_I).reshape(-1)),
               # the constraint rows in force units: a stiffness of the scene's stiffest material
               row_stiffness=jax.lax.stop_gradient(jnp.max(pp.E / (1 - pp.nu**2))),
               # (what the residual reads of the model: `newton`, a custom_jvp function, must not close
               # over traced values, and under jit the model's arrays are)
               vol0_p=model.vol0_p)
    if w_p is not None:
        out["w_p"] = w_p
    if model.axisymmetric:  # the points' radii at t^n [m]: the hoop strain and the hoop stress's force
        out["r_p"] = radii(model, x_p)
    f_cell = _cell_forces(model, state, sup, t_next, w_p, out.get("r_p"))
    if f_cell is not None:
        out["f_cell"] = f_cell
    if cf is not None and model.jump_coefficient > 0:
        out["jump_faces"] = pressure_jump_faces(spec, _solved_cells(spec, cf),
                                                face_radii(spec) if model.axisymmetric else None)
    if model.integrator.dynamic:  # the grid's mass, velocity (from the momentum) and last acceleration
        held = free_I > 0
        v_I = jnp.where(held, mv_I / jnp.where(m_true > 0, m_true, 1.0)[:, None], 0.0)
        out.update(m_I=m_true, v_I=v_I, a_n=jnp.where(held, state.a_I, 0.0))
    return out


def step_time(model, state):
    """(dt, t^{n+1}) of the step from `state` [s]: uniform, or the graded schedule's (`Model.dt_steps`)."""
    dtype = state.u_p.dtype
    if model.graded:
        return model.dt_steps[state.step], model.t_steps[state.step]
    return jnp.asarray(model.dt, dtype), (state.step + 1).astype(dtype) * model.dt


def _bdf2_weights(model, state, dt):
    """(w_flow, w_prev) of the continuity ``zeta^{n+1} - w_prev zeta^n + w_flow dt T p = 0``: variable-step
    BDF2 with omega = dt / dt_prev, w_flow = (1 + omega) / (1 + 2 omega), w_prev = omega^2 / (1 + 2 omega)
    (2/3 and 1/3 for uniform steps); backward Euler (1, 0) on the first step and with
    `Implicit.scheme` = "euler"."""
    one, zero = jnp.ones((), dt.dtype), jnp.zeros((), dt.dtype)
    if model.integrator.scheme != "bdf2":
        return one, zero
    dt_prev = state.newton["dt_prev"]
    first = dt_prev <= 0
    omega = dt / jnp.where(first, 1.0, dt_prev)
    return (jnp.where(first, one, (1 + omega) / (1 + 2 * omega)),
            jnp.where(first, zero, omega**2 / (1 + 2 * omega)))


def pressure_jump_faces(spec, solved_E, radius=None):
    """The faces between two solved cells, weight 1 (no sinks): with them `apply_laplacian` is minus
    the sum of the pressure jumps over a cell's faces.  The implicit step's change of fluid content
    gains ``c_j sum_faces (dp_E - dp_F)``, dp = p - p_hat^n the change of the solved cell pressure
    over the step (p_hat^n = `State.p_E`, the last step's solution, not the particles' re-averaged
    pressure): a fictitious storage -c_j L_J p whose increments telescope over the steps, so that the
    scheme converges as dt -> 0.  c_j = `Implicit.pressure_jump` h^2 / M (M the softest material's
    drained constrained modulus; `Model.jump_coefficient`; with Newmark over 1 + rho h^2 / (beta M
    dt^2), `jmpm.discretisation._jump_coefficients`).  On a smooth field its share of the fluid
    content is O(h^2); it lifts the Q1-P0 checkerboard mode (its Schur eigenvalue ~ 0 without it,
    ~ 8 c_j with it, against ~ h^2 / M of the smooth modes).  ``radius``: axisymmetry, each face's
    radius [m] (`jmpm.solvers.pressure.face_radii`): the weights are r_f [m] (per radian)."""

    faces = transmissibilities(spec, solved_E, (False,) * 4, 1.0, radius=radius)
    return Faces(couple=faces.couple, sink=jnp.zeros_like(faces.sink))


def _newmark_acceleration(integrator, dt, setup, du):
    """a^{n+1} of the Newmark displacement update for the increment du (n_nodes, 2)."""
    beta = integrator.beta
    return (du - dt * setup["v_I"] - dt**2 * (0.5 - beta) * setup["a_n"]) / (beta * dt**2)


def _zero_tangent(v):
    """A zero tangent for a primal output that is not differentiated (float0 for integers and bools)."""
    v = jnp.asarray(v)
    if jnp.issubdtype(v.dtype, jnp.inexact):
        return jnp.zeros_like(v)
    return np.zeros(v.shape, dtype=jax.dtypes.float0)


def _has_pressure(model) -> bool:
    return model.water and not model.drained_phase


NODE_SLIVER = 1e-3  # nodes over less material than this fraction of a full node's are held in the implicit step
NODE_THIN = 5e-2  # ... and below this they move with their neighbours (`thin_nodes`)
NODE_DAMPED = 2 * NODE_THIN  # ... and below this Newton's direction is damped on their force balance (`thin_nodes`)
# The damping's Levenberg-Marquardt factor at a step's k-th Newton iteration: LM_START LM_DECAY^k
# (`_Newton.solve`): the shift falls as Newton converges, undamped within a few iterations
LM_START = 1e-2
LM_DECAY = 0.1
SLIVER = 1e-3  # cells holding less material than this fraction of a cell take p = 0 in the implicit step


def _solved_cells(spec, cf):
    """The cells whose continuity the implicit step solves: those with at least `SLIVER` of a cell of
    material.  A sliver (a surface point's domain reaching a cell above by a hair) sits at the drained
    surface, where p ~ 0, and its tiny coefficients change by their own size from step to step: it
    would make the lagged Newton matrix useless."""
    return cf.active_E & (cf.V_E > SLIVER * spec.h**2)


def _structure(spec, setup):
    """Which rows are which equations: the free node components, the thin nodes' and the solved cells."""
    rows = [setup["free_I"].reshape(-1) > 0, setup["extend"]["mask"].reshape(-1) > 0]
    if setup["cf"] is not None:
        rows.append(_solved_cells(spec, setup["cf"]))
    return jnp.concatenate(rows)


def thin_nodes(spec, free_I, m_true, fill):
    """The implicit step's treatment of nodes over little material, by their fill (the even share of
    their cells' material over a full node's): below `NODE_SLIVER` (0.1%) a node is held (du = 0);
    below `NODE_THIN` (5%) it moves with the mean of its axis neighbours of at least that fill (its
    row du_I - mean du_J = 0 replaces its force balance; held where it has none).  Such a node's
    stiffness ~ fill^2 against forces ~ fill leaves its motion undetermined: measured on Prandtl's
    strip at h = B/10, a heaving surface node beside the footing let two points swell and collapse
    by 10-30% in one step, and the run failed after it; held instead of following, thin nodes at
    bank_load's sloping surface cut its crest settlement by a quarter (the gauges read them).

    From `NODE_THIN` to `NODE_DAMPED` (10%) a node has its own force balance, whose stiffness, ~ fill^2,
    is still small: switched to it beside a footing's edge on soft Tresca soil (0.3% of a full node's
    stiffness at 5.2% fill; the smallest singular values of the Jacobian on that node and its pair),
    Newton's steps put metres of motion on it and the run stopped.  Its residual is the exact force
    balance; only Newton's direction is damped there (`_Newton.solve`): the Jacobian's diagonal
    raised by lam s k_row (Levenberg-Marquardt; lam falling over the iterations, s ("band") falling
    linearly from 1 at `NODE_THIN` to 0 at `NODE_DAMPED`, k_row the stiffest material's row stiffness),
    so the equilibrium a step converges to is the same; on the nodes whose row changed its kind since
    the lagged Newton matrix was built (those that have just taken their own force balance).

    Returns (free_I (n_nodes, 2) the components with a force balance, {"mask": (n_nodes, 2) the
    following components, "nodes": (n_nodes, 4) int32 the neighbours, "w": (n_nodes, 4) their
    weights, "band": (n_nodes,) s})."""
    nx, ny = spec.nx, spec.ny
    stride = nx + 1
    node = jnp.arange(spec.n_nodes, dtype=jnp.int32)
    i, j = node % stride, node // stride
    nbrs = jnp.stack([node - 1, node + 1, node - stride, node + stride], axis=1)
    inside = jnp.stack([i > 0, i < nx, j > 0, j < ny], axis=1)
    nbrs = jnp.where(inside, nbrs, node[:, None])
    has = (m_true > 0) & (fill > NODE_SLIVER)
    thick = has & (fill >= NODE_THIN)
    ok = (inside & thick[nbrs]).astype(free_I.dtype)
    n_ok = jnp.sum(ok, axis=1)
    follow = has & ~thick & (n_ok > 0)
    free = free_I * thick[:, None].astype(free_I.dtype)
    band = jnp.where(thick, jnp.clip((NODE_DAMPED - fill) / (NODE_DAMPED - NODE_THIN), 0.0, 1.0), 0.0)
    return free, {"mask": free_I * follow[:, None].astype(free_I.dtype), "nodes": nbrs,
                  "w": ok / jnp.maximum(n_ok, 1.0)[:, None], "band": band.astype(free_I.dtype)}


def _stress_forces(model, state, setup, sigma_force):
    """The nodal forces of the points' stresses `sigma_force` (n_p, 4) [kPa] on the step's support, plus
    a surface pressure's (a triaxial cell's, `_cell_forces`): (f_int (n_nodes, 2) [kN/m], the force rows'
    scale [kN/m], the largest of the stresses', the external forces' and the cell pressure's alone: at
    rest the first and the last cancel to rounding)."""
    f_int = internal_force(model.spec, setup["sup"], with_weights(state.vol_p, setup.get("w_p")), sigma_force,
                           radius_p=setup.get("r_p"))
    scale_u = jnp.maximum(jnp.max(jnp.abs(f_int)), jnp.max(jnp.abs(setup["f_ext"])))
    if "f_cell" in setup:
        f_int = f_int + setup["f_cell"]
        scale_u = jnp.maximum(scale_u, jnp.max(jnp.abs(setup["f_cell"])))
    return f_int, scale_u


def _cell_forces(model, state, sup, t_next, w_p, r_p):
    """(n_nodes, 2) [kN/m]: the forces of the stress p I a surface pressure p (a triaxial cell's, at
    t^{n+1}; `jmpm.boundary.cell_pressure`) adds to the points', on the step's configuration (t^n, as
    every stress force of the step: constant within it), or None without one."""
    p_cell = surface_pressure(model, t_next)
    if p_cell is None:
        return None
    return internal_force(model.spec, sup, with_weights(state.vol_p, w_p),
                          with_surface_pressure(jnp.zeros_like(state.sigma_p), p_cell), radius_p=r_p)


def _residual(params, model, state, setup, x):
    """R(x) (module docstring) and what the particles take from the solution."""
    spec, dt = model.spec, setup["dt"]
    sup, cf = setup["sup"], setup["cf"]
    n2 = 2 * spec.n_nodes
    du = x[:n2].reshape(spec.n_nodes, 2)
    n_main = _n_main(model)
    grad = interpolate_gradient(spec, sup, du)
    bbar = model.anti_locking == "bbar"
    # as in the explicit step: the hoop strain du_r / r in axisymmetry; B-bar on the strain, the points'
    # kinematics and, transposed, the forces
    r_p = setup.get("r_p")
    grad, hoop = point_strain(model, sup, setup["vol0_p"], grad, None if r_p is None else interpolate(spec, sup, du), r_p)
    grad_mid = mat.midpoint_gradient(law_strain(grad, hoop))
    law_state, sigma_law = update_particles(model.law, setup["pp"], state.law, state.sigma_p, grad_mid, dt,
                                            model.layered)
    sigma_new = sigma_law + jax.vmap(mat.jaumann_rotation)(state.sigma_p, grad_mid)
    sigma_force = (cell_averaged_mean_stress(spec, sup, setup["vol0_p"], state.vol_p, sigma_new, r_p is not None)
                   if bbar else sigma_new)
    f_int, scale_u = _stress_forces(model, state, setup, sigma_force)
    force = f_int + setup["f_ext"]
    for c in model.boundary:  # the boundary's forces that depend on the increment (a spring)
        f_c = c.implicit_force(model, state.boundary[c.name], setup["boundary"][c.name], du)
        if f_c is not None:
            force = force + f_c
            scale_u = jnp.maximum(scale_u, jnp.max(jnp.abs(f_c)))
    if model.integrator.dynamic:  # Newmark: the inertia M a^{n+1} balances the forces
        inertia = setup["m_I"][:, None] * _newmark_acceleration(model.integrator, dt, setup, du)
        force = force - inertia
        scale_u = jnp.maximum(scale_u, jnp.max(jnp.abs(inertia)))
    k_row = setup["row_stiffness"]
    ext = setup["extend"]  # a thin node moves with its neighbours (`thin_nodes`)
    held = jnp.where(ext["mask"] > 0, k_row * (du - jnp.sum(ext["w"][:, :, None] * du[ext["nodes"]], axis=1)), du)
    if cf is not None:
        p = x[n2:n_main]
        Gp = apply_G(spec, cf.G_E, p)
        force = force + Gp
        scale_u = jnp.maximum(scale_u, jnp.max(jnp.abs(Gp)))
    # the boundary's rows: constraint rows on its masked components (a footing's driven nodes), the share of
    # the force balance it takes (its eliminated multiplier), the rows of its own unknowns
    balance_u, extra, extra_scales, b_aux = force, [], [], {}
    for c in model.boundary:
        b = setup["boundary"][c.name]
        terms = c.implicit_terms(model, b, du, x[_extra_slices(model)[c.name]], force, k_row)
        b_aux[c.name] = None if terms is None else terms.aux
        if terms is None:
            continue
        if terms.rows is not None:
            held = jnp.where(b["mask"] > 0, terms.rows, held)
        if terms.row_scale is not None:
            scale_u = jnp.maximum(scale_u, terms.row_scale)
        if terms.balance is not None:
            balance_u = balance_u - terms.balance
        if terms.extra is not None:
            extra.append(terms.extra)
            extra_scales.append(terms.extra_scale)
    parts = [jnp.where(setup["free_I"] > 0, -balance_u, held).reshape(-1)]
    scales = [scale_u]
    if cf is not None:
        div = apply_GT(spec, cf.G_E, du)
        store = cf.pore_E / params.Kf * (p - cf.p_n)
        flow = -dt * apply_laplacian(spec, cf.faces, p)
        w_flow, w_prev = setup["bdf2"]  # BDF2 (Euler's on the first step, `_bdf2_weights`)
        zeta = div + store
        if model.jump_coefficient > 0:  # pressure-jump stabilisation of the Q1-P0 pair (`pressure_jump_faces`)
            c_jump = model.jump_coefficient / (1 + model.jump_inertia / dt**2)
            zeta = zeta - c_jump * apply_laplacian(spec, setup["jump_faces"], p - state.p_E)
        balance = zeta + w_flow * flow - w_prev * state.zeta_E
        parts.append(jnp.where(_solved_cells(spec, cf), -balance, -p))
        scales.append(jnp.maximum(jnp.maximum(jnp.max(jnp.abs(div)), jnp.maximum(jnp.max(jnp.abs(store)), jnp.max(jnp.abs(flow)))),
                                  _mass_floor(params, cf, p, dt, scale_u, k_row)))
    parts += extra  # (in force units: scaled with the force balance)
    for sc in extra_scales:
        scales[0] = jnp.maximum(scales[0], sc)
    aux = dict(grad=grad, grad_mid=grad_mid, law=law_state, sigma=sigma_new, force=force, boundary=b_aux,
               zeta=zeta if cf is not None else None)
    if hoop is not None:
        aux["hoop"] = hoop
    return jnp.concatenate(parts), jnp.stack(scales), aux


def moving_unknowns(model, setup):
    """1 on the unknowns a Newton step may change, 0 on the fixed and massless node components: those
    stay exactly zero (their rows are the identity; the LU's rounding would leave ~1e-28 m there,
    enough for a point on a wall to count as off the grid).  Free, thin (following) and constrained
    (a footing's driven) node components, the cell pressures and the boundary's own unknowns move."""
    keep = jnp.maximum(setup["free_I"], setup["extend"]["mask"])
    for b in setup["boundary"].values():
        if b is not None and "mask" in b:
            keep = jnp.maximum(keep, b["mask"])
    keep = keep.reshape(-1)
    n_rest = _n_main(model) - keep.shape[0] + n_extra(model)
    return jnp.concatenate([keep, jnp.ones((n_rest,), keep.dtype)])


def _n_main(model) -> int:
    """Unknowns before the boundary's own: du (2 n_nodes) and the cell pressures."""
    return 2 * model.spec.n_nodes + (model.spec.n_cells if _has_pressure(model) else 0)


def n_extra(model) -> int:
    """The boundary contributions' own unknowns (`Boundary.n_unknowns`), after du and p, in their order."""
    return sum(c.n_unknowns() for c in model.boundary)


def _extra_slices(model) -> dict:
    """{name: slice of x} of each contribution's own unknowns."""
    out, start = {}, _n_main(model)
    for c in model.boundary:
        out[c.name] = slice(start, start + c.n_unknowns())
        start += c.n_unknowns()
    return out


def _unknowns_guess(model, state, setup):
    """Newton's start: the last step's increments, du^{n-1} and p^n + dp^{n-1} (a smooth history
    changes little from step to step)."""
    parts = [state.newton["du"]]
    if setup["cf"] is not None:
        parts.append(setup["cf"].p_n + jnp.where(setup["cf"].active_E, state.dp_E, 0.0))
    if n_extra(model):
        parts.append(state.newton["extra"])
    return jnp.concatenate(parts)


def _block_slices(model):
    """[(start, stop, scale index)] of the unknowns' (and the residual's) blocks: du (the forces), the
    cell pressures (the continuity), the boundary's own (their rows in force units)."""
    n2, n_main = 2 * model.spec.n_nodes, _n_main(model)
    n_f = n_extra(model)
    return [(0, n2, 0)] + ([(n2, n_main, 1)] if n_main > n2 else []) + ([(n_main, n_main + n_f, 0)] if n_f else [])


def _blocks(model, R):
    """The residual's blocks with the index of their scale (`_block_slices`)."""
    return [(R[a:b], i) for a, b, i in _block_slices(model)]


def _merit(model, R, scales):
    """The line search's merit: the squared residual, each block over the magnitude of its terms."""
    tiny = jnp.finfo(R.dtype).tiny
    return sum(jnp.sum(r**2) / jnp.maximum(scales[i], tiny) ** 2 for r, i in _blocks(model, R))


LINE_SEARCH_HALVINGS = 6  # the Newton step's line search tries 1, 1/2, ..., 1/64 of it


def _mass_floor(params, cf, p, dt, scale_u, k_row):
    """The least magnitude [m3/m] the mass balance's rows are measured against (`_residual`'s scales):
    the larger of the storage and flow terms a pressure of the field's current level brings into a row
    (so the pressure converges to the tolerance of its level), and the volume change of a displacement
    of the force balance's scale over the stiffness (the displacement error the force rows leave
    shows in the mass rows through G).  Without it a step in which nothing changes (a plate held
    on sealed soil, a column at rest after its consolidation) has a scale of rounding only, and its
    relative residual never falls below the tolerance."""
    diag = cf.pore_E / params.Kf + dt * (jnp.sum(cf.faces.couple, axis=0) + cf.faces.sink).reshape(-1)
    level = jnp.max(diag) * jnp.max(jnp.abs(p))
    return jnp.maximum(level, jnp.max(jnp.abs(cf.G_E)) * scale_u / k_row)


def _rel_residual(model, R, scales):
    """max over the blocks of max|R_block| / (magnitude of its terms)."""
    tiny = jnp.finfo(R.dtype).tiny
    return jnp.max(jnp.stack([jnp.max(jnp.abs(r)) / jnp.maximum(scales[i], tiny) for r, i in _blocks(model, R)]))


@jax.named_call
def implicit_step(integrator: Implicit, params: Params, model: Model, state):
    """Advance one implicit step (module docstring); with graded steps (`Model.graded`) an empty
    one (dt = 0, after an output interval's last step) only counts itself.

    `State.cg_iterations` / `max_cg_iterations` count Newton iterations (linear solves) here, and
    `max_residual` is the largest relative Newton residual at convergence."""
    if not model.graded:
        return _advance(integrator, params, model, state)
    dt, _ = step_time(model, state)
    return jax.lax.cond(dt > 0, lambda s: _advance(integrator, params, model, s),
                        lambda s: dataclasses.replace(s, step=s.step + 1), state)


@dataclasses.dataclass(frozen=True)
class _Newton:
    """The Newton iteration of one implicit step on the unknowns x = (du, p, the boundary's own):
    static settings of a trace, made from the model by `of`.

    The Newton matrix is lagged: the last step's is kept while each iteration reduces the residual
    by `contraction` or more (consolidation: two or three iterations a step and a new matrix every
    few tens of steps, as the points move over the grid); otherwise it is rebuilt at the iterate.
    It is also rebuilt where the step's structure (`_structure`) differs from the one it was built
    for, except in a few rows (`STRUCTURE_KEPT`): SuperLU factors are then corrected there
    (`row_update`, at the step's first iteration and after a rebuild, with the damped rows'
    slots), the multigrid preconditioner kept as it is."""

    integrator: Implicit
    kind: str  # "dense" or "sparse" (`_solver_kind`)
    seeds: np.ndarray  # the coloured Jacobian's seeds, columns and valid entries (`model_pattern`)
    cols: np.ndarray
    valid: np.ndarray
    tol: float  # relative residual at convergence
    n_f: int  # the boundary contributions' own unknowns (`n_extra`)
    linear: object  # `Direct` (chord steps) or `GMRES` (Newton-Krylov)
    contraction: float
    dtype: object

    @classmethod
    def of(cls, integrator: Implicit, model: Model, dtype) -> _Newton:
        kind = _solver_kind(integrator, model.law, _n_main(model))
        seeds, cols, valid = model_pattern(model)
        linear = newton_linear_for(integrator, model.law)
        return cls(integrator, kind, seeds, cols, valid, max(integrator.newton.tol, 100 * float(jnp.finfo(dtype).eps)),
                   n_extra(model), linear, KRYLOV_CONTRACTION if isinstance(linear, GMRES) else CONTRACTION[kind],
                   dtype)

    def jacobian_at(self, res, x, model=None, keep=None, structure=None):
        """The Newton matrix at x (`newton_matrix` from coloured forward products, or the
        "multigrid" kind's preconditioner for the moving unknowns `keep` and the rows `structure`,
        `_multigrid_matrix`; with the boundary's own unknowns, bordered by their columns and rows,
        `bordered_matrix`)."""
        n_f, seeds, dtype = self.n_f, self.seeds, self.dtype
        _, lin, _ = jax.linearize(res, x, has_aux=True)
        # (the seeds are made here: a constant made outside would be a value of another trace)
        seeds_x = jnp.asarray(np.pad(seeds, ((0, 0), (0, n_f))), dtype)
        n = seeds.shape[1]
        vals = coloured_products(lin, seeds_x)[:, :n]
        if self.kind == "multigrid":
            fac = _multigrid_matrix(model, vals, keep, structure)
        else:
            fac = newton_matrix(vals, self.cols, self.valid, self.kind)
        fac = dict(fac, **(no_row_update(n + n_f, dtype) if _row_updates(self.kind) else {}))
        if not n_f:
            return fac
        # the border: the boundary's unknowns' columns by forward products, their rows by the transpose
        unit = jnp.eye(n + n_f, dtype=dtype)[n:]
        cols_f = jax.vmap(lin)(unit)  # (n_f, n + n_f)
        _, pullback = jax.vjp(lambda y: res(y)[0], x)
        rows_f = jax.vmap(lambda e: pullback(e)[0])(unit)  # (n_f, n + n_f)
        return bordered_matrix(fac, self.cols, cols_f[:, :n].T, rows_f[:, :n], cols_f[:, n:].T)

    def kept_rows(self, model, res, x, fac, update, built_for, structure, damp):
        """SuperLU factors `fac` built for the structure `built_for`, where `update` (the step's first
        iteration, or a rebuild): the rows whose kind differs from the step's `structure` replaced,
        and the damped rows (`damp` > 0) given slots for their shift, where they are few enough
        (`row_update`; else the changed rows alone); no update where there are none."""
        changed = _changed_rows(model, built_for, structure)
        rows = changed | (damp > 0)
        rows = jnp.where(jnp.sum(rows) <= STRUCTURE_KEPT, rows, changed)
        return jax.lax.cond(update, lambda: jax.lax.cond(
            jnp.any(rows), lambda: row_update(fac, self.cols, rows, changed, lambda e: self.row_at(res, x, e)),
            lambda: dict(fac, **no_row_update(x.shape[0], self.dtype))), lambda: fac)

    @staticmethod
    def row_at(res, x, e):
        """The Jacobian's row e J at x (e (n,) a unit row) by a reverse product."""
        return jax.vjp(lambda y: res(y)[0], x)[1](e)[0]

    def too_slow(self, rel, rel_prev, k):
        """Whether the iteration, contracting as in its last iteration (rel / rel_prev), would not reach
        the tolerance within the iterations left: then the lagged matrix is rebuilt although it still
        contracts by `contraction` (a matrix lagged over a change of the load, e.g. a stage's fill
        ramping in, can contract steadily but too slowly to converge within `Newton.maxiter`)."""
        left = self.integrator.newton.maxiter - k - 1
        ratio = jnp.where(jnp.isfinite(rel_prev) & (rel_prev > 0), rel / rel_prev, 0.0)
        return rel * ratio ** left.astype(rel.dtype) > self.tol

    def line_search(self, check, x, dx, merit, keep):
        """x - a dx for a = 1, 1/2, ... (at most `LINE_SEARCH_HALVINGS` halvings) until the merit
        falls below the current one; the last trial where none does.  Returns (x, R, rel, merit)."""

        def trial(i):
            return check((x - (0.5 ** i.astype(self.dtype)) * dx) * keep)

        def more(c):
            return (c[1][2] >= merit) & jnp.isfinite(merit) & (c[0] < LINE_SEARCH_HALVINGS)

        zero = jnp.zeros((), jnp.int32)
        i, (R, rel, m) = jax.lax.while_loop(more, lambda c: (c[0] + 1, trial(c[0] + 1)), (zero, trial(zero)))
        return (x - (0.5 ** i.astype(self.dtype)) * dx) * keep, R, rel, m

    def direction(self, model, res, x, R, rel, fac, keep, shift):
        """The Newton step dx (x - dx the next iterate): a chord step with the lagged matrix
        (`Direct`), or Newton-Krylov (`GMRES` on the exact Jacobian's products, preconditioned by the
        lagged matrix, forcing term ~ the residual: quadratic convergence).  With a damping `shift`
        (`thin_nodes`; 0 on the rows it leaves exact), the step of J + diag(shift): with SuperLU factors
        whose `row_update` slots hold every shifted row, a chord step with the shift in the slots
        (`with_shift`); otherwise by Newton-Krylov with either solver, preconditioned by the lagged
        matrix as it is (the factorised matrix, and so the implicit function theorem's solves with it,
        stay those of the exact Jacobian)."""

        def damped_krylov(restart):
            _, linear = jax.linearize(lambda y: res(y)[0], x)
            rtol = jnp.clip(rel, 10 * self.tol, 0.1)
            return krylov_step(lambda v: linear(v) + shift * v, lambda r: solve_newton(fac, self.cols, r), R, keep,
                               _block_slices(model), rtol, restart) * keep

        if isinstance(self.linear, Direct) and "row_Z" in fac:  # the damping in the factors' slots if it fits
            covered = jnp.all((shift <= 0) | row_slots(fac, shift.shape[0]))
            return jax.lax.cond(covered, lambda: solve_newton(with_shift(fac, shift), self.cols, R) * keep,
                                lambda: damped_krylov(GMRES().restart))
        if isinstance(self.linear, Direct):
            return jax.lax.cond(jnp.any(shift > 0), lambda: damped_krylov(GMRES().restart),
                                lambda: solve_newton(fac, self.cols, R) * keep)
        return damped_krylov(self.linear.restart)

    def multigrid_direction(self, res, x, R, rel, rel_prev, fac, keep, shift):
        """The Newton step of the "multigrid" kind: GMRES (`jmpm.solvers.krylov.gmres`) on the exact
        Jacobian's products (plus the damping `shift` on the diagonal, `direction`),
        right-preconditioned by the lagged block multigrid (`solve_newton`),
        each row weighted by the inverse of its largest entry in the lagged matrix (the border's rows
        by theirs), forcing by Eisenstat-Walker (`jmpm.solvers.krylov.eisenstat_walker`).
        Returns (dx, GMRES iterations)."""
        _, exact = jax.linearize(lambda y: res(y)[0], x)

        def linear(v):
            return exact(v) + shift * v

        weight = fac["w"]
        if self.n_f:
            border = jnp.max(jnp.abs(jnp.concatenate([fac["C"], fac["D"]], axis=1)), axis=1)
            weight = jnp.concatenate([weight, 1.0 / jnp.where(border > 0, border, 1.0)])
        eta = krylov.eisenstat_walker(rel, rel_prev, jnp.asarray(0.1, rel.dtype), self.tol)

        def mv(v):
            return keep * linear(keep * v) + (1 - keep) * v

        dx, its, _ = krylov.gmres(mv, R * keep, lambda r: solve_newton(fac, self.cols, r), weight=weight, rtol=eta,
                                  restart=self.linear.restart, max_cycles=self.linear.cycles)
        return dx * keep, its

    def solve(self, model, params, state, setup, keep, structure):
        """Newton on x from the last step's increments (values only): (x*, (matrix, ready, relative
        residual, iterations, converged, the structure the matrix was built for))."""

        def res(x):
            R, scales, _ = _residual(params, model, state, setup, x)
            return R, scales

        def check(x):
            """(R, relative residual, merit (`_merit`; inf where not finite)) at x."""
            R, scales = res(x)
            merit = _merit(model, R, scales)
            return R, _rel_residual(model, R, scales), jnp.where(jnp.isfinite(merit), merit, jnp.inf)

        x0 = _unknowns_guess(model, state, setup) * keep
        # a stale matrix: BDF2's second step has other weights than the first step's Euler, and a matrix
        # built for other free nodes or solved cells would be wrong in their rows (kept where they are
        # few, `STRUCTURE_KEPT`: SuperLU factors corrected there, the multigrid preconditioner as it is)
        changed = jnp.sum(state.newton["structure"] != structure)
        stale = ((state.step <= (1 if model.integrator.scheme == "bdf2" else 0)) | ~state.newton["ready"]
                 | (changed > (0 if self.kind == "dense" else STRUCTURE_KEPT)))
        kept = {k: v for k, v in state.newton.items()
                if k not in ("ready", "du", "extra", "structure", "dt_prev", "krylov")}
        mg_kind = self.kind == "multigrid"

        def cond(c):
            rel = c[2]
            return ~((rel <= self.tol) | ~jnp.isfinite(rel)) & (c[5] < self.integrator.newton.maxiter)

        # one residual and one Jacobian in the program: each iteration rebuilds the matrix if asked for
        # (the first of a step with a stale one; an iteration that did not contract by `contraction`),
        # takes the Newton step, damped by the line search where it would raise the residual, and
        # checks the new iterate
        # A step with a lagged matrix that raises the merit even at the line search's shortest trial is
        # refused: the iterate stays and the next iteration rebuilds the matrix there.  (Taken anyway, such
        # a step can throw the iterate far off, e.g. when a point's domain crosses a node at one point per
        # cell, and Newton then converges to a root with inverted points.)  Only a step with a matrix
        # of the iterate itself is taken whatever its merit.
        # The damping of `thin_nodes`'s band (Levenberg-Marquardt): the shift lam s k_row on those force
        # balances' diagonal (s their "band" weight, k_row the stiffest material's row stiffness), lam =
        # LM_START LM_DECAY^k at the k-th iteration: the first steps are damped there, the last ones are
        # Newton's own; the residual, and so the root, is not changed.  Only the nodes whose row is new
        # since the lagged matrix was built are damped (a node that has just taken a force balance of its
        # own, whose first residual over its small stiffness is what throws Newton off); a node that
        # thins out while keeping its force balance (a settling surface's) converged on it before.
        n2 = setup["damp"].shape[0]
        new_rows = _changed_rows(model, state.newton["structure"], structure)[:n2]
        damp = jnp.concatenate([jnp.where(new_rows, setup["damp"], 0.0) * setup["row_stiffness"],
                                jnp.zeros((x0.shape[0] - n2,), self.dtype)])

        def body(c):
            x, R, rel, merit, rel_prev, k, fac, built, refresh, built_for = c[:10]
            shift = LM_START * LM_DECAY ** k.astype(self.dtype) * damp
            rebuild = ((k == 0) & stale) | (rel > self.contraction * rel_prev) | refresh | self.too_slow(rel, rel_prev, k)
            fac = jax.lax.cond(rebuild, lambda: self.jacobian_at(res, x, model, keep, structure), lambda: fac)
            built_for = jnp.where(rebuild, structure, built_for)
            if _row_updates(self.kind):
                fac = self.kept_rows(model, res, x, fac, (k == 0) | rebuild, built_for, structure, damp)
            if mg_kind:
                dx, its = self.multigrid_direction(res, x, R, rel, rel_prev, fac, keep, shift)
            else:
                dx = self.direction(model, res, x, R, rel, fac, keep, shift)
            x_new, R_new, rel_new, merit_new = self.line_search(check, x, dx, merit, keep)
            refuse = ~rebuild & ~(merit_new < merit)
            x_new, R_new, rel_new, merit_new = (jnp.where(refuse, old, new) for new, old in
                                                ((x_new, x), (R_new, R), (rel_new, rel), (merit_new, merit)))
            rel_prev = jnp.where(refuse, inf, rel)
            out = x_new, R_new, rel_new, merit_new, rel_prev, k + 1, fac, built | rebuild, refuse, built_for
            return out + ((c[10] + its,) if mg_kind else ())

        inf = jnp.asarray(jnp.inf, self.dtype)
        R0, rel0, merit0 = check(x0)
        zero = jnp.zeros((), jnp.int32)
        out = jax.lax.while_loop(cond, body, (x0, R0, rel0, merit0, inf, zero, kept, jnp.asarray(False),
                                              jnp.asarray(False), state.newton["structure"])
                                 + ((zero,) if mg_kind else ()))
        x_star, _, rel, _, _, k, fac, built, _, built_for = out[:10]
        if mg_kind:  # the GMRES iterations of the run so far (`State.newton["krylov"]`)
            fac = dict(fac, krylov=state.newton["krylov"] + out[10])
        converged = rel <= self.tol
        # a step that needed no iteration (at rest) keeps an unbuilt matrix: the next step builds one
        ready = state.newton["ready"] | built
        return x_star, (fac, ready, rel, k, converged, built_for)


def _solution(newton: _Newton, model, params, state, setup, keep, structure):
    """`_Newton.solve` with its derivative by the implicit function theorem at the converged step:
    dx* = -J*^{-1} (dR/dtheta) dtheta, J* exact (jvp, and its transpose in reverse mode), solved by
    refinement preconditioned with the Newton matrix.  A custom JVP: a plain forward run does the
    Newton work only.  (Everything it uses is an argument, the model too: a custom_jvp function must
    not close over traced values.)"""

    @jax.custom_jvp
    def solution(model, params, state, setup, keep, structure):
        return newton.solve(model, params, state, setup, keep, structure)

    @solution.defjvp
    def _solution_jvp(primals, tangents):
        model, params, state, setup, keep, structure = primals
        x_star, info = newton.solve(model, params, state, setup, keep, structure)
        fac = info[0]
        refine_tol = max(1e-12, 10 * float(jnp.finfo(newton.dtype).eps))

        def R_at(p, st, se, x):
            return _residual(p, model, st, se, x)[0]

        _, J_star = jax.linearize(lambda y: R_at(params, state, setup, y), x_star)
        _, dR = jax.jvp(lambda p, st, se: R_at(p, st, se, x_star), primals[1:4], tangents[1:4])

        if newton.kind == "multigrid":  # GMRES, preconditioned by the block multigrid (transposed for J^T)
            def solve(mv, r):
                return _gmres_solve(newton, mv, lambda q: solve_newton(fac, newton.cols, q), r, refine_tol)

            def transpose_solve(vm, r):
                return _gmres_solve(newton, vm, lambda q: solve_newton(fac, newton.cols, q, transpose=True), r,
                                    refine_tol)
        else:
            def solve(mv, r):
                return refined_solve(mv, lambda q: solve_newton(fac, newton.cols, q), r, refine_tol, 20)

            def transpose_solve(vm, r):
                return refined_solve(vm, lambda q: solve_newton(fac, newton.cols, q, transpose=True), r, refine_tol,
                                     20)

        dx = -jax.lax.custom_linear_solve(J_star, dR, solve, transpose_solve) * keep
        zero_info = jax.tree_util.tree_map(_zero_tangent, info)
        return (x_star, info), (dx, zero_info)

    return solution(model, params, state, setup, keep, structure)


def _gmres_solve(newton, matvec, precondition, b, tol):
    """A y = b to a relative residual `tol` by restarted GMRES (`jmpm.solvers.krylov.gmres`, at most
    20 cycles): the implicit function theorem's solves on the "multigrid" kind."""
    return krylov.gmres(matvec, b, precondition, rtol=tol, restart=newton.linear.restart, max_cycles=20)[0]


def _advance(integrator: Implicit, params: Params, model: Model, state):
    """One implicit step: the step's setup at the start (`_setup`), Newton on R(du, p) = 0
    (`_Newton`, differentiable by `_solution`), then the particles' update from the converged
    increments (`_particles_after`)."""
    sg = jax.lax.stop_gradient
    newton = _Newton.of(integrator, model, state.u_p.dtype)
    setup = _setup(params, model, state)
    keep = sg(moving_unknowns(model, setup))
    structure = sg(_structure(model.spec, setup))
    x, (fac, ready, rel, iterations, converged, built_for) = _solution(newton, model, params, state, setup, keep,
                                                                       structure)
    fac, ready, rel = sg(fac), sg(ready), sg(rel)
    _, _, aux = _residual(params, model, state, setup, x)
    new = _particles_after(integrator, model, state, setup, x, aux)
    status = new.status | jnp.where(converged, 0, NEWTON_NOT_CONVERGED)
    n_f = newton.n_f
    return dataclasses.replace(
        new,
        status=status,
        newton=dict(fac, ready=ready, du=sg(x[:2 * model.spec.n_nodes]), structure=sg(built_for), dt_prev=sg(setup["dt"]),
                    **({"extra": sg(x[_n_main(model):])} if n_f else {})),
        max_residual=jnp.maximum(state.max_residual, jnp.where(jnp.isfinite(rel), rel, jnp.inf)),
        cg_iterations=state.cg_iterations + iterations,
        max_cg_iterations=jnp.maximum(state.max_cg_iterations, iterations),
    )


def _particles_after(integrator: Implicit, model: Model, state, setup, x, aux):
    """The state after the step's converged unknowns x: particle displacements, velocities,
    stresses (aux["sigma"]), volumes and deformation gradients (F <- (I + grad du) F), cell
    pressures, the tracers, the boundary contributions' states, and the status bits of the step's
    outcome (NaN, negative volume, a point off the grid; Newton's own bit is `_advance`'s)."""
    spec = model.spec
    has_p = _has_pressure(model)
    dt = setup["dt"]
    sup = setup["sup"]
    du_I = x[:2 * spec.n_nodes].reshape(spec.n_nodes, 2)
    grad_du = aux["grad"]
    det_F = (1 + grad_du[:, 0, 0]) * (1 + grad_du[:, 1, 1]) - grad_du[:, 0, 1] * grad_du[:, 1, 0]
    if "hoop" in aux:  # axisymmetry: the per-radian volume follows the hoop stretch too
        det_F = det_F * (1 + aux["hoop"])
    du_p = interpolate(spec, sup, du_I)
    if has_p:
        p_E = x[2 * spec.n_nodes:_n_main(model)]
        dp_E = p_E - setup["cf"].p_n
        if sup.n_pieces == 1:
            p_p = cells_at_pieces(spec, sup, p_E)[:, 0]
        else:
            p_p = state.p_p + small_sum(sup.frac * cells_at_pieces(spec, sup, dp_E), 1)
    else:
        p_E, dp_E, p_p = state.p_E, state.dp_E, state.p_p
    u_t = state.u_t + gather_from_nodes(setup["nodes_t"], setup["N_t"], du_I)
    u_p = state.u_p + du_p
    if integrator.dynamic:  # Newmark's velocity on the grid, to the particles with the FLIP fraction
        keep_I = setup["free_I"] > 0
        a_I = jnp.where(keep_I, _newmark_acceleration(integrator, dt, setup, du_I), 0.0)
        v_new = setup["v_I"] + dt * ((1 - integrator.gamma) * setup["a_n"] + integrator.gamma * a_I)
        v_pic = interpolate(spec, sup, v_new)
        v_old = interpolate(spec, sup, setup["v_I"])
        v_p = v_pic + integrator.flip * (state.v_p - v_old)
    else:
        a_I, v_p = jnp.zeros_like(state.a_I), du_p / dt

    slices = _extra_slices(model)
    boundary = {c.name: c.implicit_update(model, state.boundary[c.name], setup["boundary"][c.name],
                                          aux["boundary"][c.name], x[slices[c.name]], du_I, dt)
                for c in model.boundary}

    status = step_status(state.status, u_p, p_E, det_F, jnp.any(sup.outside) | jnp.any(setup["out_t"]))
    return State(
        u_p=u_p,
        v_p=v_p,
        sigma_p=aux["sigma"],
        p_p=p_p,
        vol_p=state.vol_p * det_F,
        F_p=state.F_p + mat.matmul2(grad_du, state.F_p),
        a_I=a_I,
        p_E=p_E,
        dp_E=dp_E,
        zeta_E=jnp.where(setup["cf"].active_E, aux["zeta"], 0.0) if has_p else state.zeta_E,
        u_t=u_t,
        boundary=boundary,
        newton=state.newton,
        law=aux["law"],
        step=state.step + 1,
        status=status,
        max_residual=state.max_residual,
        cg_iterations=state.cg_iterations,
        max_cg_iterations=state.max_cg_iterations,
    )


__all__ = ["implicit_step", "krylov_step", "newton_linear_for", "jacobian_pattern", "model_pattern", "node_reach"]
