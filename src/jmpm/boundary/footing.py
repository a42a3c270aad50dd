"""Rigid footings: the soil under the base moved with the footing, and the force it takes.

A `jmpm.RigidFooting` moves the soil under it through the grid nodes of the cell its base is in
now (y_base = y_0 - settlement, at the fraction xi between the cell's lower node row and its upper
one): in each of its columns the two nodes of that cell move so that the displacement increment
interpolated at the base is the footing's, xi du_u + (1 - xi) du_l = -ds (vertically; under a rough
footing also xi du_u + (1 - xi) du_l = 0 horizontally: the base does not slide, wherever it is in
its cell), and the footing's force on them is one push
lambda per column at the base, spread as the base's interpolation weights (xi lambda on the upper
node, (1 - xi) lambda on the lower): the Lagrange multiplier of that constraint.  The explicit step
solves it per column (`base_pairs`, `pair_accelerations`), in its pressure solve too (the
accelerations there projected on the constraints, `jmpm.solvers.pressure.PressureSystem.constraints`), and
under force control solves for the footing's rate within the step too, so that the reaction is the force
(`BasePairs`: no numerical mass, nothing lagged); the implicit step holds the constraint in the nearer
node's row and adds the other node's share to that node's force balance (`driven_constraint`;
`jmpm.integrators.implicit`).  The footing force is the sum of the lambdas [kN/m], compression positive.

All footings of a scene are one boundary contribution (`Footings`, `jmpm.boundary.base.Boundary`):
its state ``State.boundary["footings"]`` holds each footing's settlement ``u`` [m, down positive],
its rate ``v`` [m/s] at t^n, its force on the soil in the last step ``reaction`` [kN/m] and the time
integral of that force since the last output frame ``impulse`` [kN s/m] (frames report the mean
force over their interval, `Result.footing_force`: the force of single steps jumps when the driven
row changes).

Why this distribution (`tests/verification/test_footing.py`, `tests/verification/test_implicit_footing.py` check it): with
only the nearer node driven and the other one free, the soil between the base and the free node
must carry the whole push through the driven node's small weight: while the driven node is above
the base (xi > 1/2) that slice is loaded by q / xi, once the nearer node is the lower one the free
node above the base is a free surface over compressed soil and the slice unloads.  An oedometric
column's force is then off by 4.7 / 1.3 / 0.9% (median) at h = 0.5 / 0.25 / 0.125 m, and on
Prandtl's strip the force steps up by 5-9% each time the driven row changed (h = B/20) while its
first plateau, +0.3%, comes from two errors cancelling (the overloaded slice yielding early against the
footing edge's excess below).  With the push spread as the interpolation, a
uniform stress under the base is an equilibrium: the implicit column's force is W M ln(H/(H - s))
to 0.05% at every cell size (the explicit one: median 0.8%, worst 1.6%, the ringing of its push), and Prandtl's force
rises smoothly with the settlement, its excess shrinking with the cell (+7.4 / +4.6% at s = 0.018 B,
h = B/10, B/20: the footing's edge on a node, whose velocity the next cell's soil partly follows).

Other distributions do worse: prescribing the velocity of the initial surface row only (the
surface lags, -10% on the oedometric column); prescribing both rows at the footing's velocity (the
slice under the base rigid, +15% on Prandtl at h = B/10).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jmpm.boundary.base import Boundary, ImplicitTerms
from jmpm.kernels.pytree import pytree, static
from jmpm.problem.checks import ConfigError


@pytree
class Footings(Boundary):
    """The scene's rigid footings as one boundary contribution (module docstring).

    The scene's form (``Footings()``, `jmpm.boundary.contributions.contributions`) has no arrays; `discretise`
    fills them from `Scene.footings` (`footing_arrays`).

    Attributes:
        w: (n_f, n_nodes) 1 on the nodes of each footing's columns (every row).
        row0: (n_f,) the grid row of each base at the start.
        rough: (n_f,) 1 for a rough footing (each column's base pair held horizontally too).
        times, values: (n_f, n_tab) the velocity [m/s, down positive] or force [kN/m] tables [s].
        force_control: (n_f,) 1 where the table is a force.
        sealing: (n_f, n_cells) 1 on the cells of each impermeable footing's columns (their centre within
            x0..x1; `RigidFooting.drained` False), 0 elsewhere.
        unknowns: (static) the implicit step solves for the settlement increments too (force control).
        free_rates: (static) the explicit step solves for the footings' rates within the step (force
            control: `BasePairs.n_free`).
    """

    w: object = None
    row0: object = None
    rough: object = None
    times: object = None
    values: object = None
    force_control: object = None
    sealing: object = None
    unknowns: bool = static(default=False)
    free_rates: bool = static(default=False)
    any_rough: bool = static(default=False)
    any_sealed: bool = static(default=False)

    name = "footings"
    node_reach = 1  # a footing column's other node's row also reads the driven node's forces
    cell_reach = 2  # ... and its pressure forces, from the cells around the driven node

    def discretise(self, scene, spec) -> Footings:
        implicit = scene.integrator.implicit
        forced = any(ft.force_controlled for ft in scene.footings)
        return Footings(**footing_arrays(scene, spec), unknowns=bool(implicit and forced),
                        free_rates=bool(not implicit and forced), any_rough=any(ft.rough for ft in scene.footings),
                        any_sealed=any(not ft.drained for ft in scene.footings))

    def kinks(self, scene) -> tuple[float, ...]:
        return tuple(t for ft in scene.footings for t in table_kinks(ft.program.table()))

    def n_unknowns(self) -> int:
        return self.w.shape[0] if self.unknowns else 0

    def init(self, model, dtype):
        n_f = self.w.shape[0]
        s = dict(impulse=jnp.zeros((n_f,), dtype), u=jnp.zeros((n_f,), dtype), v=jnp.zeros((n_f,), dtype),
                 reaction=jnp.zeros((n_f,), dtype))
        if self.free_rates:  # the pressure's response to each footing's rate (`BasePairs`), kept as a warm start
            s["response"] = jnp.zeros((n_f, model.spec.n_cells), dtype)
        return s

    def frame_start(self, s):
        return dict(s, impulse=jnp.zeros_like(s["impulse"]))

    def sealed_cells(self, model, s, t):
        # the cells of an impermeable footing's columns whose centre lies above its base (settlement
        # s["u"] at the state's time), as a rigid body's: cells whose centre the footing covers
        if not self.any_sealed:
            return None
        spec = model.spec
        row_E = (jnp.arange(spec.n_cells) // spec.nx).astype(self.row0.dtype)
        base = self.row0 - s["u"] / spec.h  # (n_f,) in node rows
        above = (row_E[None, :] + 0.5) > base[:, None]
        return jnp.any((self.sealing > 0) & above, axis=0)

    def report(self, model, s) -> dict:
        # the mean force over the output interval (0 at rest, t = 0)
        return dict(force=s["impulse"] / model.output_interval, settlement=s["u"])

    # the explicit step: the base pairs' constraint (vertical; horizontal too under a rough footing), the state

    def constraint(self, model, s, motion):
        spec, dt = model.spec, motion.dt
        pairs, vf_n, vf_np1 = base_pairs(self, spec, dt, motion.step, s["u"], s["v"] if self.free_rates else None)
        alpha = pair_target(spec, BasePairs(**pairs, alpha=None), dt, motion.beta, motion.v_I[:, 1], motion.a_n[:, 1])
        if self.any_rough:  # a rough footing: its base does not slide, the horizontal increment interpolated there is 0
            pairs["rough"] = pairs["w_lo"].T @ self.rough
            pairs["alpha_x"] = pair_target(spec, _horizontal(BasePairs(**pairs, alpha=None)), dt, motion.beta,
                                           motion.v_I[:, 0], motion.a_n[:, 0])
        free = {}
        if self.free_rates:  # force control: each footing's rate change theta an unknown of the step
            t_next = (motion.step + 1).astype(self.w.dtype) * dt
            ctrl_I = pairs["w_lo"].T @ self.force_control
            free = dict(dalpha=-pairs["on"] * ctrl_I * 0.5 / (motion.beta * dt), ctrl=self.force_control,
                        target=table_at(self.times, self.values, t_next), responses=s["response"],
                        n_free=self.w.shape[0])
        pairs = BasePairs(**pairs, alpha=alpha, **free)
        return pairs, dict(v_n=vf_n, v_np1=vf_np1, w_lo=pairs.w_lo, dt=dt)

    def explicit_update(self, model, s, record, multipliers, du_I):
        # the footing's push: lambda per column, its force the sum (compression positive); under force
        # control the rate is v^n + theta, theta solved within the step (`BasePairs.balance`)
        dt = record["dt"]
        reaction = -(record["w_lo"] @ multipliers["lam"])
        out = dict(s, impulse=s["impulse"] + dt * reaction, v=record["v_np1"], reaction=reaction)
        if self.free_rates:
            theta, responses = multipliers["free"]
            out["v"] = record["v_np1"] + theta
            if responses is not None:  # (none without a pressure solve)
                out["response"] = responses
        return dict(out, u=s["u"] + 0.5 * dt * (record["v_n"] + out["v"]))

    # the implicit step: the driven rows' constraints, the multiplier's share, the force balance

    def implicit_setup(self, model, s, t_next, dt):
        drive = driven_constraint(self, model.spec, s["u"], t_next - dt, dt)
        if self.unknowns:
            drive.update(F=table_at(self.times, self.values, t_next), ctrl=self.force_control)
        return drive

    def implicit_terms(self, model, setup, du, x, force, k_row) -> ImplicitTerms:
        drive = setup
        target = drive["target_I"]
        if self.unknowns:  # the increments are unknowns
            target = jnp.stack([jnp.zeros_like(target[:, 0]), -(drive["w"].T @ x)], axis=1)
        # the driven components: w du_I + (1 - w) du_J = target (`driven_constraint`)
        gap = drive["weight_I"][:, None] * du + (1 - drive["weight_I"][:, None]) * du[drive["other_I"]] - target
        # the footing's push at its base, lambda per column, spread over the base cell's two nodes as the
        # base's interpolation weights (w lambda, (1 - w) lambda): the driven node's row holds the
        # constraint and gives w lambda = -force_d; the other node's balance takes (1 - w) lambda
        # (vertically; a rough footing's horizontal rows alike)
        g = drive["mask"] * ((1 - drive["weight_I"]) / drive["weight_I"])[:, None]
        share = jnp.zeros_like(force).at[drive["other_I"]].add(g * force)
        # each footing's force on the soil, compression positive: the sum of its lambdas
        reaction = drive["w"] @ (force[:, 1] / drive["weight_I"])
        terms = dict(rows=k_row * gap, row_scale=k_row * jnp.max(jnp.abs(drive["target_I"])),
                     balance=share, aux=reaction)
        if self.unknowns:  # each footing's equation: its reaction is the force (force control), or its
            # increment the prescribed one (displacement control)
            ctrl = drive["ctrl"] > 0
            F = drive["F"]
            terms.update(extra=jnp.where(ctrl, reaction - F, k_row * (x - drive["ds"])),
                         extra_scale=jnp.max(jnp.abs(jnp.where(ctrl, F, 0.0))))
        return ImplicitTerms(**terms)

    def implicit_update(self, model, s, setup, aux, x, du_I, dt):
        # the reaction: the footing's pushes, the force the constraints hold (`implicit_terms`)
        drive = setup
        if self.unknowns:  # the increments were unknowns
            drive = dict(drive, ds=x, v_np1=x / dt)
        # the impulse by the trapezoid over the step (a step here may be long against the force's change;
        # the run starts at rest, its footings carrying nothing)
        return dict(impulse=s["impulse"] + 0.5 * dt * (s["reaction"] + aux), u=s["u"] + drive["ds"],
                    v=drive["v_np1"], reaction=aux)


@pytree
class BasePairs:
    """The explicit step's footing constraint on the nodal accelerations (`base_pairs`): node arrays
    on (n_nodes,) 1 on each column's lower node, xi (n_nodes,) the base's fraction there, ds (n_nodes,)
    the step's settlement increment there [m], alpha (n_nodes,) the weighted acceleration n . a the
    constraint asks for [m/s2] (`pair_target`), and w_lo (n_f, n_nodes) each footing's lower nodes.
    Where a footing is rough, rough (n_nodes,) 1 on its columns' lower nodes and alpha_x (n_nodes,)
    [m/s2] the horizontal pairs' target (the interpolated horizontal increment 0; `_horizontal`);
    None where no footing is.

    Under force control the constraint has free parameters (``n_free`` = n_f, static): each footing's
    rate change over the step theta_f = v_f^{n+1} - v_f^n [m/s], which moves the target by
    alpha(theta) = alpha + dalpha (w_lo^T theta) (dalpha (n_nodes,) [1/s], -1 / (2 beta dt) on the
    columns of force-controlled footings: ds = dt (v^n + theta / 2)), and one equation each,
    `balance`: the reaction is the force table's value ``target`` (n_f,) [kN/m] at t^{n+1} where
    ``ctrl`` (n_f,) is 1, theta = 0 elsewhere.  The explicit step solves them with the accelerations
    and the pressure (`jmpm.integrators.explicit`); ``responses`` (n_f, n_cells) [kPa s/m] are the
    pressure's responses to a unit theta of the step before (the warm start of their solves)."""

    on: object
    xi: object
    ds: object
    w_lo: object
    alpha: object
    rough: object = None
    alpha_x: object = None
    dalpha: object = None
    ctrl: object = None
    target: object = None
    responses: object = None
    n_free: int = static(default=0)

    def accelerations(self, spec, minv_I, a_I, free=None):
        """The accelerations (n_nodes, 2) meeting the constraint and the multipliers {lam: (n_nodes,),
        free} (`pair_accelerations`); free = (theta (n_free,), the pressure's responses to them or None)
        where the constraint has free parameters."""
        alpha = self.alpha if free is None else self.alpha + self.dalpha * (self.w_lo.T @ free[0])
        a_y, lam = pair_accelerations(spec, self, minv_I[:, 1], a_I[:, 1], alpha)
        a_x = a_I[:, 0]
        if self.rough is not None:  # a rough footing's pairs, horizontally: their own multipliers
            a_x, _ = pair_accelerations(spec, _horizontal(self), minv_I[:, 0], a_x, self.alpha_x)
        return jnp.stack([a_x, a_y], axis=1), dict(lam=lam, free=free)

    def change(self, spec, minv_I, f_I):
        """(P - I) M^-1 f (n_nodes, 2), P the projection on the homogeneous constraint n . a = 0."""
        a = minv_I * f_I
        projected_y, _ = pair_accelerations(spec, self, minv_I[:, 1], a[:, 1], 0.0)
        dx = jnp.zeros_like(a[:, 0])
        if self.rough is not None:
            dx = pair_accelerations(spec, _horizontal(self), minv_I[:, 0], a[:, 0], 0.0)[0] - a[:, 0]
        return jnp.stack([dx, projected_y - a[:, 1]], axis=1)

    def balance(self, multipliers, theta):
        """The equations of the free parameters (n_free,), affine in the multipliers and theta: each
        force-controlled footing's reaction minus its force, R_f - F_f(t^{n+1}) [kN/m] (a footing
        without mass: the soil's reaction is the applied force at every step), theta_f elsewhere."""
        reaction = -(self.w_lo @ multipliers["lam"])
        return jnp.where(self.ctrl > 0, reaction - self.target, theta)


