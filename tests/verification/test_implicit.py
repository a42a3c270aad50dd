"""The implicit mode (`jmpm.implicit`): its Jacobian, Terzaghi and the FEM reference, the order of its
time discretisation, gradients by the implicit function theorem, and the plumbing (scene files, CLI)."""

import dataclasses
import pathlib
import threading

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jmpm
from jmpm.analysis.analytic import Terzaghi
from jmpm.discretisation import discretize
from jmpm.integrators import implicit
from jmpm.integrators.step import initial_state
from jmpm.problem.scene import ConfigError


def _small_2d(linear="auto", **scene):
    """A 4 x 3 cell block under a strip load: enough for every colour of the Jacobian's pattern; implicit,
    `linear` the Newton steps' linear solver."""
    return jmpm.Scene(
        grid=jmpm.Grid(cell_size=1.0, shape=(6, 5)),
        bodies=(jmpm.Rectangle(0.0, 0.0, 6.0, 4.0),),
        material=jmpm.MohrCoulomb(E=3000.0, nu=0.3, rho=1.8, cohesion=5.0, friction_angle=25.0, dilation_angle=5.0,
                                  k=1e-5),
        loads=(jmpm.SurfaceLoad(0.0, 2.0, jmpm.Ramp(60.0, 10.0)),),
        dt=1.0, t_end=4.0, output_interval=1.0, gravity=True,
        integrator=jmpm.Implicit(newton=jmpm.Newton(linear=linear)), **scene)


@pytest.mark.parametrize("shape_functions, anti_locking, footing",
                         [pytest.param("gimp", "bbar", False, marks=pytest.mark.slow),  # CI time: the footing's
                          ("gimp", "bbar", True),  # couplings are a superset
                          pytest.param("linear", "none", False, marks=pytest.mark.slow)])
def test_coloured_jacobian_is_the_dense_jacobian(shape_functions, anti_locking, footing):
    # after a few steps (plastic points, moved points, pressures): the compressed columns by one jvp per
    # colour, put back in place, equal jax.jacfwd of the residual; with a rigid footing (its columns' free
    # nodes take a share of the driven nodes' forces: one node further)
    scene = _small_2d(shape_functions=shape_functions, anti_locking=anti_locking)
    if footing:  # pushed past the middle of its cell (the lower node driven, the share going up), on a
        # grid taller than the colouring's period of the cells
        scene = scene.replace(grid=jmpm.Grid(cell_size=1.0, shape=(6, 7)), bodies=(jmpm.Rectangle(0.0, 0.0, 6.0, 6.0),),
                              loads=(), footings=(jmpm.RigidFooting(0.0, 2.0, velocity=0.15),))
    model = discretize(scene)
    params = jmpm.Params().resolve(scene, jnp.float64)
    state = initial_state(params, model)
    step = jax.jit(lambda s: implicit.implicit_step(model.integrator, params, model, s))
    for _ in range(4):
        state = step(state)
    assert int(state.status) == 0
    assert float(jnp.max(state.law["eq_plastic_strain"])) > 0  # the tangent is an elasto-plastic one somewhere
    seeds, cols, valid = implicit.model_pattern(model)

    @jax.jit
    def both(state):
        setup = implicit._setup(params, model, state)
        x = implicit._unknowns_guess(model, state, setup) + 1e-4  # off the solution, all unknowns nonzero

        def res(y):
            return implicit._residual(params, model, state, setup, y)[0]

        _, lin = jax.linearize(res, x)
        return jax.jacfwd(res)(x), implicit.coloured_products(lin, jnp.asarray(seeds, x.dtype))

    dense, compressed = (np.asarray(a) for a in both(state))
    vals = np.where(valid, compressed, 0.0)
    n = vals.shape[1]
    rebuilt = np.zeros((n, n))
    np.add.at(rebuilt, (np.broadcast_to(np.arange(n), cols.shape).ravel(), cols.ravel()), vals.ravel())
    assert np.count_nonzero(dense) > 8 * n  # a real 2D coupling pattern
    np.testing.assert_allclose(rebuilt, dense, rtol=0, atol=1e-9 * np.abs(dense).max())


