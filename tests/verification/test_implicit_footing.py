"""Rigid footings in the implicit mode (displacement control): the driven nodes are constraints of
the Newton system (`jmpm.boundary.footing.driven_constraint`), their reaction is the footing force.

References independent of the solver: the oedometric force W M ln(H / (H - s)) of a footing over
a whole dry column (the rate law's 1D limit); Prandtl's (2 + pi) s_u for a smooth strip on
weightless Tresca soil; the drained force of a saturated column once its excess pressure has
gone.  And the explicit scheme on the same scenes.
"""

import dataclasses
import math

import numpy as np
import pytest
from test_footing import (
    bearing_capacity,
    column_under_footing,
    n_c,
    rises_before_and_across_half_a_cell,
    rough_strip_to_a_cell,
    strip_on_weightless_soil,
)

import jmpm
from jmpm.integrators import implicit as implicit_module


def implicit(scene, dt, linear="auto", steps="uniform"):
    """`scene` in the implicit integrator with steps of `dt` (or `steps`) and the Newton steps'
    linear solver `linear`."""
    return scene.replace(dt=dt, integrator=jmpm.Implicit(newton=jmpm.Newton(linear=linear), steps=steps))


def test_implicit_footing_over_a_whole_column_gives_the_oedometric_force():
    """Pushed to 10% strain in 100 steps (the base crosses two cells): the settlement is the
    prescribed one and the force is W M ln(H / (H - s)) to the Newton tolerance's order: the push
    spread over the base cell's two nodes makes the uniform stress an equilibrium wherever the base
    is (median 2e-6, worst 0.05%, at h = 0.5 and 0.125 m too; driving only the nearer node of each
    column would overload the slice between the base and the free node and miss by percents)."""
    sc = column_under_footing(0.04, 0.1, h=0.25)
    r = jmpm.simulate(jmpm.Params(), implicit(sc, sc.t_end / 100))
    t = np.asarray(r.times)
    s = np.asarray(r.footing_settlement[:, 0])
    np.testing.assert_allclose(s, 0.04 * t, rtol=1e-12, atol=1e-15)
    # the footing force of a frame is its mean over the output interval: so is the reference
    tau = t[1:, None] - sc.output_interval * (np.arange(1000) + 0.5)[None, :] / 1000
    expected = sc.material.constrained_modulus * np.mean(np.log(4.0 / (4.0 - 0.04 * tau)), axis=1)
    F = np.asarray(r.footing_force[1:, 0])
    err = np.abs(F / expected - 1)
    assert np.median(err) < 1e-4 and err.max() < 2e-3, (np.median(err), err.max())
    # linear elasticity: a few Newton iterations a step (the matrix lagged; rebuilt where the driven row changes)
    assert r.cg_iterations_per_step < 4, r.cg_iterations_per_step


def test_implicit_prandtl_tresca_equals_the_explicit_capacity():
    """Weightless Tresca soil, associated flow, B-bar, h = B/4: the implicit run's largest footing force
    in 16 steps equals the explicit run's within 0.5% (the footings' push is spread over the base
    cell's two nodes in both modes, `jmpm.boundary.footing`), Newton converging in every step on the
    elasto-plastic AD tangent.  The collapse load against Prandtl's, by the tangent rule:
    tests/verification/test_bearing_convergence.py."""
    coarse = strip_on_weightless_soil(0.25, 0.0)
    r = jmpm.simulate(jmpm.Params(), implicit(coarse, coarse.t_end / 16))
    q_imp = float(np.max(np.asarray(r.footing_force[:, 0]))) / 0.5
    assert float(np.max(np.asarray(r.final.law["eq_plastic_strain"]))) > 0.02  # a mechanism formed (0.05 here)
    assert r.cg_iterations_per_step < 6, r.cg_iterations_per_step
    q_exp = bearing_capacity(coarse)
    assert abs(q_imp / q_exp - 1) < 5e-3, (q_imp, q_exp)