def _horizontal(pairs):
    """The horizontal pairs of the rough footings' columns: the same base fraction xi, no increment
    (the base does not slide), on the columns of ``pairs.rough``."""
    return BasePairs(on=pairs.rough, xi=pairs.xi, ds=jnp.zeros_like(pairs.xi), w_lo=pairs.w_lo, alpha=None)


def table_kinks(tab) -> list[float]:
    """The times [s] where a piecewise-linear table's slope changes (its first point included)."""
    t, v = np.asarray(tab.times, float), np.asarray(tab.values, float)
    slopes = np.diff(v) / np.maximum(np.diff(t), 1e-300) if len(t) > 1 else np.zeros(0)
    slopes = np.concatenate([slopes, [0.0]])  # held after the last point
    return [float(t[i]) for i in range(len(t)) if i == 0 or slopes[i] != slopes[i - 1]]


def footing_arrays(scene, spec) -> dict:
    """Host arrays of the scene's footings (the fields of `Footings`): ``w`` (n_f, n_nodes) 1 on the nodes
    of each footing's columns (every row), ``row0`` (n_f,) the grid row of its base at the start,
    ``rough`` (n_f,) 1 for a rough footing, ``times`` and ``values`` (n_f, n_tab) the velocity [m/s]
    or force [kN/m] tables [s], ``force_control`` (n_f,) 1 where the table is a force, ``sealing``
    (n_f, n_cells) 1 on the cells of an impermeable footing's columns."""
    n_f = len(scene.footings)
    w = np.zeros((n_f, spec.n_nodes))
    row0, rough = np.zeros(n_f), np.zeros(n_f)
    sealing = np.zeros((n_f, spec.n_cells))
    x_E = spec.x0 + (np.arange(spec.n_cells) % spec.nx + 0.5) * spec.h
    force_ctrl = np.array([float(ft.force_controlled) for ft in scene.footings])
    times, values = padded_tables([ft.program.table() for ft in scene.footings])
    for f, ft in enumerate(scene.footings):
        j, cols = scene.footing_row(f)
        nodes = (np.arange(spec.ny + 1)[:, None] * (spec.nx + 1) + cols[None, :]).ravel()
        if np.any(w[:, nodes] > 0):
            raise ConfigError(f"footings[{f}] shares grid columns with another footing: keep footings apart")
        w[f, nodes] = 1.0
        row0[f], rough[f] = j, float(ft.rough)
        sealing[f] = 0.0 if ft.drained else (x_E > ft.x0) & (x_E < ft.x1)
    return dict(w=w, row0=row0, rough=rough, times=times, values=values, force_control=force_ctrl, sealing=sealing)