@pytest.mark.slow  # CI time: the iterative and the direct path agree in test_implicit_scaling.py
def test_dense_and_sparse_solvers_agree():
    runs = [jmpm.simulate(jmpm.Params(), _small_2d(jmpm.GMRES(preconditioner=jmpm.Direct(kind))))
            for kind in ("dense", "sparse")]
    np.testing.assert_allclose(runs[0].settlements, runs[1].settlements, rtol=1e-9, atol=1e-12)
    # (the two stop at different iterates within the Newton tolerance, 1e-8 of the residual)
    np.testing.assert_allclose(runs[0].final.p_E, runs[1].final.p_E, rtol=1e-6, atol=1e-9)


def test_sparse_factors_are_made_solved_and_released_on_one_thread(monkeypatch):
    # SuperLU keeps its allocations per thread: factors released on another thread than the one that
    # made them are never given back, and a calibration's memory would grow without end.
    threads = set()
    factorise = implicit._factorise

    def recording(A, splu):
        threads.add(threading.get_ident())
        lu = factorise(A, splu)
        return lu if lu is False else _RecordingFactors(lu, threads)

    monkeypatch.setattr(implicit, "_factorise", recording)
    scene = _small_2d(jmpm.GMRES(preconditioner=jmpm.Direct("sparse")))
    for k in (1e-5, 2e-5):  # more factorisations than are held: some are released
        assert np.all(np.isfinite(jmpm.simulate(jmpm.Params(k=k), scene).final.p_E))
    assert len(threads) == 1 and threading.get_ident() not in threads


class _RecordingFactors:
    def __init__(self, lu, threads):
        self.lu, self.threads = lu, threads

    def solve(self, b, trans="N"):
        self.threads.add(threading.get_ident())
        return self.lu.solve(b, trans=trans)

    def __del__(self, get_ident=threading.get_ident):
        self.threads.add(get_ident())


def _compressed(rng, n, n_seeds):
    """A random compressed matrix (vals, cols, valid) (n_seeds, n) with the diagonal among each row's
    entries, diagonally dominant, and its dense form."""
    cols = np.stack([np.arange(n)] + [rng.permutation(n) for _ in range(n_seeds - 1)])
    valid = np.ones_like(cols, bool)
    for r in range(n):  # one entry per column in each row
        _, first = np.unique(cols[:, r], return_index=True)
        valid[:, r] = np.isin(np.arange(n_seeds), first)
    vals = np.where(valid, rng.normal(size=cols.shape), 0.0)
    vals[0] += 4.0 * n_seeds
    return vals, cols, valid


def _dense(vals, cols):
    A = np.zeros((vals.shape[1],) * 2)
    np.add.at(A, (np.broadcast_to(np.arange(vals.shape[1]), cols.shape), cols), vals)
    return A