@pytest.mark.slow  # CI time: the explicit-implicit equality at h = B/4 and the explicit Prandtl at B/10 stay
def test_implicit_prandtl_tresca_at_b_over_10_as_the_explicit_run():
    """h = B/10 in 32 steps: the largest footing force is the explicit run's within 1%."""
    fine = strip_on_weightless_soil(0.1, 0.0)
    r = jmpm.simulate(jmpm.Params(), implicit(fine, fine.t_end / 32))
    q = float(np.max(np.asarray(r.footing_force[:, 0]))) / 0.5
    assert abs(q / bearing_capacity(fine) - 1) < 0.01, q
    assert r.cg_iterations_per_step < 6, r.cg_iterations_per_step


def soft_strip(settlement):
    """`strip_on_weightless_soil` at h = B/6 on Tresca soil of stiffness 300 s_u (E = 3 MPa, s_u = 10
    kPa), pushed to `settlement` / B with frames of 0.0025 B (0.125 s at 0.02 m/s)."""
    sc = strip_on_weightless_soil(1 / 6, 0.0, settlement=settlement)
    return sc.replace(material=dataclasses.replace(sc.material, E=300.0 * 10.0), output_interval=0.125)


def test_implicit_strip_on_soft_soil_runs_on_as_the_node_beside_its_edge_fills():
    """35 implicit steps of 0.0025 B to 0.0875 B: the surface heaves beside the footing's edge, and in
    the 35th step the node one column outside it, one row above the initial surface, fills past
    `NODE_THIN` (5.2%) and takes its own force balance, with ~0.3% of a full node's stiffness; Newton's
    steps threw it by metres and the run stopped there (status 36: Newton, a point inverted).  With
    Newton's direction damped on the nodes of 5-10% fill (`jmpm.integrators.implicit.thin_nodes`)
    every step converges on the same residual (Newton's tolerance, 1e-8), in 3.8 iterations a step (3.4
    without the damping up to 0.085 B, where that still converges)."""
    r = jmpm.simulate(jmpm.Params(), implicit(soft_strip(0.0875), 0.125))
    assert float(r.max_residual) <= 1e-8 and int(r.final.step) == 35, (float(r.max_residual), int(r.final.step))
    assert r.cg_iterations_per_step < 4.5, r.cg_iterations_per_step


@pytest.mark.slow  # CI time: the explicit run (the run past the switch above stays in CI)
def test_implicit_strip_on_soft_soil_past_the_switch_as_the_explicit_run():
    """The soft strip of the test above: its force within 1% of the explicit run's past the knee
    (0.8% at 0.0875 B, where the implicit run is the lower)."""
    sc = soft_strip(0.0875)
    r = jmpm.simulate(jmpm.Params(), implicit(sc, sc.output_interval))
    F_imp = np.asarray(r.footing_force[:, 0])
    F_exp = np.asarray(jmpm.simulate(jmpm.Params(), sc).footing_force[:, 0])
    past_knee = np.asarray(r.footing_settlement[:, 0]) >= 0.03
    np.testing.assert_allclose(F_imp[past_knee], F_exp[past_knee], rtol=0.01)


@pytest.mark.slow  # CI time: two implicit runs of 34 steps
def test_the_damping_of_thin_nodes_leaves_each_step_s_equilibrium(monkeypatch):
    """The soft strip to 0.085 B (34 steps: from 0.07 B on, nodes beside the footing's edge have 5-10%
    fill, where Newton's direction is damped), against the same run without the damping (`LM_START`
    = 0: Newton's own steps, which converge up to there): the damped Newton path differs, its
    equilibria do not (the forces within 1e-8 of their largest)."""
    sc = implicit(soft_strip(0.085), 0.125)
    damped = np.asarray(jmpm.simulate(jmpm.Params(), sc).footing_force[:, 0])
    monkeypatch.setattr(implicit_module, "LM_START", 0.0)
    # (another Newton.maxiter, not reached: a new program, traced with the patched constant)
    plain = np.asarray(jmpm.simulate(jmpm.Params(), sc.replace(
        integrator=jmpm.Implicit(newton=jmpm.Newton(maxiter=31)))).footing_force[:, 0])
    assert np.any(damped != plain)
    np.testing.assert_allclose(damped, plain, rtol=0, atol=1e-8 * np.max(np.abs(plain)))