def padded_tables(tables) -> tuple[np.ndarray, np.ndarray]:
    """(times, values) (n, n_tab) [s], [unit of the tables] of n `Table`s, each padded to the longest
    (at least 2 points) by holding its last value one second apart (as `table_at` reads them)."""
    n_tab = max([len(t.times) for t in tables] + [2])
    times, values = np.zeros((len(tables), n_tab)), np.zeros((len(tables), n_tab))
    for i, tab in enumerate(tables):
        t, v = list(tab.times), list(tab.values)
        while len(t) < n_tab:  # pad: hold the last value
            t.append(t[-1] + 1.0)
            v.append(v[-1])
        times[i], values[i] = t, v
    return times, values


def table_at(times, values, t):
    """Piecewise-linear tables (n, n_tab) at time t: (n,) (held before the first and after the last
    time; a zero-length segment is a jump).  A sum of clipped ramps: one elementwise kernel."""
    seg = times[:, 1:] - times[:, :-1]
    frac = jnp.where(seg > 0, jnp.clip((t - times[:, :-1]) / jnp.where(seg > 0, seg, 1.0), 0.0, 1.0),
                     (t >= times[:, 1:]).astype(times.dtype))
    return values[:, 0] + jnp.sum((values[:, 1:] - values[:, :-1]) * frac, axis=1)


