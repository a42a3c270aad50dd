"""The forward solver against Terzaghi, in 1D and 2D, and its error reporting."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jmpm
from jmpm.analysis.analytic import Terzaghi

CHECK_TIMES = (250.0, 500.0, 1000.0, 2000.0)
DT = 0.008  # s; inside the measured stability limit for 0.5 m cells (about 0.0089 s)


def _errors(scene, result, times=CHECK_TIMES):
    th = Terzaghi.for_scene(scene)
    t = np.asarray(result.times)
    s_err, p_err = [], []
    for tq in times:
        i = int(np.argmin(np.abs(t - tq)))
        assert abs(t[i] - tq) < 1e-9
        s_th = th.settlement(tq)[0]
        s_err.append((float(result.settlement[i]) - s_th) / s_th)
        z = 10.0 - scene.sensor_positions[:, 1]
        p_err.append(np.max(np.abs(np.asarray(result.pore_pressure[i]) - th.pressure(z, tq)[0])) / 50.0)
    return np.array(s_err), np.array(p_err)


@pytest.fixture(scope="module")
def seed_run():
    scene = jmpm.scenes.seed_column(cell_size=0.5, points_per_cell=2, dt=DT, t_end=2000.0)
    return scene, jmpm.simulate(jmpm.Params(E=4350.0, nu=0.45, k=5.52e-5), scene)


def test_seed_column_matches_terzaghi_ramp(seed_run):
    scene, result = seed_run
    s_err, p_err = _errors(scene, result)
    assert np.all(np.abs(s_err) < 0.005), s_err
    assert np.all(p_err < 0.02), p_err
    assert int(result.status) == 0


@pytest.mark.slow  # CI time; the large-strain column's refinement test stays
def test_halving_the_cell_size_does_not_increase_the_error(seed_run):
    scene, result = seed_run
    fine = jmpm.scenes.seed_column(cell_size=0.25, points_per_cell=2, dt=DT / 2, t_end=1000.0)
    s_coarse, _ = _errors(scene, result, CHECK_TIMES[:3])
    s_fine, _ = _errors(fine, jmpm.simulate(jmpm.Params(), fine), CHECK_TIMES[:3])
    assert np.max(np.abs(s_fine)) <= np.max(np.abs(s_coarse))
    assert np.all(np.abs(s_fine) <= np.abs(s_coarse) + 1e-5)


def test_instantaneous_load_matches_terzaghi():
    scene = jmpm.scenes.terzaghi(dt=DT, t_end=1000.0, output_interval=50.0)
    r = jmpm.simulate(jmpm.Params(), scene)
    th = Terzaghi.for_scene(scene)
    t = np.asarray(r.times)
    later = t >= 100.0  # after the first tenth of the consolidation time
    s_th = th.settlement(t)
    assert np.max(np.abs(np.asarray(r.settlement)[later] / s_th[later] - 1)) < 0.01
    z = 10.0 - scene.sensor_positions[:, 1]
    assert np.max(np.abs(np.asarray(r.pore_pressure)[later] - th.pressure(z, t[later]))) < 0.02 * 50.0


@pytest.mark.slow  # (a column four cells wide at 20% strain stays uniform: tests/verification/test_large_strain.py)
def test_column_width_does_not_change_the_answer():
    results = []
    for w in (1, 2, 4):
        scene = jmpm.scenes.seed_column(dt=DT, t_end=500.0, output_interval=50.0, width_cells=w,
                                        output=jmpm.OutputOptions(save_fields=True))
        results.append(jmpm.simulate(jmpm.Params(), scene))
    base = np.asarray(results[0].settlement)
    for r in results[1:]:
        np.testing.assert_allclose(np.asarray(r.settlement), base, rtol=1e-3)
        p_cell = np.asarray(r.fields["p_cell"][-1])  # (n_cells,) on the (ny, nx) layout
        nx = r.scene.grid.shape[0]
        rows = p_cell.reshape(-1, nx)
        spread = rows.max(axis=1) - rows.min(axis=1)
        assert spread.max() < 1e-6 * 50.0  # laterally uniform


def test_changing_params_does_not_recompile():
    scene = jmpm.scenes.seed_column(dt=DT, t_end=40.0, output_interval=20.0)
    jmpm.simulate(jmpm.Params(), scene)
    before = jmpm.simulate_cache_size()
    r1 = jmpm.simulate(jmpm.Params(E=5000.0, k=1e-4), scene)
    r2 = jmpm.simulate(jmpm.Params(E=3000.0, nu=0.3), scene)
    assert jmpm.simulate_cache_size() == before
    assert float(r1.settlement[-1]) != float(r2.settlement[-1])
    jmpm.simulate(jmpm.Params(), scene.replace(t_end=60.0))
    assert jmpm.simulate_cache_size() == before + 1  # a new number of frames is a new program


# -- failures are never silent ------------------------------------------------------------------


def test_dt_beyond_the_stability_limit_is_refused_with_a_stable_dt():
    scene = jmpm.scenes.seed_column(dt=0.02, t_end=20.0)
    with pytest.raises(jmpm.ConfigError, match=r"stability limit.*use dt <="):
        jmpm.simulate(jmpm.Params(), scene)


def test_an_unstable_run_stops_with_an_error():
    scene = jmpm.scenes.seed_column(dt=0.02, t_end=200.0, output_interval=20.0)
    with pytest.raises(jmpm.SimulationError, match="unstable"):
        jmpm.simulate(jmpm.Params(), scene, check_stability=False)  # past the up-front refusal


def test_nonpositive_c_is_refused():
    scene = jmpm.scenes.seed_column(dt=0.001, t_end=1.0, output_interval=0.5)
    with pytest.raises(jmpm.ConfigError, match=r"gamma\*dt - k/g"):
        jmpm.simulate(jmpm.Params(k=0.1), scene)
    # dt = "auto" says why no step works: the limit of so permeable a soil is below k/(g gamma)
    with pytest.raises(jmpm.ConfigError, match=r"dt='auto' found no step.*so permeable"):
        jmpm.simulate(jmpm.Params(k=0.1), scene.replace(dt="auto"))


def test_unconverged_pressure_solve_is_reported():
    scene = jmpm.scenes.seed_column(dt=DT, t_end=8.0, output_interval=8.0, width_cells=2,
                                    pressure_solver=jmpm.CG(tol=1e-12, maxiter=1, preconditioner="jacobi"))
    with pytest.raises(jmpm.SimulationError, match="CG"):
        jmpm.simulate(jmpm.Params(), scene)


def test_particles_leaving_the_grid_are_reported():
    scene = jmpm.scenes.seed_column(dt=DT, t_end=4.0, output_interval=0.4, gravity=True, loads=(),
                                    walls=jmpm.Walls(left="roller", right="roller", bottom="free", top="free"))
    with pytest.raises(jmpm.SimulationError, match="left the grid"):
        jmpm.simulate(jmpm.Params(), scene)


def test_bad_parameters_are_refused():
    scene = jmpm.scenes.seed_column(dt=DT, t_end=8.0, output_interval=8.0)
    for bad, msg in ((dict(E=-1.0), r"params\.E .*must be > 0"), (dict(nu=0.5), r"params\.nu"), (dict(k=float("nan")), "not finite")):
        with pytest.raises(jmpm.ConfigError, match=msg):
            jmpm.simulate(jmpm.Params(**bad), scene)


def test_failure_under_a_transformation_raises_at_run_time():
    scene = jmpm.scenes.seed_column(dt=DT, t_end=8.0, output_interval=8.0, width_cells=2,
                                    pressure_solver=jmpm.CG(tol=1e-12, maxiter=1, preconditioner="jacobi"))
    with pytest.raises(jax.errors.JaxRuntimeError, match=r"SimulationError: simulation failed.*\(CG\) did not converge"):
        jax.jit(lambda E: jmpm.simulate(jmpm.Params(E=E), scene).settlement[-1])(jnp.asarray(4350.0)).block_until_ready()


def test_gravity_starts_in_geostatic_equilibrium():
    scene = jmpm.scenes.seed_column(dt=DT, t_end=20.0, output_interval=4.0, gravity=True, loads=())
    r = jmpm.simulate(jmpm.Params(), scene)
    # no load, geostatic start: nothing should move or pressurise beyond discretisation noise
    assert np.max(np.abs(np.asarray(r.settlement))) < 1e-4
    assert np.max(np.abs(np.asarray(r.pore_pressure))) < 0.5


@pytest.mark.slow  # CI time; the multigrid stencil and cycle tests of test_pressure stay
def test_multigrid_and_jacobi_preconditioners_give_the_same_answer():
    runs = []
    for pre in ("jacobi", "multigrid"):
        scene = jmpm.scenes.seed_column(dt=DT, t_end=160.0, output_interval=40.0, width_cells=2,
                                        pressure_solver=jmpm.CG(preconditioner=pre))
        runs.append(jmpm.simulate(jmpm.Params(), scene))
    np.testing.assert_allclose(np.asarray(runs[1].settlement), np.asarray(runs[0].settlement), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(runs[1].pore_pressure), np.asarray(runs[0].pore_pressure), atol=1e-4)


def test_auto_dt_is_stable_divides_the_output_interval_and_is_logged(caplog):
    import logging

    scene = jmpm.scenes.seed_column(dt="auto", t_end=40.0)
    dt = scene.time_step
    assert dt <= jmpm.stable_dt(scene) * (1 + 1e-12)
    assert abs(scene.output_interval / dt - round(scene.output_interval / dt)) < 1e-9
    assert dt > 0.8 * jmpm.stable_dt(scene)
    with caplog.at_level(logging.INFO, logger="jmpm"):
        r = jmpm.simulate(jmpm.Params(), scene)
    assert "dt='auto': dt = 0.00806452 s" in caplog.text  # the run says what it chose
    assert int(r.status) == 0
    with pytest.raises(jmpm.ConfigError, match="'auto'"):
        jmpm.scenes.seed_column(dt="fast")


@pytest.mark.parametrize("width, pre, water", [pytest.param(1, "auto", True, marks=pytest.mark.slow),
                                                pytest.param(2, "jacobi", True, marks=pytest.mark.slow),
                                                (4, "multigrid", True), pytest.param(2, "auto", False, marks=pytest.mark.slow)])
def test_float32_runs_on_every_solver_path_and_stays_float32(width, pre, water):
    """Direct (a column), Jacobi-CG, multigrid-CG and dry: float32 when asked for, close to float64,
    with no implicit dtype promotion anywhere in the solver (strict mode)."""
    scene = jmpm.scenes.terzaghi(cell_size=1.0, t_end=40.0, output_interval=20.0, width_cells=width,
                                 pressure_solver=jmpm.CG(preconditioner=pre), water=water)
    with jax.numpy_dtype_promotion("strict"):
        r32 = jmpm.simulate(jmpm.Params(), scene, dtype="float32")
        r64 = jmpm.simulate(jmpm.Params(), scene)
    assert r32.precision == "float32" and r64.precision == "float64"
    assert r32.settlements.dtype == jnp.float32 and r32.final.p_E.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(r32.settlement[1:]), np.asarray(r64.settlement[1:]), rtol=5e-3)
    with pytest.raises(jmpm.ConfigError, match="dtype"):
        jmpm.simulate(jmpm.Params(), scene, dtype="float16")


def test_reverse_mode_memory_grows_by_a_state_per_step_not_by_its_intermediates():
    """Checkpointing policy (simulate module docstring): a frame's steps keep their states only.
    The compiled gradient's buffers (XLA's buffer assignment, nothing run) for one frame of 100 and
    of 400 steps differ by about 300 states; keeping each step's intermediates instead costs ~20x
    a state per step (374 against 20 MiB for 10^6 steps of seed_column)."""
    from jmpm.discretisation import discretize
    from jmpm.integrators.step import initial_state

    def temp_bytes(steps):
        scene = jmpm.scenes.seed_column(dt=0.008, t_end=steps * 0.008, output_interval=steps * 0.008)

        def loss(x):
            return jnp.sum(jmpm.simulate(jmpm.Params(E=jnp.exp(x)), scene, throw=False).settlement ** 2)

        return jax.jit(jax.grad(loss)).lower(jnp.log(4350.0)).compile().memory_analysis().temp_size_in_bytes

    scene = jmpm.scenes.seed_column()
    model = discretize(scene, jnp.float64)
    state_bytes = sum(a.nbytes for a in jax.tree_util.tree_leaves(initial_state(jmpm.Params().resolve(scene, jnp.float64), model)))
    per_step = (temp_bytes(400) - temp_bytes(100)) / 300
    assert per_step < 3 * state_bytes, (per_step, state_bytes)


def test_reverse_mode_plans_give_the_same_gradient_and_keep_what_they_say():
    """`jmpm.Checkpoint`: "steps" keeps every step's state, "frames" a state per frame
    plus one frame's steps (the gradient is the same); "auto" takes "steps" within its budget."""
    from jmpm.discretisation import discretize
    from jmpm.integrators.step import initial_state
    from jmpm.run.simulate import checkpoint_plan

    base = jmpm.scenes.seed_column(dt=0.008, t_end=40 * 25 * 0.008, output_interval=25 * 0.008)
    model = discretize(base, jnp.float64)
    state_bytes = sum(a.nbytes for a in jax.tree_util.tree_leaves(initial_state(jmpm.Params().resolve(base, jnp.float64), model)))

    def compiled(plan):
        scene = base.replace(adjoint=jmpm.Checkpoint(plan=plan))

        def loss(x):
            r = jmpm.simulate(jmpm.Params(k=jnp.exp(x[0]), E=jnp.exp(x[1])), scene, throw=False)
            return jnp.sum(r.settlement ** 2) + 1e-4 * jnp.sum(r.pore_pressure ** 2)

        return jax.jit(jax.grad(loss)).lower(jnp.log(jnp.array([5.52e-5, 4350.0]))).compile()

    x = jnp.log(jnp.array([5.52e-5, 4350.0]))
    steps, frames = compiled("steps"), compiled("frames")
    np.testing.assert_allclose(np.asarray(steps(x)), np.asarray(frames(x)), rtol=1e-12)
    kept_steps = steps.memory_analysis().temp_size_in_bytes
    kept_frames = frames.memory_analysis().temp_size_in_bytes
    assert kept_steps > 0.9 * 1000 * state_bytes, (kept_steps, state_bytes)  # 1000 steps' states
    assert kept_frames < 0.5 * 1000 * state_bytes, (kept_frames, state_bytes)  # 40 frames + 25 steps
    state0 = initial_state(jmpm.Params().resolve(base, jnp.float64), model)
    assert checkpoint_plan(model, state0) == ("steps", pytest.approx(1000 * state_bytes / 2**20))
    small = dataclasses.replace(model, adjoint=jmpm.Checkpoint(memory_mib=1.0))
    assert checkpoint_plan(small, state0) == ("frames", pytest.approx(65 * state_bytes / 2**20))
    batch = dataclasses.replace(model, batch_members=1000)
    assert checkpoint_plan(batch, state0)[0] == "frames"  # 1000 members x 10 MiB > 1 GiB