@pytest.mark.slow  # CI time: an iteration count (Newton-Krylov and the chord reach one solution: test_implicit.py)
def test_newton_krylov_follows_a_c_phi_mechanism_in_fewer_iterations_than_the_chord():
    """c-phi 20 Prandtl at h = B/4 in 16 steps: plastic laws take Newton-Krylov steps by default
    (`jmpm.integrators.implicit.newton_linear_for`: GMRES on the exact Jacobian's products, preconditioned by the
    lagged matrix); the chord iteration with that matrix ("direct") reaches the same capacity in three
    times the iterations (3.8 against 12.1 a step, pushed to 0.04 B)."""
    sc = strip_on_weightless_soil(0.25, 20.0, settlement=0.04)
    runs = {m: jmpm.simulate(jmpm.Params(), implicit(sc, sc.t_end / 16, linear=m)) for m in ("auto", "direct")}
    q = {m: float(np.max(np.asarray(r.footing_force[:, 0]))) for m, r in runs.items()}
    assert abs(q["auto"] / q["direct"] - 1) < 1e-7, q
    its = {m: float(r.cg_iterations_per_step) for m, r in runs.items()}
    assert its["auto"] < 5 and its["direct"] > 2 * its["auto"], its


@pytest.mark.slow  # CI: the h = B/4 comparison above
def test_newton_krylov_on_c_phi_prandtl_at_b_over_10():
    """h = B/10 in 32 steps to 0.04 B: Newton-Krylov 4.4 iterations a step, the chord 11.3, the same
    capacity, +8.0% of c N_c: at a plastic mechanism the lagged matrix alone contracts little."""
    fine = strip_on_weightless_soil(0.1, 20.0, settlement=0.04)
    runs = {m: jmpm.simulate(jmpm.Params(), implicit(fine, fine.t_end / 32, linear=m)) for m in ("auto", "direct")}
    q = {m: float(np.max(np.asarray(r.footing_force[:, 0]))) / 0.5 for m, r in runs.items()}
    assert abs(q["auto"] / q["direct"] - 1) < 1e-6, q
    assert 0 < q["auto"] / (n_c(20.0) * 10.0) - 1 < 0.12, q
    its = {m: float(r.cg_iterations_per_step) for m, r in runs.items()}
    assert its["auto"] < 0.6 * its["direct"], its


def saturated_column_under_footing():
    """A saturated elastic column 1 m wide, 4 m high (k = 1e-4 m/s: t_c = H^2 / c_v = 117 s), drained at
    the top through a porous footing (``drained=True``), pushed down 0.0201 m (0.5%) over its whole top in
    the first 1.01 s and then held."""
    H, W, h = 4.0, 1.0, 0.5
    mat = jmpm.Material(E=1.0e4, nu=0.3, rho=1.8, k=1e-4)
    push = jmpm.Table(times=(0.0, 1.0, 1.01), values=(0.02, 0.02, 0.0))
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round(W / h), round(H / h) + 2)),
                      bodies=(jmpm.Rectangle(0, 0, W, H),), material=mat,
                      drainage=jmpm.Drainage(left=False, right=False, bottom=False, top=True),
                      footings=(jmpm.RigidFooting(0.0, W, velocity=push, drained=True),), sensors=((0.25, 2.0),),
                      t_end=300.0, output_interval=5.0)