def table_integral(times, values, t):
    """The integral from 0 to t >= 0 of the tables (n, n_tab) as `table_at` reads them (n,): exact for
    the piecewise-linear history (each clipped ramp of `table_at` integrates to a parabola, then a line)."""
    seg = times[:, 1:] - times[:, :-1]
    start, end = times[:, :-1], times[:, 1:]
    inside = jnp.clip(t - start, 0.0, jnp.where(seg > 0, seg, 0.0))
    ramp = jnp.where(seg > 0, inside**2 / (2 * jnp.where(seg > 0, seg, 1.0)), 0.0) + jnp.maximum(t - end, 0.0)
    ramp = jnp.where(seg > 0, ramp, jnp.maximum(t - end, 0.0))
    return values[:, 0] * t + jnp.sum((values[:, 1:] - values[:, :-1]) * ramp, axis=1)


def _base_cell(ft, spec, footing_u):
    """Where each footing's base is: the lower node row lo (n_f,) of the cell it is in, its fraction xi
    (n_f,) above that row, and each footing's nodes on a row: ``on_row(r)`` (n_f, n_nodes)."""
    dtype = ft.w.dtype
    b = ft.row0 - footing_u / spec.h
    lo = jnp.clip(jnp.floor(b + 1e-9), 0, spec.ny - 1)
    xi = jnp.clip(b - lo, 0.0, 1.0)
    node_row = (jnp.arange(spec.n_nodes) // (spec.nx + 1)).astype(dtype)

    def on_row(r):
        return ft.w * (node_row[None, :] == r[:, None]).astype(dtype)

    return lo, xi, on_row


def driven_rows(ft, spec, footing_u):
    """Each footing's nearer row (the implicit step's constraint rows): (w
    (n_f, n_nodes) 1 on its driven nodes, upper (n_f,) True where the driven row is the upper one of
    the base's cell, weight (n_f,) >= 1/2 the driven row's interpolation weight at the base)."""
    lo, xi, on_row = _base_cell(ft, spec, footing_u)
    upper = xi >= 0.5
    weight = jnp.where(upper, xi, 1.0 - xi)  # of the driven row at the base, >= 1/2
    return on_row(lo + upper.astype(xi.dtype)), upper, weight


def driven_constraint(ft, spec, footing_u, t_n, dt):
    """The footings' constraints on the implicit step's displacement increment du (the quasi-static
    form of `base_pairs`): on each driven node I, w_I du_I,y + (1 - w_I) du_J,y = -ds_f, J the
    other node of its column in the base's cell, so that the increment interpolated at the base is
    the footing's settlement increment ds_f = the integral of its rate over [t_n, t_n + dt]
    (`table_integral`: exact, whatever table points the step holds); w_I du_I,x + (1 - w_I) du_J,x = 0
    under a rough footing.  The other node's force balance takes the share (1 - w_I) / w_I of the
    driven node's push, horizontal and vertical (`Footings.implicit_terms`: the module docstring's
    Lagrange multipliers, eliminated).

    Returns dict: w (n_f, n_nodes) the driven nodes; mask (n_nodes, 2) 1 on the constrained
    components; weight_I (n_nodes,) w_I (1 elsewhere); other_I (n_nodes,) int32 J; target_I
    (n_nodes, 2) the right-hand side (-ds on y, 0 on x) [m]; ds (n_f,) [m]; v_np1 (n_f,) [m/s]."""
    dtype = ft.w.dtype
    v_np1 = table_at(ft.times, ft.values, t_n + dt)
    ds = table_integral(ft.times, ft.values, t_n + dt) - table_integral(ft.times, ft.values, t_n)
    ds = jnp.where(ft.force_control > 0, 0.0, ds)  # (a force table: the increment is an unknown)
    w, upper, weight = driven_rows(ft, spec, footing_u)
    on = jnp.sum(w, axis=0)
    stride = spec.nx + 1
    node = jnp.arange(spec.n_nodes, dtype=jnp.int32)
    up_I = (w.T @ upper.astype(dtype)) > 0
    other = jnp.clip(jnp.where(up_I, node - stride, node + stride), 0, spec.n_nodes - 1)
    weight_I = w.T @ weight + (1.0 - on)
    mask = jnp.stack([w.T @ ft.rough, on], axis=1)
    target = jnp.stack([jnp.zeros_like(on), -(w.T @ ds)], axis=1)
    return dict(w=w, mask=mask, weight_I=weight_I, other_I=jnp.where(on > 0, other, node), target_I=target,
                ds=ds, v_np1=v_np1)


def base_pairs(ft, spec, dt, step_count, footing_u, footing_v=None):
    """The explicit step's footing constraints (module docstring): in each footing column the two nodes
    of the cell the base is in (rows lo and lo + 1, the base at the fraction xi between them), whose
    displacement increments must interpolate to the footing's at the base, xi du_u + (1 - xi) du_l = -ds,
    pushed by lambda per column spread as (xi, 1 - xi) (`pair_accelerations`; the pressure solve
    carries the same constraint, `jmpm.solvers.pressure.PressureSystem.constraints`).

    A force-controlled footing's rate (``footing_v`` (n_f,) given) starts from its own, v_f^{n+1} = v_f^n:
    the step then solves for the change theta within the step, so that the reaction is the force
    (`BasePairs`); ds = dt (v_f^n + v_f^{n+1}) / 2.

    Returns (pairs, v_f^n (n_f,), v_f^{n+1} (n_f,)) [m/s, positive down]; pairs: dict of node arrays
    on (n_nodes,) 1 on each column's lower node, xi (n_nodes,) the base's fraction there, ds (n_nodes,)
    the step's settlement increment there [m], and w_lo (n_f, n_nodes) each footing's lower nodes.
    """
    dtype = ft.w.dtype
    t_n = step_count.astype(dtype) * dt
    v_n = table_at(ft.times, ft.values, t_n)
    v_np1 = table_at(ft.times, ft.values, t_n + dt)
    lo, xi, on_row = _base_cell(ft, spec, footing_u)
    w_lo = on_row(lo)
    if footing_v is not None:  # force control: the footing's own rate, held (the step's theta changes it)
        ctrl = ft.force_control > 0
        v_n = jnp.where(ctrl, footing_v, v_n)
        v_np1 = jnp.where(ctrl, footing_v, v_np1)
    ds = 0.5 * dt * (v_n + v_np1)
    pairs = dict(on=jnp.sum(w_lo, axis=0), xi=w_lo.T @ xi, ds=w_lo.T @ ds, w_lo=w_lo)
    return pairs, v_n, v_np1


def _above(spec, a):
    """Each node's view of the value at the node above it (0 on the top row)."""
    s = spec.nx + 1
    return jnp.concatenate([a[s:], jnp.zeros((s,), a.dtype)])


def _to_above(spec, a):
    """Values at nodes moved to the node above each (the inverse of `_above`)."""
    s = spec.nx + 1
    return jnp.concatenate([jnp.zeros((s,), a.dtype), a[:-s]])


def pair_dot(spec, pairs, a_y):
    """n . a per column at its lower node: xi a_u + (1 - xi) a_l ((n_nodes,) vertical components)."""
    return pairs.on * (pairs.xi * _above(spec, a_y) + (1.0 - pairs.xi) * a_y)


def pair_spread(spec, pairs, t):
    """n t on the nodes: (1 - xi) t on each column's lower node, xi t on its upper one."""
    t = pairs.on * t
    return (1.0 - pairs.xi) * t + _to_above(spec, pairs.xi * t)


def pair_target(spec, pairs, dt, beta, v_y, a_n_y):
    """The weighted acceleration n . a^{n+1} [m/s2] at which the Newmark increment du = dt v +
    dt^2 ((1/2 - beta) a^n + beta a^{n+1}) interpolates to -ds at the base."""
    free = pair_dot(spec, pairs, dt * v_y + dt**2 * (0.5 - beta) * a_n_y)
    return pairs.on * (-pairs.ds - free) / (beta * dt**2)


def pair_accelerations(spec, pairs, minv_y, a_y, alpha):
    """The accelerations a + M^-1 n lambda that meet n . a = alpha (vertical components (n_nodes,)),
    and lambda (n_nodes,) at each column's lower node [kN/m, y up]: lambda = (alpha - n . a) / s,
    s = n . M^-1 n = xi^2 / m_u + (1 - xi)^2 / m_l."""
    s = pairs.on * (pairs.xi ** 2 * _above(spec, minv_y) + (1.0 - pairs.xi) ** 2 * minv_y)
    lam = jnp.where(s > 0, (alpha - pair_dot(spec, pairs, a_y)) / jnp.where(s > 0, s, 1.0), 0.0)
    return a_y + minv_y * pair_spread(spec, pairs, lam), lam