def test_row_update_solves_the_factors_with_rows_replaced_and_slots_shifted():
    """A SuperLU factorisation corrected in a few rows (`implicit.row_update`: the rows of a kept matrix
    whose structure changed, and rows damped by a diagonal shift) solves the matrix with those rows
    replaced and shifted, as numpy's dense solve of it; a second update in the same rows (its factor
    solves kept) with other new rows too."""
    rng = np.random.default_rng(3)
    n = 40
    vals, cols, valid = _compressed(rng, n, 7)
    fac = implicit.newton_matrix(jnp.asarray(vals), cols, valid, "sparse")
    fac = dict(fac, **implicit.no_row_update(n, jnp.float64))
    A0 = _dense(np.asarray(fac["vals"]), cols)  # (regularised on the diagonal as factorised)
    changed = np.zeros(n, bool)
    changed[[3, 17, 29]] = True
    rows = changed.copy()
    rows[[5, 17, 38]] = True  # damped rows: two more, one of them (17) also replaced
    b = rng.normal(size=n)
    shift = np.where(rows, rng.uniform(1.0, 5.0, n), 0.0)
    for _ in range(2):
        new_rows = rng.normal(size=(n, n))
        fac = implicit.row_update(fac, cols, jnp.asarray(rows), jnp.asarray(changed),
                                  lambda e, new=new_rows: e @ jnp.asarray(new))
        A = np.where(changed[:, None], new_rows, A0)
        np.testing.assert_allclose(np.asarray(implicit.solve_newton(fac, cols, jnp.asarray(b))), np.linalg.solve(A, b),
                                   rtol=1e-9, atol=1e-12)
        shifted = implicit.with_shift(fac, jnp.asarray(shift))
        np.testing.assert_allclose(np.asarray(implicit.solve_newton(shifted, cols, jnp.asarray(b))),
                                   np.linalg.solve(A + np.diag(shift), b), rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(np.asarray(implicit.row_slots(fac, n)), rows)
    assert int(jnp.sum(fac["row_rows"] >= 0)) == 5 <= implicit.STRUCTURE_KEPT


def test_a_kept_matrix_corrected_in_the_rows_whose_kind_changed_gives_the_rebuilt_answers(monkeypatch):
    """examples/embankment_years.toml over 350 days (SuperLU chord steps): as the clay settles, surface
    cells and nodes change their kind (solved or not, free or following) a few at a time.  The lagged
    matrix is kept through such steps, corrected in those rows (`implicit.row_update`), rather than
    assembled and factorised again: the settlements and pressures are those of the run that rebuilds
    at every change (`STRUCTURE_KEPT` = 0) to the Newton tolerance, with fewer factorisations."""
    examples = pathlib.Path(__file__).resolve().parents[2] / "examples"
    scene = jmpm.load_scene(examples / "embankment_years.toml").replace(t_end=35 * 864000.0)
    runs, factorisations = [], []
    for kept in (implicit.STRUCTURE_KEPT, 0):
        monkeypatch.setattr(implicit, "STRUCTURE_KEPT", kept)
        jax.clear_caches()  # (the constant is read when the step is traced)
        issued = implicit._FACTORS.issued
        runs.append(jmpm.simulate(jmpm.Params(), scene))
        factorisations.append(implicit._FACTORS.issued - issued)
    jax.clear_caches()  # (no program traced with the patched constant outlives the test)
    assert discretize(scene).spec.n_nodes * 2 > jmpm.Direct().dense_max  # (the sparse kind)
    assert float(runs[0].settlements[-1, 0]) > 0.1  # (the centre has settled)
    np.testing.assert_allclose(runs[0].settlements, runs[1].settlements, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(runs[0].pore_pressure, runs[1].pore_pressure, rtol=1e-6, atol=1e-6)
    # (measured 2 against 9; without the correction the chord fails to contract where a row's kind changed,
    # and the matrix is rebuilt after all: 7)
    assert factorisations[0] <= factorisations[1] / 3


def test_refined_solve_reaches_the_solution_where_its_preconditioner_makes_refinement_diverge():
    """The implicit function theorem's solves are refined with the lagged Newton matrix, which can be far
    from the converged step's Jacobian: refinement then diverges (the spectral radius of I - M A above
    one, here 2), and the solve must still reach A^-1 b (numpy's), in both orientations."""
    rng = np.random.default_rng(0)
    n = 12
    A = np.eye(n) * 4.0 + rng.normal(size=(n, n))
    M = np.linalg.inv(A) @ (np.eye(n) * 3.0)  # M A = 3 I: I - M A = -2 I, refinement's residual doubles
    b = rng.normal(size=n)
    assert np.max(np.abs(np.linalg.eigvals(np.eye(n) - M @ A))) > 1.0
    for mat, pre in ((A, M), (A.T, M.T)):
        y = implicit.refined_solve(lambda v, a=mat: jnp.asarray(a) @ v, lambda r, m=pre: jnp.asarray(m) @ r,
                                   jnp.asarray(b), 1e-12, 20)
        np.testing.assert_allclose(np.asarray(y), np.linalg.solve(mat, b), rtol=1e-9, atol=1e-12)


def test_newton_linear_auto_picks_the_chord_for_elasticity_and_krylov_for_plastic_laws():
    pick = implicit.newton_linear_for
    integ = jmpm.Implicit()
    assert pick(integ, jmpm.Material().law) == jmpm.Direct()
    assert pick(integ, jmpm.MohrCoulomb(cohesion=5.0).law) == jmpm.GMRES()
    chord = jmpm.Implicit(newton=jmpm.Newton(linear="direct"))
    assert pick(chord, jmpm.MohrCoulomb(cohesion=5.0).law) == jmpm.Direct()
    with pytest.raises(ConfigError, match="Newton.linear"):
        jmpm.Newton(linear="cg")


def test_newton_krylov_and_chord_steps_reach_the_same_solution():
    # plastic points and pressures (the small block of the Jacobian test): both iterations stop within
    # the Newton tolerance of the same solution
    runs = [jmpm.simulate(jmpm.Params(), _small_2d(m)) for m in ("gmres", "direct")]
    assert float(np.max(runs[0].final.law["eq_plastic_strain"])) > 0
    np.testing.assert_allclose(runs[0].settlements, runs[1].settlements, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(runs[0].final.p_E, runs[1].final.p_E, rtol=1e-6, atol=1e-9)
    assert runs[0].cg_iterations_per_step <= runs[1].cg_iterations_per_step


@pytest.fixture(scope="module")
def column_dt10():
    scene = jmpm.scenes.seed_column(integrator="implicit", dt=10.0, output_interval=50.0)
    return scene, jmpm.simulate(jmpm.Params(), scene)


def test_seed_column_implicit_dt10_matches_terzaghi(column_dt10):
    scene, r = column_dt10
    th = Terzaghi.for_scene(scene)
    t = np.asarray(r.times)
    for T in (250.0, 500.0, 1000.0, 2000.0):
        i = int(np.argmin(np.abs(t - T)))
        s = float(r.settlements[i, 0])
        assert abs(s / th.settlement(T)[0] - 1) < 0.005, (T, s, th.settlement(T)[0])
        depth = 10.0 - scene.sensor_positions[:, 1]
        dp = np.abs(np.asarray(r.pore_pressure[i]) - th.pressure(depth, T)[0])
        assert dp.max() < 0.02 * 50.0, (T, dp)
    # linear consolidation: a few Newton iterations a step on a lagged matrix
    assert r.cg_iterations_per_step < 5


def test_seed_column_implicit_against_fem(column_dt10):
    from jmpm.fem.references import first_tenth, load_reference, reference_path

    scene, r = column_dt10
    ref = load_reference(reference_path("seed_column"))
    t = np.asarray(r.times)
    rows = np.searchsorted(ref["times"], t)
    assert np.allclose(ref["times"][rows], t)
    later = t > first_tenth(scene)
    rel = np.abs(np.asarray(r.settlements)[later, 0] / ref["settlements"][rows][later, 0] - 1)
    assert rel.max() < 0.005, rel.max()


def _settlement_at(scene, T):
    r = jmpm.simulate(jmpm.Params(), scene)
    return float(r.settlements[int(np.argmin(np.abs(np.asarray(r.times) - T))), 0])


def _time_errors(scheme, dts):
    # errors against a run at dt = 2.5 s (BDF2: its own time error is ~0.01%, far below the errors compared)
    # at t = 250 s on the ramp, where the time error is largest
    base = jmpm.scenes.seed_column(integrator="implicit", t_end=250.0, output_interval=50.0)
    ref = _settlement_at(base.replace(dt=2.5), 250.0)
    scene = base.replace(integrator=jmpm.Implicit(scheme=scheme))
    return [_settlement_at(scene.replace(dt=dt), 250.0) - ref for dt in dts]


def test_bdf2_time_error_falls_as_the_second_order():
    bdf2 = _time_errors("bdf2", (50.0, 25.0))
    assert 3.2 < bdf2[0] / bdf2[1] < 5.0, bdf2


@pytest.mark.slow
def test_euler_time_error_falls_as_the_first_order_and_is_the_larger():
    euler = _time_errors("euler", (25.0, 12.5))
    assert 1.7 < euler[0] / euler[1] < 2.3, euler
    assert abs(_time_errors("bdf2", (25.0,))[0]) < abs(euler[0]) / 5  # at dt = 25 s BDF2 is much the better


def test_gradients_through_an_implicit_run_match_finite_differences():
    scene = jmpm.scenes.seed_column(integrator="implicit", dt=25.0, t_end=500.0, output_interval=50.0)

    def mean_settlement(E, k):
        return jnp.mean(jmpm.simulate(jmpm.Params(E=E, k=k), scene).settlements[:, 0])

    E0, k0 = 4350.0, 5.52e-5
    g = jax.grad(mean_settlement, argnums=(0, 1))(E0, k0)
    for i, (v, h) in enumerate(((E0, E0 * 1e-5), (k0, k0 * 1e-5))):
        args_p = (v + h, k0) if i == 0 else (E0, v + h)
        args_m = (v - h, k0) if i == 0 else (E0, v - h)
        fd = (float(mean_settlement(*args_p)) - float(mean_settlement(*args_m))) / (2 * h)
        assert abs(float(g[i]) / fd - 1) < 1e-6, (i, float(g[i]), fd)


def test_strip_footing_implicit_against_fem_through_the_loading():
    from jmpm.fem.references import first_tenth, load_reference, load_scale, reference_path

    base = jmpm.scenes.strip_footing()
    scene = base.replace(integrator="implicit", dt=5.0, t_end=200.0)
    r = jmpm.simulate(jmpm.Params(), scene)
    ref = load_reference(reference_path("strip_footing"))
    t = np.asarray(r.times)
    n = len(t)
    later = t > first_tenth(base)
    q, _ = load_scale(scene)
    names = [g.name for g in scene.gauges]
    for g in ("centre", "edge"):
        i = names.index(g)
        rel = np.abs(np.asarray(r.settlements)[later, i] / ref["settlements"][:n][later, i] - 1)
        assert rel.max() < 0.03, (g, rel.max())
    dp = np.abs(np.asarray(r.pore_pressure)[later] - ref["pore_pressure"][:n][later]).max() / q
    assert dp < 0.03, dp


def _against_fem(name, scene):
    """(settlements, FEM settlements, max |dp| / q) after the first tenth of the loading."""
    from jmpm.fem.references import first_tenth, load_reference, load_scale, reference_path

    r = jmpm.simulate(jmpm.Params(), scene)
    ref = load_reference(reference_path(name))
    t = np.asarray(r.times)
    n = len(t)
    np.testing.assert_allclose(t, ref["times"][:n])
    later = t > first_tenth(getattr(jmpm.scenes, name)())
    q, _ = load_scale(scene)
    dp = np.abs(np.asarray(r.pore_pressure)[later] - ref["pore_pressure"][:n][later]).max() / q
    return np.asarray(r.settlements)[later], ref["settlements"][:n][later], dp


def test_bank_load_implicit_against_fem_through_the_loading_and_early_consolidation():
    # dt = 5 s over the 50 s ramp and the first 250 s of consolidation, the explicit mode's tolerances
    # (its whole history is a slow test)
    scene = jmpm.scenes.bank_load(integrator="implicit", dt=5.0, t_end=300.0)
    s, s_fem, dp = _against_fem("bank_load", scene)
    scale = np.abs(s_fem[:, 0])[:, None]  # the crest moves little: against the load's settlement
    assert np.max(np.abs(s - s_fem) / scale) < 0.03
    assert dp < 0.03, dp


@pytest.mark.slow
def test_bank_load_implicit_against_fem_whole_history():
    s, s_fem, dp = _against_fem("bank_load", jmpm.scenes.bank_load(integrator="implicit", dt=5.0))
    assert np.max(np.abs(s - s_fem) / np.abs(s_fem[:, 0])[:, None]) < 0.03
    assert dp < 0.03, dp


def test_scene_plumbing():
    s = jmpm.scenes.terzaghi(integrator="implicit")
    assert s.integrator == jmpm.Implicit() and s.integrator.implicit
    assert jmpm.Scene(grid=s.grid, bodies=s.bodies, integrator="implicit").integrator.kind == "implicit"
    # dt = "auto" from the consolidation time H^2 / c_v (about 1075 s here) over 200, dividing the interval
    th = Terzaghi.for_scene(s)
    assert s.time_step <= 10.0 ** 2 / th.cv / 200 * (1 + 1e-12)
    assert s.output_interval / s.time_step == round(s.output_interval / s.time_step)
    assert "implicit" in s.describe_time_step()
    assert s.replace(integrator="explicit").time_step < 0.1
    for ft in (jmpm.RigidFooting(0.0, 0.5, velocity=1e-3), jmpm.RigidFooting(0.0, 0.5, force=10.0)):
        assert s.replace(footings=(ft,)).footings == (ft,)  # displacement and force control
    with pytest.raises(ConfigError, match="Scene.integrator"):
        jmpm.scenes.terzaghi(integrator="semi")


def test_scene_file_and_cli(tmp_path):
    from jmpm.cli import main
    from jmpm.problem.scenefile import dump_scene, load_scene

    s = jmpm.scenes.terzaghi(integrator="implicit", dt=50.0, t_end=200.0, output_interval=100.0)
    path = tmp_path / "t.toml"
    path.write_text(dump_scene(s))
    back = load_scene(path)
    assert back == s and back.time_step == 50.0
    path.write_text('time_integration = "implicit"\n' + path.read_text())  # the key of version 0.1
    with pytest.raises(ConfigError, match=r"time_integration is \[integrator\] kind"):
        load_scene(path)
    out = tmp_path / "run.h5"
    assert main(["run", "terzaghi", "--integrator", "implicit", "--t-end", "200", "--output-interval", "100",
                 "--out", str(out)]) in (0, None)
    assert out.exists()


def _newmark(scene, dt, beta=0.25, gamma=0.5):
    return scene.replace(dt=dt, integrator=jmpm.Implicit(dynamics="newmark", beta=beta, gamma=gamma))


def test_newmark_dry_column_rings_as_the_wave_solution():
    # a dry elastic column (H = 10 m, fixed base, roller sides) under a sudden 50 kPa: the top moves as the
    # 1-D wave solution, a triangle between 0 and 2 q H / M with period 4 H / c; trapezoidal Newmark at 2.3x
    # the explicit limit
    base = jmpm.scenes.terzaghi(water=False, t_end=0.6, output_interval=0.01)
    M = jmpm.laws.kinematics.constrained_modulus(4350.0, 0.45)
    c = np.sqrt(M / 1.5)
    implicit_run = jmpm.simulate(jmpm.Params(), _newmark(base, 0.01))
    assert 0.01 > 2.2 * base.stability_limit()
    t, u = np.asarray(implicit_run.times), np.asarray(implicit_run.settlements[:, 0])
    peak = 2 * 50.0 * 10.0 / M
    assert abs(u.max() / peak - 1) < 0.06, (u.max(), peak)
    assert abs(t[np.argmax(u)] / (20.0 / c) - 1) < 0.06, (t[np.argmax(u)], 20.0 / c)
    back = (t > 0.3) & (t < 0.46)  # back near the start after one period (4 H / c = 0.38 s)
    assert u[back].min() < 0.12 * peak
    # (the explicit scheme on the same scene follows the same triangle; at this dt the two differ by a phase
    # of about half a step, up to 6% of the peak on the steep flanks)
    # the quasi-static implicit mode has no inertia: it sits at q H / M from the first step
    static = jmpm.simulate(jmpm.Params(), base.replace(integrator="implicit", dt=0.01))
    np.testing.assert_allclose(np.asarray(static.settlements[1:, 0]), 50.0 * 10.0 / M, rtol=0.02)


def test_newmark_saturated_column_carries_the_undrained_wave():
    # saturated and nearly undrained over 0.05 s: the load travels down as the undrained wave, c_u =
    # sqrt((M + Kf / n) / rho), and the base pressure rings about q with period 4 H / c_u (0.021 s)
    base = jmpm.scenes.terzaghi(t_end=0.05, output_interval=0.0005)
    r = jmpm.simulate(jmpm.Params(), _newmark(base, 0.0005))
    assert int(r.final.status) == 0
    t, p = np.asarray(r.times), np.asarray(r.pore_pressure[:, 0])  # the sensor at the base
    c_u = np.sqrt((jmpm.laws.kinematics.constrained_modulus(4350.0, 0.45) + 2.2e6 / 0.4) / 1.5)
    period = 4 * 10.0 / c_u
    spectrum = np.abs(np.fft.rfft(p - p.mean(), n=8 * len(p)))
    freq = np.fft.rfftfreq(8 * len(p), d=t[1] - t[0])
    assert abs(freq[np.argmax(spectrum)] * period - 1) < 0.08, (1 / freq[np.argmax(spectrum)], period)
    assert p.max() > 1.7 * 50.0  # the reflected wave doubles the load at the base
    whole = t <= 2 * period
    assert abs(np.trapezoid(p[whole], t[whole]) / t[whole][-1] / 50.0 - 1) < 0.15


def test_pressure_jump_stabilisation_removes_the_undrained_checkerboard():
    # nearly undrained steps (k = 5.5e-11 m/s, dt = 25 s) of the bank load: without the stabilisation the
    # partly filled cells at the surface and the bank face take an alternating pressure; with it, none
    from jmpm.solvers.pressure import checkerboard_index

    base = jmpm.scenes.bank_load(integrator="implicit", dt=25.0, t_end=100.0, output_interval=25.0,
                                 output=jmpm.OutputOptions(save_fields=True))
    spec = discretize(base).spec

    def worst(alpha):
        r = jmpm.simulate(jmpm.Params(k=5.52e-11),
                          base.replace(integrator=jmpm.Implicit(pressure_jump=alpha)))
        pc = np.asarray(r.fields["p_cell"])[1:]
        return max(checkerboard_index(spec, p, p != 0, 40.0) for p in pc), np.asarray(r.settlements)

    before, s_before = worst(0.0)
    after, s_after = worst(base.integrator.pressure_jump)
    assert before > 0.05 and after < 0.01, (before, after)
    # the settlement under the load hardly notices
    assert np.abs(s_after[:, 0] - s_before[:, 0]).max() < 0.01 * np.abs(s_before[:, 0]).max()


def test_checkerboard_index_sees_the_mode_and_not_smooth_fields():
    from jmpm.kernels.grid import GridSpec  # noqa: F401  (the spec of a built-in scene is enough)
    from jmpm.solvers.pressure import checkerboard_index

    spec = discretize(jmpm.scenes.strip_footing()).spec
    j, i = np.divmod(np.arange(spec.n_cells), spec.nx)
    everywhere = np.ones(spec.n_cells, bool)
    assert checkerboard_index(spec, 3.0 * (-1.0) ** (i + j) + 10.0, everywhere, 3.0) == pytest.approx(1.0)
    smooth = 50.0 * np.exp(-((i - 4.0) ** 2 + (j - 18.0) ** 2) / 20.0) + 0.01 * i**3
    assert checkerboard_index(spec, smooth, everywhere, 50.0) < 1e-3
    sharp = np.where(i < 4, 50.0, 0.0)  # a jump: three alternating third differences, no more
    assert checkerboard_index(spec, sharp, everywhere, 50.0) == 0.0


def _graded(scene, growth):
    return scene.replace(integrator=dataclasses.replace(scene.integrator, steps=jmpm.Graded(growth)))


def test_graded_steps_restart_at_load_kinks_and_end_on_the_outputs():
    s = _graded(jmpm.scenes.strip_footing(integrator="implicit", dt=25.0, t_end=400.0, output_interval=50.0), 1.3)
    sched = s.step_schedule
    assert sched.shape == (s.n_intervals, s.save_every)
    np.testing.assert_allclose(sched.sum(axis=1), 50.0, rtol=1e-12)  # every interval exactly
    steps = sched[sched > 0]
    ends = np.cumsum(steps)
    assert s.n_steps_taken == len(steps) and steps.max() <= 1.5 * 25.0 + 1e-9
    k = int(np.argmin(np.abs(ends - 100.0)))  # the ramp's end (100 s) is a step end, then a restart
    assert abs(ends[k] - 100.0) < 1e-9 and steps[k + 1] < 0.05 * steps[k]
    cv = 5.52e-5 * jmpm.laws.kinematics.constrained_modulus(4350.0, 0.45) / 9.81
    assert steps[0] == pytest.approx(0.5**2 / (10 * cv)) and steps[k + 1] == pytest.approx(steps[0])
    ratios = steps[1:] / steps[:-1]
    assert np.all(ratios[np.arange(1, len(steps)) != k + 1] <= 1.5 * 1.3 + 1e-9)  # zero-stable BDF2
    with pytest.raises(ConfigError, match="Graded.growth"):
        jmpm.Graded(growth=1.0)  # uniform steps are `jmpm.Uniform()`


def test_graded_steps_resolve_a_sudden_load_that_uniform_steps_miss():
    # Terzaghi under a step load: uniform 50 s steps are 12% off at 50 s; graded steps up to 50 s (75 of
    # them to 3000 s) are within 1% everywhere and match the uniform 10 s run (300 steps) late
    base = jmpm.scenes.terzaghi(integrator="implicit", dt=50.0, output_interval=50.0)
    th = Terzaghi.for_scene(base)
    times = (50.0, 100.0, 250.0, 1000.0, 3000.0)

    def errors(scene):
        r = jmpm.simulate(jmpm.Params(), scene)
        assert int(r.final.status) == 0
        t = np.asarray(r.times)
        return np.array([float(r.settlements[int(np.argmin(np.abs(t - T))), 0]) / th.settlement(T)[0] - 1
                         for T in times])

    uniform, graded = errors(base), errors(_graded(base, 1.3))
    assert abs(uniform[0]) > 0.1
    assert np.abs(graded).max() < 0.01, graded
    assert _graded(base, 1.3).n_steps_taken < 100


def test_graded_steps_run_in_chunks_as_in_one_run():
    """`jmpm.run.simulate.simulate_chunks` (what `jmpm run` writes frame by frame) with graded implicit steps equals one
    `simulate` call: each chunk continues the whole run's schedule (a chunk that restarted it would find
    its steps empty past the first chunk, and the run would stand still)."""
    from jmpm.run.simulate import simulate_chunks

    scene = jmpm.scenes.terzaghi(integrator="implicit", dt=50.0, t_end=600.0, output_interval=50.0)
    scene = _graded(scene, 1.3)
    whole = jmpm.simulate(jmpm.Params(), scene)
    chunks = list(simulate_chunks(jmpm.Params(), scene, frames_per_chunk=4))
    assert len(chunks) == 3
    settle = np.concatenate([c["settlements"] for c in chunks])
    np.testing.assert_allclose(settle, np.asarray(whole.settlements), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("geometry", ["plane_strain", "axisymmetric"])
def test_a_dense_layer_does_not_make_the_nodes_of_a_light_one_thin(geometry):
    """The implicit step holds or ties nodes over little material (`implicit.thin_nodes`) by their
    fill, the material's area over them: a clay under a ballast layer 300 times as dense has the
    force balances of the same clay under a ballast as light as itself (the fill by mass over the
    densest material would call every clay node thin)."""
    def free_components(rho_ballast):
        clay = jmpm.Material(E=5000.0, nu=0.3, rho=1.7, k=1e-8)
        sc = jmpm.Scene(grid=jmpm.Grid(cell_size=0.5, shape=(4, 6)),
                        bodies=(jmpm.Rectangle(0, 0, 2.0, 2.0),
                                jmpm.Rectangle(0, 2.0, 2.0, 2.5, material=dataclasses.replace(clay, rho=rho_ballast))),
                        material=clay, integrator=jmpm.Implicit(), dt=1.0, t_end=1.0, output_interval=1.0,
                        geometry=geometry)
        model = discretize(sc)
        p = jmpm.Params().resolve(sc, jnp.float64)
        return np.asarray(implicit._setup(p, model, initial_state(p, model))["free_I"])

    light, dense = free_components(1.7), free_components(1.7 * 300)
    assert light.sum() > 20
    np.testing.assert_array_equal(dense, light)


def test_a_plate_held_on_sealed_soil_keeps_its_pore_pressure():
    """A saturated column in a sealed, confined box (every wall impermeable, the soil up to the top
    wall) pushed 0.1 mm by a rigid plate and then held: no water can leave, so the pressure stays at
    the undrained p = eps_v K_f / n of the push (550 kPa) for the rest of the run.  The steps after
    the stop change nothing, and Newton's test of the mass balance is measured against the storage
    and flow of the pressure's level (`_mass_floor`), not only against the step's changes, which
    are rounding there (it stopped with status 32 at the first of them)."""
    mat = jmpm.Material(E=1.0e4, nu=0.3, rho=1.8, k=1.0e-4)
    v = 1e-4 / 0.505
    scene = jmpm.Scene(grid=jmpm.Grid(cell_size=0.25, shape=(4, 4)), bodies=(jmpm.Rectangle(0, 0, 1.0, 1.0),),
                       material=mat, walls=jmpm.Walls(left="roller", right="roller", bottom="roller", top="free"),
                       drainage=jmpm.Drainage(left=False, right=False, bottom=False, top=False),
                       footings=(jmpm.RigidFooting(0.0, 1.0, velocity=jmpm.Table((0.0, 0.5, 0.51), (v, v, 0.0))),),
                       sensors=((0.5, 0.5),), integrator=jmpm.Implicit(), dt=0.1, t_end=2.0, output_interval=0.2)
    r = jmpm.simulate(jmpm.Params(), scene)
    p = np.asarray(r.pore_pressure[:, 0])
    undrained = 1e-4 * mat.Kf / mat.porosity
    np.testing.assert_allclose(p[3:], undrained, rtol=1e-3)
