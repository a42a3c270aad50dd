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


def test_gravity_loading_of_horizontal_ground_reproduces_the_overburden():
    sc = jmpm.scenes.seed_column(width_cells=2, loads=(), gravity=True, t_end=10.0, water_table=6.0,
                                 material=jmpm.Material(E=1e4, nu=0.3, rho=1.9), output=jmpm.OutputOptions(save_fields=True))
    k0 = jmpm.simulate(jmpm.Params(), sc.replace(t_end=10.0))
    state = jmpm.settle_under_gravity(jmpm.Params(), sc)
    sv_k0 = np.asarray(k0.fields["sigma"][0][:, 1])
    sv = np.asarray(state.sigma_p[:, 1])
    deep = sv_k0 < -5.0  # below the first half metre
    np.testing.assert_allclose(sv[deep], sv_k0[deep], rtol=0.02)
    assert float(np.max(np.abs(np.asarray(state.u_p)))) == 0.0 and int(state.step) == 0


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