def test_implicit_footing_on_saturated_soil_relaxes_to_the_drained_force_as_the_explicit_run():
    """The push is nearly undrained (the force 5x the drained one over the first 5 s); as the water
    leaves the force relaxes to the drained W M ln(H / (H - s)) (within 1%; -0.5% at h = 0.5, as the
    explicit run).  Implicit (graded steps up to 2.5 s, 900 steps) and explicit (33 540 steps) agree:
    force within 1% from t = 15 s on (0.4%, falling to 0.03%); over the first two intervals, whose means
    hold the 1 s push and the fast drainage after it, within 6% (-4.7% and +1.0%; -1.6% and +0.9% with
    uniform 0.02 s steps: the graded steps' time error); sensor pressure within 3% of its largest value
    (1.8%)."""
    sc = saturated_column_under_footing()
    imp = jmpm.simulate(jmpm.Params(), implicit(sc, 2.5, steps=jmpm.Graded(growth=1.15)))
    exp = jmpm.simulate(jmpm.Params(), sc.replace(dt="auto"))
    s = float(imp.footing_settlement[-1, 0])
    assert abs(s / 0.0201 - 1) < 1e-9, s
    drained = sc.material.constrained_modulus * 1.0 * math.log(4.0 / (4.0 - s))
    F_imp, F_exp = np.asarray(imp.footing_force[:, 0]), np.asarray(exp.footing_force[:, 0])
    p_imp, p_exp = np.asarray(imp.pore_pressure[:, 0]), np.asarray(exp.pore_pressure[:, 0])
    assert F_imp[1] > 4 * drained and abs(F_imp[-1] / drained - 1) < 0.01, (F_imp[1] / drained, F_imp[-1] / drained)
    np.testing.assert_allclose(F_imp[1:3], F_exp[1:3], rtol=0.06)
    np.testing.assert_allclose(F_imp[3:], F_exp[3:], rtol=0.01)
    assert np.max(np.abs(p_imp - p_exp)) < 0.03 * np.max(p_exp), (p_imp[:4], p_exp[:4])


def test_implicit_force_controlled_footing_over_a_whole_column_settles_as_the_oedometer():
    """A force ramped to F in 1 s and held on the whole top of a dry elastic column, 60 implicit steps:
    the reported force is the applied one, the settlement that of the rate law's 1-D limit,
    s = H (1 - exp(-F / (W M))), within 1% (+0.75%, as the explicit run)."""
    H, W, F = 4.0, 1.0, 100.0
    sc = column_under_footing(0.01, 0.01, h=0.25).replace(
        footings=(jmpm.RigidFooting(0.0, W, force=jmpm.Ramp(F, 1.0)),), t_end=3.0, output_interval=0.1)
    r = jmpm.simulate(jmpm.Params(), implicit(sc, 0.05))
    t = np.asarray(r.times)
    held = t > 1.05
    np.testing.assert_allclose(np.asarray(r.footing_force[:, 0])[held], F, rtol=1e-5)  # (to the Newton tolerance)
    expected = H * (1 - math.exp(-F / (W * sc.material.constrained_modulus)))
    s = np.asarray(r.footing_settlement[:, 0])[held]
    assert np.max(np.abs(s / expected - 1)) < 0.01, (s.min() / expected, s.max() / expected)


def saturated_column_under_load(t_end=300.0):
    """The saturated column of `saturated_column_under_footing` under a rigid footing pushed by a force
    of 20 kN/m ramped over 10 s and held (20 kPa over the whole top: an oedometer, Terzaghi's problem,
    drained at the top through the porous footing)."""
    sc = saturated_column_under_footing()
    return sc.replace(footings=(jmpm.RigidFooting(0.0, 1.0, force=jmpm.Ramp(20.0, 10.0), drained=True),), t_end=t_end,
                      output_interval=10.0, sensors=((0.25, 0.25),))


def test_implicit_force_controlled_footing_on_saturated_soil_consolidates_as_terzaghi():
    """A rigid footing over the whole saturated column under a constant force: the settlement follows
    Terzaghi's (ramp load, compressible water) within 1% from t = 20 s on (at most 0.1%; -2% at the
    ramp's end, 10 s, the drained boundary's early error at 0.5 m cells), the base pressure within 2% of
    the load (0.4%), the footing force is the applied one; 0.8 Newton iterations a step on graded
    steps up to 5 s."""
    from jmpm.analysis.analytic import Terzaghi

    sc = saturated_column_under_load()
    r = jmpm.simulate(jmpm.Params(), implicit(sc, 5.0, steps=jmpm.Graded(growth=1.3)))
    m = sc.material
    ref = Terzaghi(H=4.0, M=m.constrained_modulus, k=m.k, gamma_w=9.81, load=jmpm.Ramp(20.0, 10.0),
                   porosity=m.porosity, Kf=2.2e6)
    t = np.asarray(r.times)
    late = t >= 20.0
    s = np.asarray(r.footing_settlement[:, 0])
    np.testing.assert_allclose(s[late], ref.settlement(t[late]), rtol=0.01)
    p_ref = ref.pressure(np.array([4.0 - 0.25]), t).reshape(-1)
    assert np.max(np.abs(np.asarray(r.pore_pressure[:, 0]) - p_ref)[1:]) < 0.02 * 20.0
    np.testing.assert_allclose(np.asarray(r.footing_force[2:, 0]), 20.0, rtol=1e-6)


