"""Static specialisation: what a scene does not need is not in its compiled step (jaxpr inspected)."""

import jax
import numpy as np
import pytest

import jmpm
from jmpm.discretisation import discretize
from jmpm.integrators.step import initial_state, step

DT = 0.008


def _jaxpr(scene):
    model = discretize(scene)
    p = jmpm.Params().resolve(scene.material, model.x0_p.dtype)
    return jax.make_jaxpr(step)(p, model, initial_state(p, model)), model


def _primitives(jaxpr):
    """Every primitive name in a closed jaxpr, nested jaxprs (loops, custom solves) included."""
    names = []

    def walk(jx):
        for eqn in jx.eqns:
            names.append(eqn.primitive.name)
            for v in eqn.params.values():
                for sub in v if isinstance(v, (tuple, list)) else (v,):
                    if hasattr(sub, "eqns"):  # a Jaxpr
                        walk(sub)
                    elif hasattr(getattr(sub, "jaxpr", None), "eqns"):  # a ClosedJaxpr
                        walk(sub.jaxpr)

    walk(jaxpr.jaxpr)
    return names


def _unused_leaves(closed, model):
    """Model leaves (by field name) that no equation of the step reads."""
    jx = closed.jaxpr
    used = {id(v) for eqn in jx.eqns for v in eqn.invars} | {id(v) for v in jx.outvars}
    n_params = len(jax.tree_util.tree_leaves(jmpm.Params().resolve(jmpm.Material(), float)))
    names = [f.name for f in model.__dataclass_fields__.values() if not f.metadata.get("static")]
    model_vars = jx.invars[n_params:n_params + len(names)]
    return {n for n, v in zip(names, model_vars) if id(v) not in used}


def test_wet_scene_has_a_pressure_solve_and_a_dry_scene_has_none():
    wet = jmpm.scenes.seed_column(dt=DT, t_end=8.0, output_interval=8.0, width_cells=4)  # multigrid-CG
    prims_wet = _primitives(_jaxpr(wet)[0])
    assert "custom_linear_solve" in prims_wet and "while" in prims_wet
    narrow = _primitives(_jaxpr(wet.replace(grid=jmpm.Grid(cell_size=0.5, shape=(1, 21)),
                                            bodies=(jmpm.Rectangle(0.0, 0.0, 0.5, 10.0),),
                                            loads=(jmpm.SurfaceLoad(0.0, 0.5, jmpm.Step(50.0)),),
                                            gauges=(jmpm.SettlementGauge(0.0, 0.5),), sensors=()))[0])
    assert "custom_jvp_call" in narrow and "tridiagonal_solve" in narrow and "while" not in narrow  # direct
    prims_dry = _primitives(_jaxpr(wet.replace(water=False))[0])
    assert "custom_linear_solve" not in prims_dry and "while" not in prims_dry
    assert len(prims_dry) < 0.6 * len(prims_wet)


def test_no_loads_means_no_load_work_and_no_gravity_no_body_force():
    scene = jmpm.scenes.seed_column(dt=DT, t_end=8.0, output_interval=8.0)
    closed, model = _jaxpr(scene)
    assert not {"load_dir_t", "load_times", "load_values"} & _unused_leaves(closed, model)
    unloaded, model0 = _jaxpr(scene.replace(loads=()))
    assert {"load_dir_t", "load_times", "load_values"} <= _unused_leaves(unloaded, model0)
    n_loaded, n_unloaded = len(_primitives(closed)), len(_primitives(unloaded))
    assert n_unloaded < n_loaded
    n_gravity = len(_primitives(_jaxpr(scene.replace(gravity=True))[0]))
    assert n_loaded < n_gravity  # gravity adds its body force; without it there is none


def test_outputs_are_not_computed_inside_the_step():
    scene = jmpm.scenes.seed_column(dt=DT, t_end=8.0, output_interval=8.0)
    closed, model = _jaxpr(scene)
    assert {"gauge_w", "sensor_t"} <= _unused_leaves(closed, model)


def test_dry_elastic_column_settles_to_q_h_over_m():
    """Dry, weightless column under a step load: the static settlement of the rate law in 1-D,
    H (1 - exp(-q / M)) (sigma' = M ln(stretch); q H / M is its small-strain limit)."""
    mat = jmpm.Material()
    scene = jmpm.scenes.terzaghi(dt="auto", t_end=240.0, output_interval=4.0, water=False)
    assert scene.time_step < 0.6 * DT  # the dry skeleton has no implicit water to lean on: a smaller limit
    r = jmpm.simulate(jmpm.Params(), scene)
    M = mat.E * (1 - mat.nu) / ((1 + mat.nu) * (1 - 2 * mat.nu))
    expected = 10.0 * (1.0 - np.exp(-50.0 / M))
    s = np.asarray(r.settlement)
    np.testing.assert_allclose(s[-5:], expected, rtol=1e-4)  # the wave is damped by Newmark (gamma > 1/2)
    assert abs(s[-1] / (50.0 * 10.0 / M) - 1) > 1e-3  # and that is not the small-strain value
    assert np.all(np.asarray(r.pore_pressure) == 0.0) and r.cg_iterations_per_step == 0.0


def test_dry_scene_is_refused_by_the_fem_reference():
    from jmpm import fem

    with pytest.raises(jmpm.ConfigError, match="dry"):
        fem.simulate(None, jmpm.scenes.terzaghi(dt=DT, t_end=8.0, output_interval=8.0, water=False))
