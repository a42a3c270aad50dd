"""Rigid footings under displacement control: prescribed nodal velocities and their reaction.

A `jmpm.RigidFooting` prescribes the velocity of grid nodes under it (the vertical component, and
the horizontal one, zero, for a rough footing): in each of its columns one node of the cell its
base is in now (y_base = y_0 - settlement), the one nearer to the base, driven so that the
velocity interpolated at the base is the footing's (`driven_motion`); the other node keeps its
own.  The soil surface under the footing then moves with it wherever the base is in the cell.
Driven components are treated like fixed ones in the step (no mass inverse: the pressure solve
sees them as boundary velocities) but carry the driven velocity, with a constant acceleration
over the step.  The footing force is the reaction of the driven nodes,
-sum_I (m_I a_I - (f_I + (G p)_I))_y over them [kN/m], compression positive.

Measured alternatives (`tests/test_footing.py` cases): prescribing the velocity of the initial
surface row only, the surface lags behind the footing once it has moved down and the lag is
frozen in when the row changes (-10% in the force of an oedometric column at 10% strain);
prescribing both rows of the cell makes the slice under the base rigid (+15% on Prandtl's bearing
capacity at h = B / 10); a point force at the base shared by both rows (a velocity constraint)
gave +12% on Prandtl at h = B / 10.  The driven row changes when the base passes the middle of a
cell: the force then jumps for a few steps (up to 10% on the oedometric column).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def footing_arrays(scene, spec) -> dict:
    """Host arrays of the scene's footings: ``footing_w`` (n_f, n_nodes) 1 on the nodes of each
    footing's columns (every row), ``footing_row0`` (n_f,) the grid row of its base at the start,
    ``footing_rough`` (n_f,) 1 for a rough footing, ``footing_times`` and ``footing_values``
    (n_f, n_tab) the velocity [m/s] or force [kN/m] tables [s], ``footing_force_control`` (n_f,)
    1 where the table is a force, ``footing_stiffness`` (n_f,) [kN/m per m] an upper bound of the
    soil's stiffness against the footing's settlement: the stiffest material's undrained constrained
    modulus (M + Kf / n with pore water) over the footing's width and one cell's depth (`driven_motion`)."""
    n_f = len(scene.footings)
    w = np.zeros((n_f, spec.n_nodes))
    row0, rough = np.zeros(n_f), np.zeros(n_f)
    tables = [ft.program.table() for ft in scene.footings]
    force_ctrl = np.array([float(ft.force_controlled) for ft in scene.footings])
    modulus = max(m.constrained_modulus + (m.Kf / m.porosity if scene.water else 0.0) for m in scene.materials)
    stiffness = np.array([modulus * (ft.x1 - ft.x0) / spec.h for ft in scene.footings])
    n_tab = max([len(t.times) for t in tables] + [2])
    times, values = np.zeros((n_f, n_tab)), np.zeros((n_f, n_tab))
    for f, ft in enumerate(scene.footings):
        j, cols = scene.footing_row(f)
        nodes = (np.arange(spec.ny + 1)[:, None] * (spec.nx + 1) + cols[None, :]).ravel()
        if np.any(w[:, nodes] > 0):
            from .scene import ConfigError

            raise ConfigError(f"footings[{f}] shares grid columns with another footing: keep footings apart")
        w[f, nodes] = 1.0
        row0[f], rough[f] = j, float(ft.rough)
        t, v = list(tables[f].times), list(tables[f].values)
        while len(t) < n_tab:  # pad: hold the last value
            t.append(t[-1] + 1.0)
            v.append(v[-1])
        times[f], values[f] = t, v
    return dict(footing_w=w, footing_row0=row0, footing_rough=rough, footing_times=times, footing_values=values,
                footing_force_control=force_ctrl, footing_stiffness=stiffness)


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


def driven_rows(model, footing_u):
    """Each footing's driven row (`driven_motion`): (w (n_f, n_nodes) 1 on its driven nodes, upper
    (n_f,) True where the driven row is the upper one of the base's cell, weight (n_f,) >= 1/2 the
    driven row's interpolation weight at the base)."""
    spec, dtype = model.spec, model.footing_w.dtype
    b = model.footing_row0 - footing_u / spec.h
    lo = jnp.clip(jnp.floor(b + 1e-9), 0, spec.ny - 1)
    xi = jnp.clip(b - lo, 0.0, 1.0)
    upper = xi >= 0.5
    row = lo + upper.astype(dtype)
    weight = jnp.where(upper, xi, 1.0 - xi)  # of the driven row at the base, >= 1/2
    node_row = (jnp.arange(spec.n_nodes) // (spec.nx + 1)).astype(dtype)
    w = model.footing_w * (node_row[None, :] == row[:, None]).astype(dtype)
    return w, upper, weight


def driven_constraint(model, footing_u, t_n, dt):
    """The footings' constraints on the implicit step's displacement increment du (the quasi-static
    form of `driven_motion`): on each driven node I, w_I du_I,y + (1 - w_I) du_J,y = -ds_f, J the
    other node of its column in the base's cell, so that the increment interpolated at the base is
    the footing's settlement increment ds_f = the integral of its rate over [t_n, t_n + dt]
    (`table_integral`: exact, whatever table points the step holds); du_I,x = 0 under a rough
    footing.  The other node keeps its own force balance.

    Returns dict: w (n_f, n_nodes) the driven nodes; mask (n_nodes, 2) 1 on the constrained
    components; weight_I (n_nodes,) w_I (1 elsewhere); other_I (n_nodes,) int32 J; target_I
    (n_nodes, 2) the right-hand side (-ds on y, 0 on x) [m]; ds (n_f,) [m]; v_np1 (n_f,) [m/s]."""
    spec = model.spec
    dtype = model.footing_w.dtype
    v_np1 = table_at(model.footing_times, model.footing_values, t_n + dt)
    ds = (table_integral(model.footing_times, model.footing_values, t_n + dt)
          - table_integral(model.footing_times, model.footing_values, t_n))
    ds = jnp.where(model.footing_force_control > 0, 0.0, ds)  # (a force table: the increment is an unknown)
    w, upper, weight = driven_rows(model, footing_u)
    on = jnp.sum(w, axis=0)
    stride = spec.nx + 1
    node = jnp.arange(spec.n_nodes, dtype=jnp.int32)
    up_I = (w.T @ upper.astype(dtype)) > 0
    other = jnp.clip(jnp.where(up_I, node - stride, node + stride), 0, spec.n_nodes - 1)
    weight_I = w.T @ weight + (1.0 - on)
    mask = jnp.stack([w.T @ model.footing_rough, on], axis=1)
    target = jnp.stack([jnp.zeros_like(on), -(w.T @ ds)], axis=1)
    return dict(w=w, mask=mask, weight_I=weight_I, other_I=jnp.where(on > 0, other, node), target_I=target,
                ds=ds, v_np1=v_np1)


def driven_motion(model, step_count, footing_u, v_I, m_I=None, footing_v=None, reaction=None):
    """The nodes the footings drive in the step from t^n = step_count dt, and their motion.

    Each footing's base is at grid height b = row0 - u / h (u its settlement), in the cell between
    rows lo = floor(b) and lo + 1 at the fraction xi = b - lo.  The row nearer to the base is
    driven with the velocity that makes the interpolated velocity at the base the footing's,
    v_drive = (v_f - (1 - w) v_other) / w (w >= 1/2 its weight at the base: 1 - xi or xi), the
    other row keeping its own velocity v_other (from the momentum at t^n).

    A force-controlled footing's rate is its own: v_f^{n+1} = v_f^n + dt (F(t^{n+1}) - R^{n-1}) / m*,
    m* = 2 sum of the driven nodes' masses, at least K dt^2 (K = `footing_stiffness`), R^{n-1} the
    reaction of the step before (`RigidFooting`).

    Args:
        model: the `Model`; step_count: int32 steps taken; footing_u: (n_f,) settlements [m];
        v_I: (n_nodes, 2) nodal velocities from the momentum [m/s]; m_I: (n_nodes,) nodal masses
        [Mg], footing_v: (n_f,) rates [m/s] and reaction: (n_f,) last reactions [kN/m] (force control).

    Returns:
        (w (n_f, n_nodes) 1 on each footing's driven nodes, mask (n_nodes, 2) 1 where prescribed,
        v^n (n_nodes, 2), a (n_nodes, 2), v_f^n (n_f,), v_f^{n+1} (n_f,)) (settlement rates
        [m/s] positive downward; nodal velocities with y up).
    """
    spec, dt = model.spec, model.dt
    dtype = model.footing_w.dtype
    t_n = step_count.astype(dtype) * dt
    v_n = table_at(model.footing_times, model.footing_values, t_n)
    v_np1 = table_at(model.footing_times, model.footing_values, t_n + dt)
    w, upper, weight = driven_rows(model, footing_u)
    if m_I is not None:  # force control: the footing's own rate from its force balance
        ctrl = model.footing_force_control > 0
        # twice the driven nodes' mass, and at least what keeps this explicit update of the footing stable
        # against the soil's stiffness K (dt < 2 sqrt(m*/K), with a factor 2 to spare): on saturated soil the
        # undrained stiffness (Kf / n) would otherwise need steps 10-20x below the skeleton's
        m_star = jnp.maximum(2.0 * (w @ m_I), model.footing_stiffness * dt**2)
        force_np1 = v_np1  # the table holds the force [kN/m]
        v_n = jnp.where(ctrl, footing_v, v_n)
        v_np1 = jnp.where(ctrl, footing_v + dt * (force_np1 - reaction) / jnp.where(m_star > 0, m_star, 1.0), v_np1)
    # the other row's vertical velocity, seen from each driven node (one row below or above)
    stride = spec.nx + 1
    vy = v_I[:, 1]
    below = jnp.concatenate([jnp.zeros((stride,), vy.dtype), vy[:-stride]])
    above = jnp.concatenate([vy[stride:], jnp.zeros((stride,), vy.dtype)])
    on = jnp.sum(w, axis=0)  # 1 on driven nodes
    v_other = jnp.where((w.T @ upper.astype(dtype)) > 0, below, above)
    weight_I = w.T @ weight + (1.0 - on)  # 1 away from the footings
    vy_n = on * (-(w.T @ v_n) - (1.0 - weight_I) * v_other) / weight_I
    vy_np1 = on * (-(w.T @ v_np1) - (1.0 - weight_I) * v_other) / weight_I
    mask = jnp.stack([w.T @ model.footing_rough, on], axis=1)
    v_pres = jnp.stack([jnp.zeros_like(vy_n), vy_n], axis=1)
    a_pres = jnp.stack([jnp.zeros_like(vy_n), (vy_np1 - vy_n) / dt], axis=1)
    return w, mask, v_pres, a_pres, v_n, v_np1


def footing_forces(w, m_I, a_I, force_I):
    """Vertical force of each footing on the soil (n_f,) [kN/m], compression positive: the force its
    driven nodes w (n_f, n_nodes) need beyond the others, R = m a - (f + G p) (nodal masses m_I,
    prescribed accelerations a_I, nodal forces force_I = f + G p)."""
    reaction_y = m_I * a_I[:, 1] - force_I[:, 1]
    return -(w @ reaction_y)