def test_a_run_of_more_steps_than_max_steps_is_refused_before_it_starts():
    """The explicit column over a year would take ~4e9 steps: refused with the count and the fix for
    its integrator (the implicit mode); `max_steps` raises or lifts the bound."""
    scene = jmpm.scenes.seed_column(t_end=3.0e7, output_interval=1.0e6)
    with pytest.raises(jmpm.ConfigError, match=r"steps .*more than max_steps = 1,000,000.*jmpm.Implicit"):
        jmpm.simulate(jmpm.Params(), scene)
    implicit = scene.replace(integrator=jmpm.Implicit(), dt=1.0)
    with pytest.raises(jmpm.ConfigError, match="take larger steps"):
        jmpm.validate_run(jmpm.Params(), implicit)
    short = jmpm.scenes.seed_column(t_end=20.0, output_interval=10.0)
    with pytest.raises(jmpm.ConfigError, match="max_steps = 100"):
        jmpm.simulate(jmpm.Params(), short, max_steps=100)
    jmpm.validate_run(jmpm.Params(), scene, max_steps=None)  # no bound: the run is left to the user


def test_a_run_with_progress_states_its_steps_compilation_and_estimate_and_gives_the_same_numbers(capsys):
    """`simulate(..., progress=True)` runs in chunks of frames, joined: the same frames, bit for bit, as one
    program; before it runs it states the step count, then the compilation as a stage of its own, then an
    estimate of the time left from the steps done."""
    scene = jmpm.scenes.seed_column(t_end=100.0, output_interval=10.0)
    plain = jmpm.simulate(jmpm.Params(), scene)
    capsys.readouterr()
    shown = jmpm.simulate(jmpm.Params(), scene, progress=True)
    err = capsys.readouterr().err
    assert f"{scene.n_steps:,} steps of {scene.time_step:.6g} s, 11 frames" in err
    assert "compiled in" in err and "estimated wall time left" in err
    assert err.index("steps of") < err.index("compiled in") < err.index("estimated")
    np.testing.assert_array_equal(np.asarray(shown.times), np.asarray(plain.times))
    np.testing.assert_array_equal(np.asarray(shown.settlements), np.asarray(plain.settlements))
    np.testing.assert_array_equal(np.asarray(shown.pore_pressure), np.asarray(plain.pore_pressure))
    with pytest.raises(jmpm.ConfigError, match="throw=True"):
        jmpm.simulate(jmpm.Params(), scene, progress=True, throw=False)


def test_durations_are_written_for_people():
    from jmpm.run.progress import format_seconds  # a helper of the progress messages, not a public name

    assert format_seconds(4.2) == "4.2 s" and format_seconds(42.4) == "42 s"
    assert format_seconds(200.0) == "3 min 20 s" and format_seconds(7500.0) == "2 h 05 min"
