"""The initial state of sloping ground: damped gravity loading (`jmpm.settle_under_gravity`).

References: the K0 start is exact for horizontal layers (the overburden summed by hand in
`tests/verification/test_layers.py`); a slope started from K0 moves when the run starts, one started from the
settled state must not.
"""

import numpy as np
import pytest

import jmpm

SOIL = jmpm.MohrCoulomb(E=2e4, nu=0.3, rho=2.0, k=1e-5, cohesion=10.0, friction_angle=30.0)
SLOPE = jmpm.Polygon(((0, 0), (20, 0), (20, 3), (14, 3), (4, 8), (0, 8)))  # 5 m high, 1:2, on 3 m


def slope(**kw):
    base = dict(grid=jmpm.Grid(cell_size=0.5, shape=(40, 18)), bodies=(SLOPE,), material=SOIL, gravity=True,
                walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                gauges=(jmpm.SettlementGauge(0.0, 4.0, name="crest"),), t_end=2.0, output_interval=0.5,
                output=jmpm.OutputOptions(save_fields=True))
    base.update(kw)
    return jmpm.Scene(**base)


def _moved(r):
    return float(np.max(np.abs(np.asarray(r.fields["u"][-1]))))


@pytest.mark.parametrize("water", [pytest.param(False, marks=pytest.mark.slow), True])
def test_a_slope_settled_under_gravity_stays_at_rest_and_one_from_k0_does_not(water):
    sc = slope(water=water, water_table=5.0 if water else None)
    from_k0 = jmpm.simulate(jmpm.Params(), sc)
    state = jmpm.settle_under_gravity(jmpm.Params(), sc)
    settled = jmpm.simulate(jmpm.Params(), sc, initial=state)
    assert _moved(from_k0) > 1e-3  # millimetres: the K0 state is not in equilibrium on a slope
    assert _moved(settled) < 0.02 * _moved(from_k0), (_moved(settled), _moved(from_k0))
    by_scene = jmpm.simulate(jmpm.Params(), sc.replace(initial_state="settled"))  # the same, chosen by the scene
    np.testing.assert_allclose(np.asarray(by_scene.fields["u"][-1]), np.asarray(settled.fields["u"][-1]), atol=1e-12)
    if water:
        assert float(np.max(np.abs(np.asarray(settled.fields["p"][-1])))) < 0.5  # kPa: no excess pressure
        assert float(np.max(np.abs(np.asarray(from_k0.fields["p"][-1])))) > 2 * float(
            np.max(np.abs(np.asarray(settled.fields["p"][-1]))))


def _overburden(y, top, table, rho, rho_w, g):
    """sigma'_v [kPa, compression negative] of a level layer: rho g above the table, (rho - rho_w) g below."""
    dry = np.clip(top - np.maximum(y, table), 0.0, None)
    wet = np.clip(table - y, 0.0, None)
    return -g * (rho * dry + (rho - rho_w) * wet)


@pytest.mark.parametrize("method", ["damped", "implicit"])
def test_gravity_loading_of_horizontal_ground_gives_the_geostatic_stress(method):
    soil = jmpm.Material(E=1e4, nu=0.3, rho=1.9)
    sc = jmpm.scenes.seed_column(width_cells=2, loads=(), gravity=True, t_end=10.0, water_table=6.0, material=soil,
                                 output=jmpm.OutputOptions(save_fields=True))
    if method == "implicit":
        sc = sc.replace(integrator=jmpm.Implicit(), dt=1.0)
    state = jmpm.settle_under_gravity(jmpm.Params(), sc, method=method)
    model = jmpm.discretisation.discretize(sc)
    y = np.asarray(model.x0_p[:, 1])
    top = max(float(np.max(np.asarray(jmpm.problem.scene.as_polygon(b).vertices)[:, 1])) for b in sc.bodies)
    sv = _overburden(y, top, 6.0, soil.rho, soil.rho_w, model.g)
    sigma = np.asarray(state.sigma_p)
    deep = top - y > 0.5  # below the first half metre
    np.testing.assert_allclose(sigma[deep, 1], sv[deep], rtol=0.01)
    np.testing.assert_allclose(sigma[deep, 0], soil.nu / (1 - soil.nu) * sv[deep], rtol=0.01)  # K0 = nu / (1 - nu)
    assert float(np.max(np.abs(np.asarray(state.u_p)))) == 0.0 and int(state.step) == 0
    run = jmpm.simulate(jmpm.Params(), sc.replace(t_end=2.0, output_interval=1.0), initial=state)
    assert int(run.status) == 0
    assert float(np.max(np.abs(np.asarray(run.fields["u"][-1])))) < 1e-6  # m: at rest in its own integrator


