"""One step of the coupled two-phase MPM-FDM scheme, in the order of the paper's Fig. 1.

1. particle mass and momentum to the grid (lumped mass), nodal velocity v^n;
2. effective stress at the Newmark predictor displacement and the nodal forces it gives
   (evaluating it at the *previous* stress is unstable in 2D: the shear modes grow every step);
3. cell pressure p^n = volume-weighted mean of the particle pressures in each cell;
4. momentum + continuity solved together: the Schur pressure system for p^{n+1}, then
   a = M^-1 (f + G p);
5. Newmark: v^{n+1} = v^n + dt ((1 - gamma) a^n + gamma a),
   du = dt v^n + dt^2 ((1/2 - beta) a^n + beta a);
6. particle strain increment from du, stress increment from the constitutive law;
7. particle velocity (FLIP/PIC blend), displacement, volume;
8. every particle takes its cell's new pressure; tracers (loads, gauges, sensors) move with du.

Failures are bits in `State.status` (`jmpm.integrators.status`); nothing is raised inside the step.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jmpm.boundary.base import Motion
from jmpm.boundary.footing import table_at
from jmpm.discretisation import (
    Model,
    Params,
    activation_weights,
    gimp_volumes,
    material_values,
    per_particle,
    presence,
    radii,
    with_weights,
)
from jmpm.integrators.status import C_NOT_POSITIVE, CG_NOT_CONVERGED, step_status
from jmpm.kernels.fusion import materialise, parts, small_sum
from jmpm.kernels.grid import locate
from jmpm.kernels.pytree import pytree
from jmpm.kernels.shape import cell_gradients, cell_values, support
from jmpm.kernels.transfer import (
    cells_at_pieces,
    gather_from_nodes,
    internal_force,
    interpolate,
    interpolate_gradient,
    interpolate_with_gradient,
    mass_and_momentum,
    pieces_to_cells,
    scatter_to_nodes,
    spread,
)
from jmpm.laws import kinematics as mat
from jmpm.laws.base import MixedLaw, at_rest_ratio, particle_axes, update_particles
from jmpm.solvers.pressure import (
    PressureSystem,
    apply_G,
    apply_GT,
    cell_offsets,
    face_radii,
    solve_pressure,
    transmissibilities,
)


@pytree
class State:
    """Solver state between steps.

    Particle arrays (suffix _p), nodal (_I), cell (_E), tracer (_t):
        u_p: (n_p, 2) displacement from the initial position [m] (kept apart from the position so
            float32 still resolves a step's motion).
        v_p: (n_p, 2) velocity [m/s].
        sigma_p: (n_p, 4) effective stress (xx, yy, xy, zz) [kPa], tension positive.
        p_p: (n_p,) excess pore pressure [kPa], compression positive.
        vol_p: (n_p,) volume [m2 per unit thickness].
        F_p: (n_p, 2, 2) deformation gradient dx/dX [-] (its determinant is vol_p / vol0_p; the
            GIMP domain follows it).
        a_I: (n_nodes, 2) nodal acceleration of the last step [m/s2] (Newmark).
        p_E: (n_cells,) last cell pressure [kPa].
        dp_E: (n_cells,) last step's pressure change [kPa] (warm start of the next solve).
        zeta_E: (n_cells,) last step's change of each cell's fluid content, G^T du + S dp [m2]
            (the implicit integrator's BDF2; zeros for the explicit one).
        u_t: (n_t, 2) tracer displacement [m].
        boundary: {name: state} of each boundary contribution (`jmpm.boundary.base.Boundary.init`;
            the rigid footings' under "footings", `jmpm.boundary.footing`).
        newton: the implicit integrator's Newton matrix (factorised) and last increments
            (`jmpm.integrators.implicit.initial_newton`; {} for the explicit one): kept from step to step while
            it still converges.
        law: the constitutive law's per-particle state (`jmpm.constitutive`; {} for linear elasticity).
        step: int32 steps taken.  status: int32 failure bits.  max_residual: largest measured
            relative CG residual so far.  cg_iterations: int32 CG iterations summed over all
            steps; max_cg_iterations: the most in one step.
    """

    u_p: jnp.ndarray
    v_p: jnp.ndarray
    sigma_p: jnp.ndarray
    p_p: jnp.ndarray
    vol_p: jnp.ndarray
    F_p: jnp.ndarray
    a_I: jnp.ndarray
    p_E: jnp.ndarray
    dp_E: jnp.ndarray
    zeta_E: jnp.ndarray
    u_t: jnp.ndarray
    boundary: dict
    newton: dict
    law: dict
    step: jnp.ndarray
    status: jnp.ndarray
    max_residual: jnp.ndarray
    cg_iterations: jnp.ndarray
    max_cg_iterations: jnp.ndarray


def geostatic_stress(params: Params, model: Model) -> jnp.ndarray:
    """(n_p, 4) effective stress at rest under gravity: sigma'_v = -g sum over the materials above of
    (rho, or rho - rho_w below the water table) x their length (`jmpm.discretisation.overburden_lengths`),
    sigma'_h = sigma'_zz = K0 sigma'_v with K0 of the point's material (`at_rest_ratio`: nu / (1 - nu)
    for elastic soil, Jaky's 1 - sin(phi') for Mohr-Coulomb).  Exact equilibrium for horizontal
    layers; sloping ground is not at rest under it."""
    rho = jnp.atleast_1d(params.rho)  # (n_materials,)
    rho_w = params.rho_w if model.water else 0.0
    unit = jnp.stack([rho, rho - rho_w], axis=1)  # (n_materials, 2): above / below the table
    sv = -model.g * jnp.sum(model.overburden_p * unit[None], axis=(1, 2))
    laws = model.law.laws if isinstance(model.law, MixedLaw) else None
    k0 = jnp.stack([at_rest_ratio(laws[model.law.of_material[m]] if laws else model.law, material_values(params, model, m))
                    for m in range(model.n_materials)])[model.material_p]
    return jnp.stack([k0 * sv, sv, jnp.zeros_like(sv), k0 * sv], axis=1)


def initial_stress(params: Params, model: Model) -> jnp.ndarray:
    """(n_p, 4) the effective stress at the start [kPa]: the geostatic one with gravity
    (`geostatic_stress`; a staged body's points: that at their placement), else zero; under a
    surface pressure p (a triaxial cell's, `surface_pressure`), consolidated under p(0): -p(0) I."""
    n_p, dt = model.x0_p.shape[0], model.x0_p.dtype
    sigma = geostatic_stress(params, model).astype(dt) if model.gravity else jnp.zeros((n_p, 4), dt)
    return with_surface_pressure(sigma, surface_pressure(model, jnp.zeros((), dt)), sign=-1.0)


def surface_pressure(model, t):
    """The pressure [kPa] the boundary contributions put on the soil's whole surface at time `t` [s]
    (`jmpm.boundary.base.Boundary.surface_pressure`, their sum), or None where none does."""
    ps = [c.surface_pressure(model, t) for c in model.boundary]
    ps = [p for p in ps if p is not None]
    return functools.reduce(jnp.add, ps) if ps else None


def with_surface_pressure(sigma_p, p, sign=1.0):
    """sigma_p (n_p, 4) (xx, yy, xy, zz) [kPa] with sign x p [kPa] on its normal components (p None:
    sigma_p itself).  The forces of sigma' + p I are those of sigma' under the traction -p n on the
    material's whole surface (divergence theorem, `jmpm.boundary.cell_pressure`)."""
    if p is None:
        return sigma_p
    return sigma_p + (sign * p) * jnp.array([[1.0, 1.0, 0.0, 1.0]], sigma_p.dtype)


def initial_law_state(params: Params, model: Model, sigma) -> dict:
    """The constitutive law's per-particle state at the start, at the stress sigma (n_p, 4) [kPa]."""
    n_p, dt = model.x0_p.shape[0], model.x0_p.dtype
    pp = per_particle(params, model)  # a law's init_state sees each particle's values (scalars for one material)
    if isinstance(model.law, MixedLaw):
        law_state = model.law.init_state(pp, n_p, dt, model.material_p)
    else:
        law_state = model.law.init_state(pp, n_p, dt)
    if hasattr(model.law, "at_rest"):  # a law whose state depends on the initial stress (Cam-Clay's p_c)
        law_state = jax.vmap(model.law.at_rest, (particle_axes(pp, model.layered), 0, 0))(pp, law_state, sigma)
    return law_state


def rest_state(params: Params, model: Model, newton: dict) -> State:
    """At rest, zero excess pressure; with gravity the geostatic effective stress (`geostatic_stress`);
    `newton` the implicit step's solver state (`jmpm.integrators.step.initial_state`)."""
    n_p = model.x0_p.shape[0]
    dt = model.x0_p.dtype
    sigma = initial_stress(params, model)
    law_state = initial_law_state(params, model, sigma)
    return State(
        u_p=jnp.zeros((n_p, 2), dt),
        v_p=jnp.zeros((n_p, 2), dt),
        sigma_p=sigma,
        p_p=jnp.zeros((n_p,), dt),
        vol_p=model.vol0_p,
        F_p=jnp.broadcast_to(jnp.eye(2, dtype=dt), (n_p, 2, 2)),
        a_I=jnp.zeros((model.spec.n_nodes, 2), dt),
        p_E=jnp.zeros((model.spec.n_cells,), dt),
        dp_E=jnp.zeros((model.spec.n_cells,), dt),
        zeta_E=jnp.zeros((model.spec.n_cells,), dt),
        u_t=jnp.zeros_like(model.x0_t),
        boundary={c.name: c.init(model, dt) for c in model.boundary},
        newton=newton,
        law=law_state,
        step=jnp.zeros((), jnp.int32),
        status=jnp.zeros((), jnp.int32),
        max_residual=jnp.zeros((), dt),
        cg_iterations=jnp.zeros((), jnp.int32),
        max_cg_iterations=jnp.zeros((), jnp.int32),
    )


def load_at(model: Model, t) -> jnp.ndarray:
    """Load value of each surface load at time t: (n_loads,) [kPa] (piecewise linear tables, the same
    values as `numpy.interp`; `jmpm.boundary.footing.table_at`)."""
    return table_at(model.load_times, model.load_values, t)


@pytree
class CellFields:
    """What the cell-centred pressure needs from the particles in one step (`cell_fields`)."""

    active_E: jnp.ndarray  # (n_cells,) bool: cells holding material
    V_E: jnp.ndarray  # (n_cells,) material volume [m2] (axisymmetric: [m3/rad], as every quantity below)
    p_n: jnp.ndarray  # (n_cells,) volume-weighted mean particle pressure p^n [kPa]
    G_E: jnp.ndarray  # (n_cells, 4, 2) G_EI [m]
    pore_E: jnp.ndarray  # (n_cells,) pore volume n V_E [m2] (storage S_E = pore_E / Kf)
    faces: object  # `jmpm.solvers.pressure.Faces`, the transmissibilities (k / gamma_w) h / distance


def series_permeability(k):
    """k [m/s] bounded below by `K_FLOOR` for the series mean of a cell's permeability (V / sum v / k;
    an impermeable material, k = 0, stays one)."""
    return jnp.maximum(k, K_FLOOR)


K_FLOOR = 1e-30  # m/s: the smallest permeability in a series mean (k = 0 would divide by zero)


def cell_fields(params, model, state, sup, w_p=None) -> CellFields:
    """Cell sums over the pieces of material in each cell (`jmpm.shape`): its volume V_E, pressure,
    pore volume (the porosity follows the volume, n = 1 - (1 - n0) V0 / V: incompressible grains),
    material centroid (where its drained surface is, `transmissibilities`) and G_EI; one scatter.
    w_p: the points' activation weights (`jmpm.discretisation.activation_weights`; None: all 1): an
    inactive point's volume is not in its cells.  A layered cell's permeability is the volume-weighted
    mean of its pieces' (with stages the series mean, V / sum v / k)."""
    spec = model.spec
    pp = per_particle(params, model)
    w = with_weights(state.vol_p, w_p)[:, None] * sup.frac  # (n_p, P) volume of each piece
    porosity_p = mat.current_porosity(pp.porosity, model.vol0_p, state.vol_p)
    cols = [w[..., None], (w * state.p_p[:, None])[..., None], (w * porosity_p[:, None])[..., None],
            w[..., None] * sup.centre]
    # layers: each cell's permeability is the volume-weighted mean of its material's; with stages the
    # series (harmonic) mean: a placed fill settles into the cells of the clay below it, and a sliver
    # of a drained fill must not drain a clay cell (`series_permeability`)
    series = model.layered and model.activation is not None
    if model.layered:
        cols.append((w * (1.0 / series_permeability(pp.k) if series else pp.k)[:, None])[..., None])
    r_p = radii(model, model.x0_p + state.u_p)
    if r_p is not None:  # axisymmetry: each piece's area V f / r and its centroid (G's hoop term)
        area = w / r_p[:, None]
        cols += [area[..., None], area[..., None] * sup.centre]
    per_cell = materialise(pieces_to_cells(spec, sup, jnp.concatenate(cols, axis=2)), state.step)
    V_E, pv_E, pore_E, cx_E, cy_E, *rest = parts(per_cell, 1)
    k_sum, hoop_cols = (rest[:1], rest[1:]) if model.layered else ([], rest)
    active_E = V_E > 0
    safe_V = jnp.where(active_E, V_E, 1.0)
    p_n = jnp.where(active_E, pv_E / safe_V, 0.0)
    offset_E = cell_offsets(spec, jnp.stack([cx_E, cy_E], axis=1) / safe_V[:, None], active_E)
    G_E = V_E[:, None, None] * cell_gradients(spec, offset_E)  # = sum over the pieces of V f grad N (affine)
    if r_p is not None:
        G_E = G_E + hoop_coupling(spec, active_E, *hoop_cols)
    if series:  # (an empty cell: k = 0)
        k_E = jnp.where(active_E, safe_V / jnp.where(active_E, k_sum[0], 1.0), 0.0)
    else:
        k_E = k_sum[0] / safe_V if model.layered else params.k
    faces = transmissibilities(spec, active_E, model.drained, k_E / (params.rho_w * model.g), offset_E,
                               radius=face_radii(spec) if model.axisymmetric else None, open_walls=model.open_walls,
                               sealed_E=sealed_cells(model, state))
    return CellFields(active_E=active_E, V_E=V_E, p_n=p_n, G_E=G_E, pore_E=pore_E, faces=faces)


def time_after(model, state):
    """The time [s] a state has reached: its steps' sum (uniform: step x dt; graded: the schedule's)."""
    if model.graded:
        return model.t_steps[jnp.maximum(state.step - 1, 0)] * (state.step > 0)
    return state.step.astype(model.x0_p.dtype) * model.dt


def sealed_cells(model, state):
    """(n_cells,) bool: the cells the impermeable boundary bodies fill at the state's time
    (`jmpm.boundary.base.Boundary.sealed_cells`), or None where no contribution seals any."""
    masks = [c.sealed_cells(model, state.boundary[c.name], time_after(model, state)) for c in model.boundary]
    masks = [m for m in masks if m is not None]
    return functools.reduce(jnp.logical_or, masks) if masks else None


def hoop_coupling(spec, active_E, area_E, ax_E, ay_E):
    """The hoop part of G_EI in axisymmetry, (n_cells, 4, 2) [m2/rad]: the divergence's u_r / r
    term, sum over the cell's pieces of (V f / r) N_I e_r = A_E N_I(c_A) e_r, taken at the
    centroid c_A of the material's area A_E [m2] (first moments ax_E, ay_E [m3]; exact where the
    pieces' local coordinates are uncorrelated, as for a regular n x n arrangement)."""
    safe_A = jnp.where(active_E, area_E, 1.0)
    offset_A = cell_offsets(spec, jnp.stack([ax_E, ay_E], axis=1) / safe_A[:, None], active_E)
    radial = (area_E[:, None] * cell_values(offset_A))[:, :, None]
    return radial * jnp.array([1.0, 0.0], radial.dtype)[None, None, :]


def _pressure_and_acceleration(params, model, gamma, state, sup, minv_I, f_I, v_star, constraints=(), w_p=None,
                               damp=None):
    """Steps 3-4: cell pressure p^n from the particles (`cell_fields`), the Schur system for
    p^{n+1}, the nodal force f + G p (the acceleration is M^-1 times it; with the boundary
    contributions' `constraints` on the accelerations (`jmpm.boundary.base.Boundary.constraint`)
    projected on them, in the system as after it).  Constraints with free parameters (a
    force-controlled footing's rate) have them solved with the pressure (`_free_parameters`).  `damp`
    (`_local_damping`): the local damping's force from the mixture's force f + G p^n, added to f first.

    Returns (p_E, dp_E, force_I, rel_res, bits, iterations, free): free = (theta (n_free,) the free
    parameters, their pressure responses (n_free, n_cells) or None without free parameters)."""
    spec, dt = model.spec, model.dt
    cf = cell_fields(params, model, state, sup, w_p)
    p_n, G_E, active_E = cf.p_n, cf.G_E, cf.active_E
    if damp is not None:
        f_I = f_I + damp(f_I + apply_G(spec, G_E, p_n))
    # the water's inertia term k/g (<= 1e-6 s against gamma dt ~ 1e-3 s) with the largest permeability
    # of the scene, so that the system stays symmetric (exact for one material)
    c = gamma * dt - jnp.max(params.k) / model.g
    system = PressureSystem(
        G_E=G_E,
        minv_I=minv_I,
        storage_over_dt=cf.pore_E / (params.Kf * dt),
        faces=cf.faces,
        active_E=active_E,
        c=c,
        constraints=constraints,
    )
    sizes = _free_sizes(constraints)
    accel_f, _ = _constrain(spec, constraints, minv_I, minv_I * f_I, _split_free(sizes, jnp.zeros((sum(sizes),), f_I.dtype)))
    rhs = system.storage_over_dt * p_n - apply_GT(spec, G_E, v_star + c * accel_f)
    rhs = jnp.where(active_E, rhs, 0.0)
    solver = model.pressure_solver

    def solve(b, guess, delta_guess):
        return solve_pressure(spec, system, b, guess, solver.tol, model.cg_maxiter, delta_guess, solver.preconditioner)

    p_E, rel_res, converged, iterations = solve(rhs, p_n, state.dp_E)
    free = (jnp.zeros((0,), f_I.dtype), None)
    if sum(sizes):  # the pressure's response to each free parameter (warm-started at the last step's), theta
        guesses = _free_responses(constraints, sizes, p_E)
        responses = []
        for k in range(sum(sizes)):
            d_a = _free_direction(spec, constraints, sizes, minv_I, minv_I * f_I, k)
            q_k, res_k, conv_k, it_k = solve(jnp.where(active_E, -c * apply_GT(spec, G_E, d_a), 0.0),
                                             jnp.zeros_like(p_E), guesses[k])
            responses.append(q_k)
            rel_res, converged, iterations = jnp.maximum(rel_res, res_k), converged & conv_k, iterations + it_k
        theta, p_E = _free_parameters(spec, constraints, minv_I, f_I, (G_E, p_E, jnp.stack(responses)))
        free = (theta, jnp.stack(responses))
    force_I = f_I + apply_G(spec, G_E, p_E)
    bits = jnp.where(converged, 0, CG_NOT_CONVERGED) | jnp.where(c > 0, 0, C_NOT_POSITIVE)
    return p_E, p_E - p_n, force_I, rel_res, bits, iterations, free


def _free_sizes(constraints) -> tuple[int, ...]:
    """How many free parameters each constraint has (``n_free``, static; 0 where it has none)."""
    return tuple(int(getattr(con, "n_free", 0)) for con in constraints)


def _split_free(sizes, theta, responses=None) -> list:
    """The flat vector of free parameters theta (and their pressure responses (n_free, n_cells), or
    None) as each constraint's piece: (theta_c, responses_c), None for a constraint without."""
    pieces, i = [], 0
    for n in sizes:
        pieces.append((theta[i:i + n], None if responses is None else responses[i:i + n]) if n else None)
        i += n
    return pieces


def _free_responses(constraints, sizes, p_E) -> list:
    """The warm starts of the pressure responses (`_pressure_and_acceleration`): each free
    parameter's (n_cells,), its constraint's ``responses`` of the step before where it keeps them."""
    guesses = []
    for con, n in zip(constraints, sizes):
        kept = getattr(con, "responses", None)
        guesses += [jnp.zeros_like(p_E) if kept is None else kept[k] for k in range(n)]
    return guesses


def _constrain(spec, constraints, minv_I, a_I, free):
    """a_I (n_nodes, 2) taken through each constraint in turn (`Boundary.constraint`'s
    ``accelerations``, with its free parameters where it has them, `_split_free`): (a_I, [multipliers])."""
    multipliers = []
    for con, piece in zip(constraints, free):
        a_I, m = con.accelerations(spec, minv_I, a_I) if piece is None else con.accelerations(spec, minv_I, a_I, piece)
        multipliers.append(m)
    return a_I, multipliers


def _free_direction(spec, constraints, sizes, minv_I, a_I, k):
    """d a / d theta_k (n_nodes, 2): how the constrained accelerations change with the k-th free
    parameter (the constraints are affine in them: exact, whatever theta)."""
    zero = jnp.zeros((sum(sizes),), a_I.dtype)
    return jax.jvp(lambda th: _constrain(spec, constraints, minv_I, a_I, _split_free(sizes, th))[0], (zero,),
                   (zero.at[k].set(1.0),))[1]


def _free_parameters(spec, constraints, minv_I, f_I, pressure=None):
    """The constraints' free parameters theta (n_free,) that meet their equations (``balance``, e.g. a
    force-controlled footing's reaction equal to its force), and the pressure they give.

    Everything is affine in theta: the accelerations a(theta) = C(M^-1 (f + G p(theta)), theta), with
    p(theta) = p_0 + sum_k theta_k q_k (`pressure` = (G_E, p_0, q (n_free, n_cells)): the pressure
    solved at theta = 0 and its responses, A q_k = -c G^T d a / d theta_k; None without pore water),
    the multipliers and the equations r(theta); one Newton step r(0) + J theta = 0 (J by forward
    mode) solves them exactly.

    Returns (theta, p (n_cells,) or None)."""
    sizes = _free_sizes(constraints)

    def pressure_at(theta):
        return None if pressure is None else pressure[1] + theta @ pressure[2]

    def residual(theta):
        force = f_I if pressure is None else f_I + apply_G(spec, pressure[0], pressure_at(theta))
        pieces = _split_free(sizes, theta)
        _, multipliers = _constrain(spec, constraints, minv_I, minv_I * force, pieces)
        return jnp.concatenate([con.balance(m, piece[0]) for con, m, piece in zip(constraints, multipliers, pieces)
                                if piece is not None])

    zero = jnp.zeros((sum(sizes),), f_I.dtype)
    theta = jnp.linalg.solve(jax.jacfwd(residual)(zero), -residual(zero))
    return theta, pressure_at(theta)


def point_weights(params, model, pp, x_p, w_p=None):
    """(n_p,) vertical weight of each point [kN/m] where it differs from point to point (layers, a
    water table): buoyant below the water table, the full weight above it and of a dry soil (at the
    points' current positions); None where the unit weight is uniform (`weight_force` takes it from
    the nodal mass; with stages always, scaled by the points' activation weights w_p)."""
    if model.layered or (model.water and model.water_table is not None) or w_p is not None:
        wet = 0.0
        if model.water:
            wet = 1.0 if model.water_table is None else (x_p[:, 1] < model.water_table).astype(x_p.dtype)
        return -model.g * with_weights(model.vol0_p, w_p) * (pp.rho - wet * params.rho_w)
    return None


def weight_force(params, model, pp, x_p, sup, m_true, w_p=None) -> jnp.ndarray:
    """(n_nodes,) vertical nodal weight [kN/m]: buoyant below the water table, the full weight above
    it and of a dry soil (at the particles' current positions): the point weights (`point_weights`)
    spread with the support `sup`, or for a uniform unit weight the nodal mass m_true's (w_p: the
    points' activation weights, already in m_true)."""
    weight_p = point_weights(params, model, pp, x_p, w_p)
    if weight_p is not None:
        return spread(model.spec, sup, weight_p[:, None])[:, 0]
    return -(1.0 - params.rho_w / params.rho) * model.g * m_true if model.water else -model.g * m_true


def tracer_loads(model, state, t):
    """The tracers (loads, gauges, sensors) on the grid and the surface loads' force on each at time t:
    (nodes (n_t, 4), N (n_t, 4), outside (n_t,), force (n_t, 2) [kN/m] or None without loads)."""
    x_t = model.x0_t + state.u_t
    cell_t, N_t, _, out_t = locate(model.spec, x_t)
    force_t = None
    if model.has_loads:
        force_t = jnp.sum(load_at(model, t)[:, None, None] * model.load_dir_t, axis=0)
    return model.cell_nodes[cell_t], N_t, out_t, force_t


def cell_mean(spec, sup, weight_p, value_p, norm_p=None):
    """sum weight value / sum norm (norm: the weight by default) over the material in each cell,
    taken back to each point with its pieces' fractions: (n_p,) (the averaging of B-bar)."""
    norm_p = weight_p if norm_p is None else norm_p
    rows = jnp.stack([norm_p[:, None] * sup.frac, (weight_p * value_p)[:, None] * sup.frac], axis=2)
    sums = pieces_to_cells(spec, sup, rows)
    mean_E = jnp.where(sums[:, 0] > 0, sums[:, 1] / jnp.where(sums[:, 0] > 0, sums[:, 0], 1.0), 0.0)
    return small_sum(sup.frac * cells_at_pieces(spec, sup, mean_E), 1)


def cell_averaged_volumetric(spec, sup, vol0_p, grad_p, hoop_p=None):
    """B-bar: ``grad_p`` (n_p, 2, 2) with its trace replaced by its mean over the material of the
    cells the point's pieces lie in (`cell_mean`, weighted by the points' initial volumes V0, the
    reference configuration's quadrature weights: a point stretched far beyond its domain, which
    GIMP caps at a cell, does not outweigh its neighbours); the deviatoric part is the point's own.
    The step also moves the points' deformation gradients and volumes with it, so that a point's
    volume follows the strain its stress has seen (its own volumetric strain within a cell is
    otherwise free: a mode without stress, along which points swell and shrink).

    Axisymmetric (``hoop_p`` (n_p,), the hoop strain du_r / r [-]): the volumetric strain is the
    trace of all three normal strains, the mean of the per-radian volumes' change (V0 holds r), and
    each of them takes a third of the correction (Hughes 1980's axisymmetric B-bar).

    Returns (grad_p, hoop_p) (hoop_p None in plane strain)."""
    ev = grad_p[:, 0, 0] + grad_p[:, 1, 1]
    if hoop_p is not None:
        ev = ev + hoop_p
    d = (cell_mean(spec, sup, vol0_p, ev) - ev) / (2.0 if hoop_p is None else 3.0)  # each normal strain's share
    return grad_p + d[:, None, None] * jnp.eye(2, dtype=grad_p.dtype)[None], None if hoop_p is None else hoop_p + d


def point_strain(model, sup, vol0_p, grad_p, du_p=None, r_p=None):
    """The strain increment the points' kinematics and laws see: the in-plane gradient (n_p, 2, 2)
    and, in axisymmetry (``r_p`` (n_p,) the points' radii [m], ``du_p`` (n_p, 2) their displacement
    increments [m]), the hoop strain du_r / r (n_p,) (None in plane strain); B-bar's cell-averaged
    volumetric part where the scene asks for it (`cell_averaged_volumetric`).  Returns (grad, hoop)."""
    hoop = None if r_p is None else du_p[:, 0] / r_p
    if model.anti_locking == "bbar":
        grad_p, hoop = cell_averaged_volumetric(model.spec, sup, vol0_p, grad_p, hoop)
    return grad_p, hoop


def law_strain(grad_p, hoop_p):
    """The gradient a law receives: the in-plane (n_p, 2, 2), or (n_p, 3, 3) with the hoop strain
    ``hoop_p`` (n_p,) at [2, 2] in axisymmetry (`jmpm.laws.kinematics.with_hoop`)."""
    return grad_p if hoop_p is None else mat.with_hoop(grad_p, hoop_p)


def cell_averaged_mean_stress(spec, sup, vol0_p, vol_p, sigma_p, axisymmetric=False):
    """The stress that B-bar's nodal forces are built from, its transpose: ``sigma_p`` (n_p, 4) with
    its in-plane mean m = (sigma_xx + sigma_yy) / 2 replaced by (V0_p / V_p) x the cells' sum of
    V m over their sum of V0 (`cell_mean`), the deviator the point's own.  With it the forces are
    the derivative of the internal work sum_p V_p sigma_p : eps_bar(du) of the B-bar strain
    (`cell_averaged_volumetric`); forces from the points' own stresses are not, and where the mean
    stress differs from point to point in a cell (dilatant Mohr-Coulomb flow by a footing edge,
    apex returns) such a step gains energy and blows up (c-phi Prandtl, measured).

    ``axisymmetric``: the mean of all three normal stresses, (sigma_rr + sigma_zz + sigma_tt) / 3
    (the hoop stress in the zz slot), the transpose of the axisymmetric B-bar strain."""
    m = sigma_p[:, 0] + sigma_p[:, 1]
    if axisymmetric:
        m = m + sigma_p[:, 3]
    m_hat = (vol0_p / vol_p) * cell_mean(spec, sup, vol_p, m, norm_p=vol0_p)
    normal = [1.0, 1.0, 0.0, 1.0 if axisymmetric else 0.0]  # the stresses that share the mean
    return sigma_p + ((m_hat - m) / sum(normal))[:, None] * jnp.array(normal, sigma_p.dtype)[None]


def _nodal_mass_and_velocity(model, pp, state, sup, w_p=None):
    """Particles to grid: the lumped nodal mass and the nodal velocity v^n.

    Returns (m_true, m_I, minv_I, v_I, a_n): the nodal mass sum_p S_Ip m_p (n_nodes,) [Mg], the mass
    the step uses (at least the node's even share of its cells' mass) (n_nodes,) [Mg], the inverse
    mass on the free components (0 on fixed or massless ones) (n_nodes, 2) [1/Mg], the velocity v^n
    (n_nodes, 2) [m/s] and the last step's acceleration a^n on the free components (n_nodes, 2) [m/s2].
    w_p: the points' activation weights (None: all 1).
    """
    spec = model.spec
    # m_I = sum_p S_Ip rho_p V0_p, (m v)_I = sum_p S_Ip m_p v_p, v_I = (m v)_I / m_I
    # scatter outputs go into memory (`materialise`): in reverse mode their cotangents, gathered back
    # to the points, are then read from memory instead of being recomputed for every gathered element
    m_true, mv_I, floor_I = materialise(mass_and_momentum(spec, sup, pp.rho * with_weights(model.vol0_p, w_p), state.v_p),
                                        state.step)
    # a node at a moving surface over a sliver of material gets a mass ~ (fill)^2 but a stiffness ~ fill:
    # its explicit step would be unstable; it takes at least an even share of its cells' mass (equal
    # to its own mass where the cells are evenly filled, so the interior is untouched)
    m_I = jnp.maximum(m_true, floor_I)
    has_mass = m_I > 0
    safe_m = jnp.where(has_mass, m_I, 1.0)
    free_I = model.free_I * has_mass[:, None].astype(m_I.dtype)
    minv_I = free_I / safe_m[:, None]
    v_I = minv_I * mv_I
    a_n = free_I * state.a_I
    return m_true, m_I, minv_I, v_I, a_n


def _held_still(model, state, minv_I, v_I, a_n):
    """The node components the boundary contributions hold still this step (`Boundary.hold`, a rough
    footing's nearer nodes) take no motion: (minv_I, v_I, a_n), each (n_nodes, 2), 0 there."""
    boundary, b_state = model.boundary, state.boundary
    holds = [h for c in boundary if (h := c.hold(model, b_state[c.name])) is not None]
    if holds:  # M^-1 = v = a^n = 0 on the held components
        hold = functools.reduce(jnp.logical_or, holds)
        minv_I = jnp.where(hold, 0.0, minv_I)
        v_I = jnp.where(hold, 0.0, v_I)
        a_n = jnp.where(hold, 0.0, a_n)
    return minv_I, v_I, a_n


def _internal_force_at_predictor(integrator, params, model, state, sup, pp, x_p, v_I, a_n, w_p=None):
    """The nodal internal force of the effective stress at the Newmark predictor displacement, with
    the point weights where they differ from point to point (`point_weights`).

    Returns (du_pred, f_I, weight_p): the predictor displacement (n_nodes, 2) [m], the force
    (n_nodes, 2) [kN/m] and the point weights (n_p,) [kN/m] that it holds (None: none in it); w_p
    the points' activation weights (None: all 1), on their stress's force and weight.
    """
    spec, dt, beta = model.spec, model.dt, integrator.beta
    # du* = dt v^n + dt^2 (1/2 - beta) a^n;  f_I = -sum_p V_p sigma'(grad du*) . grad S_Ip (+ S_Ip W_p)
    du_pred = dt * v_I + dt**2 * (0.5 - beta) * a_n
    # the gathered gradient into memory once: every entry of what follows reads all four of its
    # entries, each a sum over the point's nodes (`jmpm._fusion`)
    grad_pred = materialise(interpolate_gradient(spec, sup, materialise(du_pred, state.step)), state.step)
    r_p = radii(model, x_p)  # axisymmetry: the hoop strain du_r / r of the predictor too
    grad_pred, hoop = point_strain(model, sup, model.vol0_p, grad_pred,
                                   None if r_p is None else interpolate(spec, sup, du_pred), r_p)
    grad_pred = mat.midpoint_gradient(law_strain(grad_pred, hoop))
    _, sigma_pred = update_particles(model.law, pp, state.law, state.sigma_p, grad_pred, dt, model.layered)  # trial
    if model.anti_locking == "bbar":  # the forces of the B-bar strain: its transpose
        sigma_pred = cell_averaged_mean_stress(spec, sup, model.vol0_p, state.vol_p, sigma_pred, r_p is not None)
    # gravity: buoyant weight below the water table, the full weight above it and of a dry soil; a
    # weight that differs from point to point (layers, a water table) in the force rows' scatter
    weight_p = point_weights(params, model, pp, x_p, w_p) if model.gravity else None
    # a surface pressure (a triaxial cell's) at t^{n+1}: the forces of the stress it adds
    sigma_pred = with_surface_pressure(sigma_pred, surface_pressure(model, (state.step + 1).astype(x_p.dtype) * dt))
    f_I = internal_force(spec, sup, with_weights(state.vol_p, w_p), materialise(sigma_pred, state.step), weight_p,
                         radius_p=r_p)
    return du_pred, f_I, weight_p


def _external_forces(params, model, state, sup, pp, x_p, m_true, weight_p, du_pred, f_I):
    """`f_I` (n_nodes, 2) [kN/m] plus the external forces at t^{n+1}: the surface loads on the
    tracers, the weight from the nodal mass where the unit weight is uniform, the boundary
    contributions' forces (`Boundary.force`).

    Returns (f_I, tracers): the force and the tracers on the grid, (nodes (n_t, 4), N (n_t, 4),
    outside (n_t,)) (`tracer_loads`).
    """
    spec, dt = model.spec, model.dt
    # f_I += sum_t N_It q_t(t^{n+1}) + (uniform unit weight) m_I (1 - rho_w / rho) g + sum_c f_c(t^{n+1}, du*)
    t_next = (state.step + 1).astype(x_p.dtype) * dt
    nodes_t, N_t, out_t, force_t = tracer_loads(model, state, t_next)
    if model.has_loads:
        f_I = f_I + scatter_to_nodes(spec.n_nodes, nodes_t, N_t[:, :, None] * force_t[:, None, :])
    f_I = materialise(f_I, state.step)
    if model.gravity and weight_p is None:  # a uniform unit weight: the nodal mass's
        f_I = f_I + weight_force(params, model, pp, x_p, sup, m_true)[:, None] * jnp.array([0.0, 1.0], f_I.dtype)[None, :]
    b_state = state.boundary
    for c in model.boundary:  # the boundary's nodal forces at t^{n+1}
        f_c = c.force(model, b_state[c.name], t_next, du_pred)
        if f_c is not None:
            f_I = f_I + f_c
    return f_I, (nodes_t, N_t, out_t)


def _boundary_constraints(integrator, model, state, m_I, v_I, a_n):
    """The boundary contributions' constraints on the nodal accelerations (`Boundary.constraint`; a
    rigid footing's base pairs: the soil at its base moves with it), kept in the pressure solve too.

    Returns (asked, constraints): {name: (constraint or None, what its update reads)} of every
    contribution, and the tuple of the constraints that are not None.
    """
    b_state = state.boundary
    # N a = b for each constraint: a <- a + M^-1 N^T lam meets it (after the solve, `_constrained_accelerations`)
    motion = Motion(step=state.step, m_I=m_I, v_I=v_I, a_n=a_n, dt=model.dt, beta=integrator.beta)
    asked = {c.name: c.constraint(model, b_state[c.name], motion) for c in model.boundary}
    constraints = tuple(con for con, _ in asked.values() if con is not None)
    return asked, constraints


def _local_damping(alpha, spec, m_I, minv_I, v_I, constraints):
    """Local (non-viscous) damping as a function of the nodal force that measures the imbalance:
    damp(f_total) = -alpha |f_u| sign(v), f_u the part of f_total the constraints leave unbalanced,
    f + M (P - I) M^-1 f (`change`, P the projection on each constraint's homogeneous form), added to
    the skeleton's force.  A node a constraint drives (a footing's base pair) has its reaction in f,
    which the damping must not scale: it would add alpha times the reaction to the footing's force.
    Away from constraints f_u = f_total.

    f_total is the mixture's force: the skeleton's f plus the pore pressure's G p at the step's start
    (`_pressure_and_acceleration`); in a saturated body loaded faster than it drains the water
    carries the load, and a damping that saw the skeleton's force alone would leave the body's
    undrained vibration (a plate on a saturated specimen ringing after its ramp) undamped."""

    def damp(f_total):
        unbalanced = f_total
        for con in constraints:
            unbalanced = unbalanced + m_I[:, None] * con.change(spec, minv_I, f_total)
        return -alpha * jnp.abs(unbalanced) * jnp.sign(v_I)

    return damp


def _pressure_solve(integrator, params, model, state, sup, minv_I, f_I, v_star, constraints, w_p=None, damp=None):
    """Steps 3-4 with pore water (`_pressure_and_acceleration`: the cell pressure p^n, the Schur
    system for p^{n+1}, the nodal force f + G p); a dry or drained-phase scene keeps its pressures.

    Returns (p_E, dp_E, force_I, rel_res, solve_bits, iterations, free): p^{n+1} and p^{n+1} - p^n
    (n_cells,) [kPa], the force (n_nodes, 2) [kN/m], the CG's relative residual, its status bits
    (CG_NOT_CONVERGED, C_NOT_POSITIVE), its int32 iteration count (all solves) and the constraints'
    free parameters with their pressure responses (`_pressure_and_acceleration`, `_free_parameters`).
    """
    if model.water and not model.drained_phase:
        # (c G^T M^-1 G + S/dt - L) p^{n+1} = S/dt p^n - G^T (v* + c M^-1 f);  force = f + G p^{n+1}
        return _pressure_and_acceleration(params, model, integrator.gamma, state, sup, minv_I, f_I, v_star, constraints,
                                          w_p, damp)
    if damp is not None:
        f_I = f_I + damp(f_I)
    # dry: no pore water, nothing to solve (the constraints' free parameters from the forces alone)
    p_E, dp_E, force_I = state.p_E, state.dp_E, f_I
    rel_res, solve_bits, iterations = jnp.zeros((), f_I.dtype), 0, jnp.zeros((), jnp.int32)
    free = (jnp.zeros((0,), f_I.dtype), None)
    if sum(_free_sizes(constraints)):
        free = (_free_parameters(model.spec, constraints, minv_I, f_I)[0], None)
    return p_E, dp_E, force_I, rel_res, solve_bits, iterations, free


def _constrained_accelerations(model, asked, minv_I, force_I, free):
    """The nodal accelerations a (n_nodes, 2) [m/s2] and the constraints' multipliers {name: ...}
    (a footing's push) of the contributions that constrain them, with their free parameters and
    responses `free` (`_pressure_solve`)."""
    # a = M^-1 (f + G p), then a + M^-1 N^T lam on each constraint (lam: its multipliers)
    names = [name for name, (con, _) in asked.items() if con is not None]
    constraints = tuple(asked[name][0] for name in names)
    pieces = _split_free(_free_sizes(constraints), *free)
    a_I, found = _constrain(model.spec, constraints, minv_I, minv_I * force_I, pieces)
    return a_I, dict(zip(names, found))


def _newmark_corrector(integrator, model, v_star, v_I, a_n, a_I):
    """Step 5, the Newmark update on the grid: v^{n+1} and the displacement increment du, each
    (n_nodes, 2) [m/s], [m]."""
    dt, beta, gamma = model.dt, integrator.beta, integrator.gamma
    # v^{n+1} = v* + gamma dt a;  du = dt v^n + dt^2 ((1/2 - beta) a^n + beta a)
    v_new = v_star + gamma * dt * a_I
    du_I = dt * v_I + dt**2 * ((0.5 - beta) * a_n + beta * a_I)
    return v_new, du_I


def _particle_update(integrator, model, state, sup, pp, v_new, v_I, du_I):
    """Steps 6-7, grid to particles: one gather of (v^{n+1}, v^n, du) with its gradient, the law's
    stress at the increment's mid-step gradient, the Jaumann rotation, the deformation gradient, the
    FLIP/PIC velocity and the displacement.

    Returns (law_state, sigma_new, det_F, F_p, v_p, u_p): the law's state, sigma' (n_p, 4) [kPa],
    det(1 + grad du) (n_p,) [-] (axisymmetric: times the hoop stretch 1 + du_r / r, the ratio of
    the per-radian volumes), F (n_p, 2, 2) [-] (in-plane), v (n_p, 2) [m/s], u (n_p, 2) [m].
    """
    spec, dt = model.spec, model.dt
    # sigma^{n+1} = sigma'(grad du_mid) + W sigma - sigma W;  F^{n+1} = (1 + grad du) F;
    # v_p = v_pic + flip (v_p^n - v^n(x_p));  u_p += du(x_p)
    vals, grads = materialise(interpolate_with_gradient(
        spec, sup, materialise(jnp.concatenate([v_new, v_I, du_I], axis=1), state.step)), state.step)
    # (one split each: its transpose is one concatenation, `jmpm.kernels.fusion.parts`)
    v_pic, v_old, du_p = jax.lax.split(vals, (2, 2, 2), axis=1)
    grad_du = jax.lax.split(grads, (4, 2), axis=1)[1]
    # axisymmetry: the law sees the hoop strain du_r / r too, and the volume (per radian) its stretch;
    # B-bar: the points' kinematics follow the strain their stress sees
    r_p = radii(model, model.x0_p + state.u_p)
    grad_du, hoop = point_strain(model, sup, model.vol0_p, grad_du, du_p, r_p)
    # the increment's gradient on the mid-step configuration (Hughes and Winget): its symmetric part
    # sums to the logarithmic strain over a path, however large or oscillating
    grad_mid = mat.midpoint_gradient(law_strain(grad_du, hoop))
    law_state, sigma_law = update_particles(model.law, pp, state.law, state.sigma_p, grad_mid, dt, model.layered)
    spin = jax.vmap(mat.jaumann_rotation)(state.sigma_p, grad_mid)
    sigma_new = sigma_law + spin  # the objective (Jaumann) rate: rotate the stress with the spin
    det_F = (1 + grad_du[:, 0, 0]) * (1 + grad_du[:, 1, 1]) - grad_du[:, 0, 1] * grad_du[:, 1, 0]
    if hoop is not None:
        det_F = det_F * (1 + hoop)
    F_p = state.F_p + mat.matmul2(grad_du, state.F_p)
    v_p = v_pic + integrator.flip * (state.v_p - v_old)
    u_p = state.u_p + du_p
    return law_state, sigma_new, det_F, F_p, v_p, u_p


def _particle_pressure(model, state, sup, p_E, dp_E):
    """Step 8: each particle's pressure p_p (n_p,) [kPa] from its cells' new pressures."""
    spec = model.spec
    if sup.n_pieces == 1:  # a point lies in one cell: it takes that cell's pressure, p_p = p_E
        return cells_at_pieces(spec, sup, p_E)[:, 0]
    # it spans several: it takes their change, p_p += sum_pieces f dp_E (resampling the values would
    # diffuse them every step)
    return state.p_p + small_sum(sup.frac * cells_at_pieces(spec, sup, dp_E), 1)


def _boundary_update(model, state, asked, multipliers, du_I):
    """Each boundary contribution's state after the step (`Boundary.explicit_update`, from its
    constraint's multipliers and du (n_nodes, 2) [m]): {name: state}."""
    b_state = state.boundary
    return {c.name: c.explicit_update(model, b_state[c.name], asked[c.name][1], multipliers.get(c.name), du_I)
            for c in model.boundary}


@jax.named_call
def explicit_step(integrator, params: Params, model: Model, state: State) -> State:
    """Advance one step of the paper's scheme (`jmpm.Explicit`): explicit
    effective stress at the Newmark predictor, implicit pore pressure (the theory pages: docs/theory/up-scheme.md).

    Particle-grid transfers are fused: one scatter for the nodal mass and momentum, one for the
    cell sums (volume, pressure, pore volume, centroid; G_EI follows from the centroid), one for
    all nodal forces, and one gather for everything the particles read back; cell-node operators
    are shifted copies on the structured grid.

    Args:
        params: resolved material parameters (every field an array; see `Params.resolve`).
        model: the discretised scene.
        state: the state at t^n.

    Returns:
        The state at t^{n+1} = t^n + dt.
    """
    spec, dt, gamma = model.spec, model.dt, integrator.gamma

    # 1. particles -> grid: mass and momentum on the nodes (and volume, pressure and G on the cells)
    x_p = model.x0_p + state.u_p
    sup = support(model.shape_functions, spec, x_p, state.F_p, *gimp_volumes(model, x_p, state.vol_p), token=state.step)
    pp = per_particle(params, model)  # each particle's material values (the same scalars for one material)
    # staged construction: each point's share of mass, weight, stress force and cell volume at t^{n+1}
    # (mass and pore space from the stage's start, `presence`; weight and stress force ramped in)
    w_p = activation_weights(model, (state.step + 1).astype(x_p.dtype) * dt)
    m_true, m_I, minv_I, v_I, a_n = _nodal_mass_and_velocity(model, pp, state, sup, presence(w_p))
    minv_I, v_I, a_n = _held_still(model, state, minv_I, v_I, a_n)

    # 2. forces with the effective stress at the Newmark predictor (loads and gravity if the scene has them)
    du_pred, f_I, weight_p = _internal_force_at_predictor(integrator, params, model, state, sup, pp, x_p, v_I, a_n,
                                                          w_p)
    f_I, (nodes_t, N_t, out_t) = _external_forces(params, model, state, sup, pp, x_p, m_true, weight_p, du_pred, f_I)

    # 3.-4. the grid solve: Newmark predictor v* = v^n + (1 - gamma) dt a^n, the boundary's
    # constraints, the Schur pressure system, the accelerations projected on the constraints
    v_star = v_I + (1 - gamma) * dt * a_n
    asked, constraints = _boundary_constraints(integrator, model, state, m_I, v_I, a_n)
    damp = _local_damping(integrator.damping, spec, m_I, minv_I, v_I, constraints) if integrator.damping > 0 else None
    p_E, dp_E, force_I, rel_res, solve_bits, iterations, free = _pressure_solve(
        integrator, params, model, state, sup, minv_I, f_I, v_star, constraints, presence(w_p), damp)
    a_I, multipliers = _constrained_accelerations(model, asked, minv_I, force_I, free)

    # 5. Newmark update on the grid
    v_new, du_I = _newmark_corrector(integrator, model, v_star, v_I, a_n, a_I)

    # 6.-7. grid -> particles: strain, stress, deformation gradient, velocity, displacement
    law_state, sigma_new, det_F, F_p, v_p, u_p = _particle_update(integrator, model, state, sup, pp, v_new, v_I, du_I)

    # 8. pressures back to the particles, tracers follow the grid motion (u_t += sum_I N_It du_I)
    p_p = _particle_pressure(model, state, sup, p_E, dp_E)
    u_t = state.u_t + gather_from_nodes(nodes_t, N_t, du_I)
    b_new = _boundary_update(model, state, asked, multipliers, du_I)

    status = step_status(state.status, u_p, p_E, det_F, jnp.any(sup.outside) | jnp.any(out_t), solve_bits)
    return State(
        u_p=u_p,
        v_p=v_p,
        sigma_p=sigma_new,
        p_p=p_p,
        vol_p=state.vol_p * det_F,
        F_p=F_p,
        a_I=a_I,
        p_E=p_E,
        dp_E=dp_E,
        zeta_E=state.zeta_E,
        u_t=u_t,
        boundary=b_new,
        newton=state.newton,
        law=law_state,
        step=state.step + 1,
        status=status,
        max_residual=jnp.maximum(state.max_residual, jnp.where(jnp.isfinite(rel_res), rel_res, jnp.inf)),
        cg_iterations=state.cg_iterations + iterations,
        max_cg_iterations=jnp.maximum(state.max_cg_iterations, iterations),
    )