@pytest.mark.slow  # CI time: the implicit run's gradients stay in test_implicit.py and test_extension_boundary.py
def test_gradients_through_a_force_controlled_implicit_run_match_finite_differences():
    """d(mean settlement)/d(E, k) of the loaded saturated column to 60 s, by the implicit function
    theorem through the bordered Newton system (its transposed block solve), with B-bar, against central
    differences (1e-6, 3e-6: the differences' own noise).  Run under jit, so that a Newton solve (a
    custom_jvp function) that closed over the model's traced arrays would fail here with a leaked tracer."""
    import jax
    import jax.numpy as jnp

    sc = implicit(saturated_column_under_load(60.0).replace(anti_locking="bbar"), 5.0)

    def settle(E, k):
        return jnp.mean(jmpm.simulate(jmpm.Params(E=E, k=k), sc).footing_settlement[1:, 0])

    g = jax.jit(jax.grad(settle, argnums=(0, 1)))(1.0e4, 1.0e-4)
    f = jax.jit(settle)
    fd_E = (f(1.0e4 + 1.0, 1.0e-4) - f(1.0e4 - 1.0, 1.0e-4)) / 2.0
    fd_k = (f(1.0e4, 1.0e-4 + 1e-8) - f(1.0e4, 1.0e-4 - 1e-8)) / 2e-8
    np.testing.assert_allclose([float(g[0]), float(g[1])], [float(fd_E), float(fd_k)], rtol=1e-4)


def test_implicit_force_control_holds_below_the_capacity_and_fails_clearly_above_it():
    """Prandtl's strip at h = B/4 (capacity q_u = 1.1177 (2 + pi) s_u found under displacement control at
    this cell size, implicit and explicit): 0.9 q_u ramped in 1 s settles and stays (the reported force the
    applied one); 1.1 q_u has no quasi-static equilibrium: the run stops with the Newton failure, whose
    message names the load."""
    sc = strip_on_weightless_soil(0.25, 0.0)
    q_u = 1.1177 * n_c(0.0) * 10.0

    def loaded(frac):
        F = frac * q_u * 0.5  # the half model carries half
        return implicit(sc.replace(footings=(jmpm.RigidFooting(0.0, 0.5, force=jmpm.Ramp(F, 1.0)),), t_end=2.0,
                                   output_interval=0.25), 0.05), F

    scene, F = loaded(0.9)
    r = jmpm.simulate(jmpm.Params(), scene)
    t = np.asarray(r.times)
    np.testing.assert_allclose(np.asarray(r.footing_force[:, 0])[t > 1.1], F, rtol=1e-5)
    s = np.asarray(r.footing_settlement[:, 0])[t > 1.1]
    assert s.max() - s.min() < 1e-3 * s.max(), s
    scene, _ = loaded(1.1)
    with pytest.raises(jmpm.SimulationError, match="beyond the bearing capacity"):
        jmpm.simulate(jmpm.Params(), scene)


@pytest.mark.slow  # CI time (a minute of compilation and Newton; the explicit run's test stays in CI)
def test_implicit_rough_footing_runs_smoothly_across_half_a_cell():
    """The rough strip of the explicit test (h = B/4, Tresca, to a cell's depth) in implicit steps:
    its horizontal rows are the base pair's interpolation, and the other node of each pair takes
    its share of the horizontal push, as the vertical one does; the force rises without a step past
    s = h/2.  (With the nearer node's horizontal row alone and no share the Newton iteration lost
    its way there: status 45.)"""
    sc = rough_strip_to_a_cell()
    before, across = rises_before_and_across_half_a_cell(jmpm.simulate(jmpm.Params(), implicit(sc, sc.output_interval)))
    assert np.all(across > 0) and across.max() < 2 * before.mean(), (before, across)