def test_settling_needs_gravity_and_a_state_must_fit_its_scene():
    with pytest.raises(jmpm.ConfigError, match="gravity=True"):
        jmpm.settle_under_gravity(jmpm.Params(), slope(gravity=False))
    column = jmpm.scenes.seed_column(gravity=True, loads=(), t_end=10.0)
    state = jmpm.settle_under_gravity(jmpm.Params(), column, t=1.0)
    with pytest.raises(jmpm.ConfigError, match="not a state of this scene"):
        jmpm.simulate(jmpm.Params(), slope(), initial=state)
    with pytest.raises(jmpm.ConfigError, match="needs gravity"):
        slope(gravity=False, initial_state="settled")
    text = jmpm.problem.scenefile.dump_scene(slope(initial_state="settled"))
    assert jmpm.problem.scenefile.scene_from_text(text).initial_state == "settled"
    with pytest.raises(jmpm.ConfigError, match="Explicit.damping"):
        jmpm.Explicit(damping=1.0)


ELASTIC = jmpm.Material(E=2e4, nu=0.3, rho=2.0, k=1e-5)


def coarse_slope(integrator, **kw):
    """The slope above on 1 m cells, dry, elastic, a 20 kPa crest load ramped over 1 s."""
    return slope(grid=jmpm.Grid(cell_size=1.0, shape=(20, 9)), material=ELASTIC, water=False, integrator=integrator,
                 loads=(jmpm.SurfaceLoad(0.0, 4.0, jmpm.Ramp(20.0, 1.0)),), t_end=2.0, output_interval=1.0,
                 initial_state="settled", **kw)


def test_the_implicit_and_the_damped_explicit_settled_slope_agree():
    """An elastic body has one equilibrium under its weight: both routes must reach it, and a run of each
    integrator from its own settled state must give the same crest settlement under a load."""
    explicit = coarse_slope(jmpm.Explicit(damping=0.7))
    implicit = coarse_slope(jmpm.Implicit(), dt=0.5)
    damped = np.asarray(jmpm.settle_under_gravity(jmpm.Params(), explicit).sigma_p)
    static = np.asarray(jmpm.settle_under_gravity(jmpm.Params(), implicit).sigma_p)
    k0 = np.asarray(jmpm.simulate(jmpm.Params(), explicit.replace(
        initial_state="k0", loads=(), t_end=0.5, output_interval=0.5, output=jmpm.OutputOptions(save_fields=True))
    ).fields["sigma"][0])
    scale = float(np.max(np.abs(damped)))
    assert float(np.max(np.abs(static - k0))) > 0.05 * scale  # the settling changed the K0 stress
    assert float(np.max(np.abs(static - damped))) < 0.01 * scale
    s_ex = float(jmpm.simulate(jmpm.Params(), explicit).settlements[-1, 0])
    s_im = float(jmpm.simulate(jmpm.Params(), implicit).settlements[-1, 0])
    assert s_ex > 1e-3  # m: the load settles the crest by millimetres
    assert abs(s_im - s_ex) < 0.01 * s_ex, (s_im, s_ex)


def fill_on_clay():
    """A fill polygon on saturated soft clay, consolidating in implicit steps of one day."""
    clay = jmpm.Material(E=2000.0, nu=0.3, rho=1.6, k=1e-9)
    fill = jmpm.Polygon(((0, 8), (6, 8), (6, 10), (0, 10)))
    return jmpm.Scene(grid=jmpm.Grid(cell_size=1.0, shape=(16, 11)), bodies=(jmpm.Rectangle(0, 0, 16, 8), fill),
                      material=clay, gravity=True, water_table=8.0, integrator=jmpm.Implicit(), dt=86400.0,
                      t_end=5 * 86400.0, output_interval=86400.0,
                      walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                      gauges=(jmpm.SettlementGauge(0.0, name="centre"),), sensors=((0.5, 4.0),))


