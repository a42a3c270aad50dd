"""Staged construction (`jmpm.Stage`): a fill placed in two lifts on a clay layer, an excavation.

The references are computed here, independently of the solver: one-dimensional consolidation of the
clay (drained top, impermeable base, compressible pore water) under the staged load, by superposition
of the Terzaghi series of each lift's ramp; the 1-D elastic rebound of an excavation; the weight of the
bodies in place.  The column is laterally confined (roller walls): the centre of a wide fill.
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import jmpm
from jmpm.discretisation import activation_weights, discretize, presence

CLAY = dict(E=2000.0, nu=0.3, rho=1.8)  # kPa, -, Mg/m3
FILL = dict(E=5000.0, nu=0.3, rho=2.0)
H, LIFT = 2.0, 0.5  # m: the clay layer, each lift


def ramp_consolidation(z, t, lifts, *, E, nu, k, porosity=0.4, Kf=2.2e6, gamma_w=9.81, height=H, modes=400):
    """1-D consolidation of a layer of height `height` [m] (drained at z = 0, its top; impermeable at its
    base) under a surface load made of linear ramps `lifts` [(t0 [s], t1 [s], dq [kPa]), ...].

    With S = 1/M + n/Kf, c_v = k / (gamma_w S), B = 1 / (M S), each Fourier mode sin(m_i z / H),
    m_i = pi (2i + 1) / 2, decays at lambda_i = c_v m_i^2 / H^2 and is driven by B dq/dt; a ramp of rate
    r from t0 to t1 adds B r / lambda_i (1 - e^{-lambda_i (t - t0)}) while it rises and
    B r / lambda_i (e^{-lambda_i (t - t1)} - e^{-lambda_i (t - t0)}) after.  Returns the excess pore
    pressure at depth z [kPa] and the settlement of the top, int_0^H (q - u) / M dz [m], at times t."""
    M = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    S = 1.0 / M + porosity / Kf
    cv, B = k / (gamma_w * S), 1.0 / (M * S)
    t = np.atleast_1d(np.asarray(t, float))[:, None]
    m = np.pi * (2 * np.arange(modes) + 1) / 2
    lam = cv * m**2 / height**2
    a, q = np.zeros((t.shape[0], modes)), np.zeros(t.shape[0])
    for t0, t1, dq in lifts:
        r = dq / (t1 - t0)
        rising = B * r / lam * (1 - np.exp(-lam * np.clip(t - t0, 0, None)))
        after = B * r / lam * (np.exp(-lam * np.clip(t - t1, 0, None)) - np.exp(-lam * np.clip(t - t0, 0, None)))
        a += np.where(t <= t0, 0.0, np.where(t <= t1, rising, after))
        q += dq * np.clip((t[:, 0] - t0) / (t1 - t0), 0, 1)
    u = (a * 2 / m * np.sin(m * z / height)).sum(axis=1)
    settlement = (q * height - (a * 2 / m * height / m).sum(axis=1)) / M
    return u, settlement


def staged_fill(integrator, k_clay, k_fill, t_ramp, ramps=8, cell=0.25, gap=None):
    """The clay column (2 cells wide, water table at its top) with two lifts of fill, each placed over
    `t_ramp` [s], the second starting at 2 t_ramp (`gap` after the first's end), run for `ramps` x
    t_ramp; a settlement plate on the clay's top, a sensor at mid-depth."""
    clay = jmpm.Material(k=k_clay, **CLAY)
    fill = jmpm.Material(k=k_fill, **FILL)
    width = 2 * cell
    gap = t_ramp if gap is None else gap
    return jmpm.Scene(
        grid=jmpm.Grid(cell_size=cell, shape=(2, round((H + 3 * LIFT) / cell))),
        bodies=(jmpm.Rectangle(0.0, 0.0, width, H),
                jmpm.Rectangle(0.0, H, width, H + LIFT, material=fill, name="lift 1"),
                jmpm.Rectangle(0.0, H + LIFT, width, H + 2 * LIFT, material=fill, name="lift 2")),
        material=clay, gravity=True, water_table=H,
        stages=(jmpm.Stage(0.0, t_ramp, activate=("lift 1",)),
                jmpm.Stage(t_ramp + gap, t_ramp, activate="lift 2")),
        gauges=(jmpm.SettlementGauge(0.0, width),), sensors=((cell / 2, H / 2 + cell / 2),),
        dt="auto", t_end=ramps * t_ramp, output_interval=t_ramp / 2, integrator=integrator,
        output=jmpm.OutputOptions(save_fields=True))


def lift_load(scene):
    """The vertical stress [kPa] one lift adds on the clay: its full unit weight (above the water table)."""
    return FILL["rho"] * scene.g * LIFT


def lifts_of(scene):
    return [(s.start, s.end, lift_load(scene)) for s in scene.stages]


# the implicit run: a clay of k = 1e-6 m/s (t_c = H^2 / c_v ~ 4 h) under a fill 1e4 times more permeable;
# the explicit one (its step ~ 7 ms): k = 1e-5 m/s (t_c ~ 25 min), a fill 200 times more permeable, lifts
# over 100 s, to the end of the second lift (T_v = 0.2)
CASES = {"implicit": (jmpm.Implicit(), 1e-6, 1e-2, 1000.0), "explicit": (jmpm.Explicit(), 1e-5, 2e-3, 100.0, 3)}


@pytest.fixture(scope="module")
def runs():
    out = {}

    def run(kind):
        if kind not in out:
            scene = staged_fill(*CASES[kind])
            out[kind] = (scene, jmpm.simulate(jmpm.Params(), scene))
        return out[kind]

    return run


@pytest.mark.parametrize("kind", ["implicit", "explicit"])
def test_staged_fill_matches_one_dimensional_consolidation(runs, kind):
    scene, r = runs(kind)
    t = np.asarray(r.times)
    clay = scene.material
    u_ref, s_ref = ramp_consolidation(H - scene.sensors[0][1], t, lifts_of(scene), E=clay.E, nu=clay.nu, k=clay.k)
    assert s_ref[-1] > 0.2 * 2 * lift_load(scene) * H / clay.constrained_modulus  # consolidation under way
    settle, pp = np.asarray(r.settlement), np.asarray(r.pore_pressure)[:, 0]
    # before the first lift nothing moves; the second lift's weight reaches the clay only from its stage
    assert abs(settle[0]) < 1e-12 and abs(pp[0]) < 1e-9
    np.testing.assert_allclose(settle, s_ref, rtol=0, atol=0.03 * s_ref.max())
    np.testing.assert_allclose(pp, u_ref, rtol=0, atol=0.03 * u_ref.max())
    # the second lift raises the pressure again: its peak is at that lift's end
    start2, end2 = (int(np.argmin(np.abs(t - x))) for x in (scene.stages[1].start, scene.stages[1].end))
    assert pp[end2] > pp[start2] + 0.3 * lift_load(scene) and np.argmax(pp) == end2 == np.argmax(u_ref)


def test_inactive_lift_carries_no_weight(runs):
    # between the lifts, the total vertical stress on the clay's base is the clay's buoyant weight and
    # one lift's: lift 2, not yet placed, weighs nothing (equilibrium of the column, quasi-static)
    scene, r = runs("implicit")
    t = np.asarray(r.times)
    f = int(np.argmin(np.abs(t - 1.5 * scene.stages[0].duration)))
    assert scene.stages[0].end < t[f] < scene.stages[1].start
    x, sigma, p = (np.asarray(r.fields[k][f]) for k in ("x", "sigma", "p"))
    base = x[:, 1] < x[:, 1].min() + 1e-9
    total = -sigma[base, 1] + p[base]  # compression positive, excess over the hydrostatic
    buoyant = (CLAY["rho"] - scene.material.rho_w) * scene.g
    expected = buoyant * (H - x[base, 1]) + lift_load(scene)
    np.testing.assert_allclose(total, expected, rtol=2e-3)


def test_inactive_body_has_no_mass():
    scene = staged_fill(*CASES["implicit"])
    model = discretize(scene)
    rho = np.where(np.asarray(model.material_p) == 0, CLAY["rho"], FILL["rho"])
    vol = np.asarray(model.vol0_p)
    clay_mass = CLAY["rho"] * H * 2 * scene.grid.cell_size
    lift_mass = FILL["rho"] * LIFT * 2 * scene.grid.cell_size
    for t, expected in ((0.0, clay_mass), (0.5 * scene.stages[0].duration, clay_mass + lift_mass),
                        (scene.stages[1].start + 1.0, clay_mass + 2 * lift_mass)):
        on = np.asarray(presence(activation_weights(model, jnp.asarray(t))))
        assert float(np.sum(on * rho * vol)) == pytest.approx(expected, rel=1e-12)


def test_drained_fill_does_not_set_the_implicit_step():
    # a soft clay (k = 1e-9 m/s) under a drained fill (k = 1e-5 m/s) for 180 days: dt = "auto" comes from
    # the clay's consolidation, as without the fill (a surface load of its weight instead)
    day = 86400.0
    with_fill = staged_fill(jmpm.Implicit(), 1e-9, 1e-5, 10 * day, cell=0.5).replace(t_end=180 * day,
                                                                                       output_interval=10 * day)
    clay_only = with_fill.replace(bodies=with_fill.bodies[:1], stages=(),
                                  loads=(jmpm.SurfaceLoad(0.0, 1.0, jmpm.Ramp(2 * lift_load(with_fill), 10 * day)),))
    n_fill, n_clay = (s.t_end / float(s.time_step) for s in (with_fill, clay_only))
    assert n_clay > 10  # the clay's time scale sets a real number of steps
    assert abs(n_fill - n_clay) <= 0.1 * n_clay


def excavation(water):
    """A clay layer (dry, or saturated with k = 1e-3 m/s) whose top 0.5 m, of the same clay, is excavated from
    100 s over 100 s."""
    cell = 0.25
    clay = jmpm.Material(k=1e-3, **CLAY)
    return jmpm.Scene(
        grid=jmpm.Grid(cell_size=cell, shape=(2, round((H + 2 * LIFT) / cell))),
        bodies=(jmpm.Rectangle(0.0, 0.0, 2 * cell, H), jmpm.Rectangle(0.0, H, 2 * cell, H + LIFT, name="dig")),
        material=clay, gravity=True, water=water,
        stages=(jmpm.Stage(100.0, 100.0, deactivate=("dig",), name="excavation"),),
        gauges=(jmpm.SettlementGauge(0.0, 2 * cell),),
        dt="auto", t_end=400.0, output_interval=50.0, integrator=jmpm.Implicit())


def test_excavation_unloads_the_ground():
    # removing the top 0.5 m lifts the ground below by the 1-D elastic rebound of its weight,
    # gamma h H / M (dry: the full unit weight), after nothing before the stage
    scene = excavation(water=False)
    r = jmpm.simulate(jmpm.Params(), scene)
    settle = np.asarray(r.settlement)
    t = np.asarray(r.times)
    rebound = CLAY["rho"] * scene.g * LIFT * H / scene.material.constrained_modulus
    assert np.all(np.abs(settle[t <= 100.0]) < 1e-12)
    assert settle[-1] < 0  # heave: the ground rises
    assert -settle[-1] == pytest.approx(rebound, rel=0.03)
    assert math.isclose(-settle[np.isclose(t, 150.0)][0], 0.5 * rebound, rel_tol=0.05)  # it ramps out linearly
