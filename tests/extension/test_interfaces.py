"""The seams new physics plugs into: a constitutive law defined here, outside the package, runs
through `jmpm.simulate`; solver options are part of the compiled program's key; failure bits are
an IntFlag; the time step is a pure function of the scene."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jmpm
from jmpm.laws.base import LinearElastic, tangent


@dataclasses.dataclass(frozen=True)
class StiffenedElastic:
    """A toy law, defined in this test file only: plane-strain linear elasticity written out here
    (not the package's), with the stiffness scaled by `factor`, and a per-particle state that
    accumulates the vertical strain."""

    factor: float
    param_names = ("E", "nu")

    def init_state(self, params, n_p, dtype):
        return {"eps_yy": jnp.zeros((n_p,), dtype)}

    def update(self, params, state, sigma, grad_du, dt):
        E, nu = self.factor * params.E, params.nu
        lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
        exx, eyy, exy = grad_du[0, 0], grad_du[1, 1], 0.5 * (grad_du[0, 1] + grad_du[1, 0])
        d = jnp.stack([lam * (exx + eyy) + 2 * mu * exx, lam * (exx + eyy) + 2 * mu * eyy, 2 * mu * exy,
                       lam * (exx + eyy)])
        return {"eps_yy": state["eps_yy"] + grad_du[1, 1]}, sigma + d


@dataclasses.dataclass(frozen=True)
class StiffSoil(jmpm.Material):
    """A material whose law is the toy law."""

    @property
    def law(self):
        return StiffenedElastic(factor=2.0)


def test_a_law_defined_outside_the_package_runs_through_simulate():
    kw = dict(cell_size=1.0, t_end=40.0, output_interval=8.0, dt=0.008)
    toy = jmpm.scenes.terzaghi(material=StiffSoil(), **kw)
    r = jmpm.simulate(jmpm.Params(), toy)
    # the same physics through the built-in law with twice the Young's modulus
    ref = jmpm.simulate(jmpm.Params(E=2 * 4350.0), jmpm.scenes.terzaghi(**kw))
    np.testing.assert_allclose(np.asarray(r.settlements), np.asarray(ref.settlements), rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(np.asarray(r.pore_pressure), np.asarray(ref.pore_pressure), rtol=1e-8, atol=1e-9)
    # its own state came through the time loop: the mean accumulated strain is the settlement / H
    eps = np.asarray(r.final.law["eps_yy"])
    assert eps.shape == (10 * toy.points_per_cell**2,)
    np.testing.assert_allclose(-eps.mean() * 10.0, float(r.settlement[-1]), rtol=2e-3)
    # and gradients reach the parameters it reads
    # (checked against central differences of the built-in law's runs: no second gradient program)
    g = jax.grad(lambda E: jmpm.simulate(jmpm.Params(E=E), toy).settlement[-1])(4350.0)
    h = 0.5
    fd = [float(jmpm.simulate(jmpm.Params(E=2 * (4350.0 + s * h)), jmpm.scenes.terzaghi(**kw)).settlement[-1])
          for s in (1, -1)]
    np.testing.assert_allclose(float(g), (fd[0] - fd[1]) / (2 * h), rtol=1e-6)


def test_linear_elastic_tangent_by_ad_is_the_elastic_matrix():
    E, nu = 4350.0, 0.45
    p = jmpm.Params(E=E, nu=nu).resolve(jmpm.Material(), jnp.float64)
    C = tangent(LinearElastic(), p, {}, jnp.zeros(4), jnp.zeros((2, 2)), 0.01)
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    np.testing.assert_allclose(C[0, 0, 0], lam + 2 * mu)
    np.testing.assert_allclose(C[1, 0, 0], lam)
    np.testing.assert_allclose(C[2, 0, 1], mu)  # d sigma_xy / d (du_x/dy) = 2 mu / 2
    np.testing.assert_allclose(C[3, 1, 1], lam)


@pytest.mark.slow  # CI time
def test_solver_options_are_part_of_the_compiled_program():
    scene = jmpm.scenes.seed_column(t_end=20.0, output_interval=10.0, width_cells=4,
                                    pressure_solver=jmpm.CG(preconditioner="multigrid"))
    r1 = jmpm.simulate(jmpm.Params(), scene)
    n = jmpm.simulate_cache_size()
    two = scene.replace(pressure_solver=jmpm.CG(preconditioner=jmpm.Multigrid(sweeps=2)))
    r2 = jmpm.simulate(jmpm.Params(), two)
    assert jmpm.simulate_cache_size() == n + 1  # a new program, not the old one reused
    assert r2.cg_iterations_per_step != r1.cg_iterations_per_step  # and it runs the cycle asked for
    np.testing.assert_allclose(np.asarray(r2.settlement), np.asarray(r1.settlement), rtol=1e-6)


def test_solver_components_are_checked_on_construction_and_hashable():
    integrator = jmpm.Implicit(newton=jmpm.Newton(linear=jmpm.GMRES(restart=20)), steps=jmpm.Graded(growth=1.3))
    a = jmpm.scenes.seed_column(integrator=integrator, pressure_solver=jmpm.CG(1e-8, preconditioner="multigrid"),
                                adjoint=jmpm.Checkpoint(plan="frames"), output=jmpm.OutputOptions(save_fields=True))
    assert a.integrator == integrator and a.pressure_solver.preconditioner == jmpm.Multigrid()
    assert hash(a.integrator) == hash(dataclasses.replace(integrator)) and hash(a.pressure_solver)
    # a kind's name is that component with its defaults
    assert jmpm.Newton(linear="gmres").linear == jmpm.GMRES() and a.replace(integrator="explicit").integrator == jmpm.Explicit()
    for make, match in ((lambda: jmpm.CG(preconditioner="lu"), r"CG.preconditioner .*'jacobi'.*got 'lu'"),
                        (lambda: jmpm.Graded(growth=3.0), r"Graded.growth must be in \(1, 2\], got 3.0"),
                        (lambda: jmpm.Newton(tol=2.0), r"Newton.tol must be in \(0, 1\)"),
                        (lambda: jmpm.Explicit(gamma=0.0), r"Explicit.gamma"),
                        (lambda: jmpm.Implicit(dynamics="newmark", beta=0.0), r"Implicit.beta must be > 0"),
                        (lambda: jmpm.Implicit(steps="uniformly"), r"Implicit.steps must be one of"),
                        (lambda: a.replace(integrator="semi"), r"Scene.integrator must be one of"),
                        (lambda: a.replace(anti_locking="fbar"), r"Scene.anti_locking")):
        with pytest.raises(jmpm.ConfigError, match=match):
            make()
    with pytest.raises(TypeError):  # one name per concept: the keywords of version 0.1 are gone
        a.replace(cg_tol=1e-8)


def test_the_time_step_is_a_pure_function_of_the_scene():
    s = jmpm.scenes.strip_footing()
    assert s.dt == "auto" and s.time_step == pytest.approx(0.0080645, rel=1e-4)
    finer = s.replace(grid=jmpm.Grid(0.25, (80, 41)))
    assert finer.time_step < 0.55 * s.time_step  # picked anew for the finer grid, not carried over
    assert s.replace(dt=0.001).time_step == 0.001


def test_failure_bits_are_an_int_flag():
    assert jmpm.Status.NAN | jmpm.Status.LEFT_GRID == 9
    scene = jmpm.scenes.seed_column(dt=0.02, t_end=200.0, output_interval=20.0)
    r = jmpm.simulate(jmpm.Params(), scene, throw=False, check_stability=False)
    assert jmpm.Status.NAN in jmpm.Status(int(r.status))


def test_compile_run_times_the_run_alone():
    run = jmpm.compile_run(jmpm.scenes.seed_column(t_end=20.0))
    final, settle, pp, _ = run()
    assert run.compile_seconds > 0 and settle.shape == (2, 1) and int(final.status) == 0
    r = jmpm.simulate(jmpm.Params(), jmpm.scenes.seed_column(t_end=20.0))
    np.testing.assert_array_equal(np.asarray(settle), np.asarray(r.settlements)[1:])


@pytest.mark.slow  # CI time; the FD gradient test of test_inverse runs the same law
def test_grad_through_the_law_interface():
    scene = jmpm.scenes.seed_column(cell_size=1.0, t_end=20.0, output_interval=10.0)
    g = jax.grad(lambda E: jmpm.simulate(jmpm.Params(E=E), scene).settlement[-1])(4350.0)
    h = 1.0
    fd = (jmpm.simulate(jmpm.Params(E=4350.0 + h), scene).settlement[-1]
          - jmpm.simulate(jmpm.Params(E=4350.0 - h), scene).settlement[-1]) / (2 * h)
    np.testing.assert_allclose(float(g), float(fd), rtol=1e-5)


def test_batched_runs_report_per_member_and_one_exception_type():
    scene = jmpm.scenes.seed_column(cell_size=1.0, t_end=20.0, output_interval=10.0, dt=0.016)
    Es = jnp.array([4350.0, 4350.0 * 40, 4000.0])  # the middle one is far beyond the stable dt

    def run(E):
        r = jmpm.simulate(jmpm.Params(E=E), scene, throw=False)
        return r.status, r.settlement

    status, settle = jax.jit(jax.vmap(run))(Es)
    assert list(np.asarray(status) != 0) == [False, True, False]  # the others are not aborted or poisoned
    single = jmpm.simulate(jmpm.Params(E=4000.0), scene).settlement
    np.testing.assert_allclose(np.asarray(settle[2]), np.asarray(single), rtol=1e-12)
    with pytest.raises(jmpm.SimulationError, match=r"1 of 3 batch members \(1\)"):
        jmpm.raise_on_status(status)
    with pytest.raises(jmpm.SimulationError):  # without jit the in-graph check raises the same type
        jax.vmap(lambda E: jmpm.simulate(jmpm.Params(E=E), scene).settlement)(Es)