@pytest.fixture(scope="module")
def fill_from_k0():
    return jmpm.simulate(jmpm.Params(), fill_on_clay())


@pytest.mark.parametrize("method", ["damped", "implicit"])
def test_an_implicit_run_from_a_settled_fill_on_soft_clay_takes_steps_of_a_day(method, fill_from_k0):
    """Settled by either route (the damped one takes the steps of its own explicit limit, not the
    scene's day), the fill stays at rest, unlike the K0 start, whose stress under the fill is out of balance."""
    sc = fill_on_clay()
    r = jmpm.simulate(jmpm.Params(), sc, initial=jmpm.settle_under_gravity(jmpm.Params(), sc, method=method))
    assert int(r.status) == 0 and int(fill_from_k0.status) == 0
    s, s_k0 = np.asarray(r.settlements[:, 0]), np.asarray(fill_from_k0.settlements[:, 0])
    assert np.all(np.isfinite(s))
    assert float(np.max(np.abs(s))) < 0.1 * float(np.max(np.abs(s_k0)))
    p, p_k0 = np.asarray(r.pore_pressure[:, 0]), np.asarray(fill_from_k0.pore_pressure[:, 0])
    assert float(np.max(np.abs(p))) < 0.1 * float(np.max(np.abs(p_k0)))  # kPa: the fill's weight was carried drained


def test_far_field_k0_gives_a_notch_the_undisturbed_layers_stress_at_its_depth():
    """``initial_state = "k0_far_field"``: in a two-layer ground with a conical notch cut from its top
    at the axis (where a cone is wished in place), every point starts with the geostatic stress of the
    layers at the far side at its level, sigma'_v = -g sum (rho - rho_w) L over the layers above that
    level there (by hand: 0.5 m of a 20 Mg/m3 top layer, then the clay), and sigma'_h = K0 sigma'_v
    with its own material's K0; with "k0" the points under the notch have only the clay above them."""
    from jmpm.discretisation import discretize
    from jmpm.integrators.explicit import geostatic_stress

    clay = jmpm.Material(E=5000.0, nu=0.3, rho=1.7, k=1e-8)
    top = jmpm.Material(E=5000.0, nu=0.25, rho=20.0, k=1e-4)
    notch = ((0.0, 0.0), (2.0, 0.0), (2.0, 1.5), (0.5, 1.5), (0.0, 0.7))
    sc = jmpm.Scene(grid=jmpm.Grid(cell_size=0.25, shape=(8, 10)),
                    bodies=(jmpm.Polygon(notch), jmpm.Rectangle(0.5, 1.5, 2.0, 2.0, material=top)), material=clay,
                    initial_state="k0_far_field", dt=0.01, t_end=0.01, output_interval=0.01)
    g = sc.g
    for state, far in (("k0_far_field", True), ("k0", False)):
        model = discretize(sc.replace(initial_state=state))
        sig = np.asarray(geostatic_stress(jmpm.Params().resolve(sc, np.float64), model))
        x = np.asarray(model.x0_p)
        clay_p = np.asarray(model.material_p) == 0
        under = clay_p & (x[:, 0] < 0.25) & (x[:, 1] < 0.6)  # below the notch
        y = x[under, 1]
        by_layers = -g * ((20.0 - 1.0) * 0.5 + (1.7 - 1.0) * (1.5 - y))
        if far:
            np.testing.assert_allclose(sig[under, 1], by_layers, rtol=1e-12)
            np.testing.assert_allclose(sig[under, 0], 0.3 / 0.7 * by_layers, rtol=1e-12)
            ballast = ~clay_p
            yb = x[ballast, 1]
            np.testing.assert_allclose(sig[ballast, 1], -g * (20.0 - 1.0) * (2.0 - yb), rtol=1e-12)
            np.testing.assert_allclose(sig[ballast, 0], 0.25 / 0.75 * sig[ballast, 1], rtol=1e-12)
        else:
            assert np.all(sig[under, 1] > 0.5 * by_layers)  # not even half the weight of the layers
    with pytest.raises(jmpm.ConfigError, match="k0_far_field"):
        sc.replace(initial_state="k0_farfield")
