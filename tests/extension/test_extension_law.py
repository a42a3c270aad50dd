"""A constitutive law defined in this file alone plugs into jmpm through the law registry: its own
parameter names (no built-in law has them) with units, bounds and defaults, a state variable that
is saved, its name in scene files and its stiffness for the time step.  It runs from a TOML scene
file, is saved and resumed through `jmpm.io`, and `jax.grad` of a run with respect to its own
parameter equals central finite differences.  Nothing in `src/` knows about it."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jmpm
from jmpm.integrators.step import initial_state
from jmpm.io import hdf5
from jmpm.laws import Soil, StateVariable, parameter, register
from jmpm.run.simulate import simulate_chunks

REFERENCE_STRAIN = 0.05  # the accumulated strain the time step's stand-in stiffness allows for


@dataclasses.dataclass(frozen=True)
class HardeningElastic:
    """Plane-strain linear elasticity whose Young's modulus grows with the accumulated strain:
    E = toy_modulus (1 + toy_hardening s), s the sum of |d eps| (the norm of each step's
    symmetric strain increment), the per-particle state ``toy_strain`` [-]."""

    param_names = ("toy_modulus", "toy_poisson", "toy_hardening")
    state_variables = (StateVariable("toy_strain", "-", description="accumulated |strain increment|"),)
    geometries = ("plane_strain", "axisymmetric")  # it reads the hoop strain grad_du[2, 2]

    def init_state(self, params, n_p, dtype):
        return {"toy_strain": jnp.zeros((n_p,), dtype)}

    def k0(self, params):
        return params.toy_poisson / (1 - params.toy_poisson)

    def update(self, params, state, sigma, grad_du, dt):
        s = state["toy_strain"]
        E, nu = params.toy_modulus * (1 + params.toy_hardening * s), params.toy_poisson
        lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
        exx, eyy, exy = grad_du[0, 0], grad_du[1, 1], 0.5 * (grad_du[0, 1] + grad_du[1, 0])
        ezz = grad_du[2, 2] if grad_du.shape[-1] == 3 else 0.0  # the hoop strain du_r / r (axisymmetry)
        tr = exx + eyy + ezz
        d_sigma = jnp.stack([lam * tr + 2 * mu * exx, lam * tr + 2 * mu * eyy, 2 * mu * exy, lam * tr + 2 * mu * ezz])
        n2 = exx**2 + eyy**2 + 2 * exy**2 + ezz**2
        d_s = jnp.sqrt(jnp.where(n2 > 0, n2, 1.0)) * (n2 > 0)  # |d eps|, with a finite derivative at 0
        return {"toy_strain": s + d_s}, sigma + d_sigma


@register("toy_hardening", law=HardeningElastic)
@dataclasses.dataclass(frozen=True)
class HardeningSoil(Soil):
    """The material of `HardeningElastic` (the mixture's values are `jmpm.laws.Soil`'s)."""

    toy_modulus: float = parameter(4000.0, "kPa", "initial Young's modulus", lower=0.0, lower_open=True)
    toy_poisson: float = parameter(0.3, "-", "Poisson's ratio", lower=0.0, upper=0.5)
    toy_hardening: float = parameter(40.0, "-", "stiffening per unit accumulated strain", lower=0.0)

    @classmethod
    def time_step_stiffness(cls, values):
        return values["toy_modulus"] * (1 + values["toy_hardening"] * REFERENCE_STRAIN), values["toy_poisson"]


SCENE = """
name = "toy_column"
dt = "auto"
t_end = 4.0
output_interval = 1.0
points_per_cell = 2
gravity = false
sensors = [[0.5, 1.0]]

[output]
save_fields = true

[grid]
cell_size = 0.5
shape = [2, 5]

[[bodies]]
rectangle = [0.0, 0.0, 1.0, 2.0]

[material]
model = "toy_hardening"
toy_modulus = 3000.0
toy_hardening = 40.0
k = 1e-4

[walls]
left = "roller"
right = "roller"
bottom = "fixed"

[drainage]
top = true

[[loads]]
x0 = 0.0
x1 = 1.0
step = { q = 20.0 }

[[gauges]]
name = "top"
x0 = 0.0
x1 = 1.0
"""


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    path = tmp_path_factory.mktemp("toy") / "toy_column.toml"
    path.write_text(SCENE)
    return jmpm.load_scene(path)


def test_the_scene_file_names_the_law_and_its_parameters(scene, tmp_path):
    m = scene.material
    assert isinstance(m, HardeningSoil) and m.toy_modulus == 3000.0 and m.toy_poisson == 0.3 and m.k == 1e-4
    assert scene.material.law == HardeningElastic()
    text = jmpm.dump_scene(scene)
    assert 'model = "toy_hardening"' in text and "toy_modulus = 3000.0" in text
    assert jmpm.load_scene(_write(tmp_path / "again.toml", text)) == scene
    # the declared bounds are the checks of the scene file, the material and the run's values
    with pytest.raises(jmpm.ConfigError, match=r"material.toy_poisson must be in \[0, 0.5\)"):
        jmpm.load_scene(_write(tmp_path / "bad.toml", SCENE.replace("toy_hardening = 40.0", "toy_poisson = 0.7")))
    with pytest.raises(jmpm.ConfigError, match='material.cohesion needs model = "mohr_coulomb"'):
        jmpm.load_scene(_write(tmp_path / "mixed.toml", SCENE.replace("k = 1e-4", "cohesion = 3.0")))
    with pytest.raises(jmpm.ConfigError, match="params.toy_modulus must be > 0 kPa"):
        jmpm.validate_run(jmpm.Params(toy_modulus=-1.0), scene)
    with pytest.raises(jmpm.ConfigError, match="params.E is set"):
        jmpm.validate_run(jmpm.Params(E=5e3), scene)
    # the time step follows the law's declared stiffness
    stiffer = scene.replace(material=dataclasses.replace(m, toy_hardening=400.0))
    assert stiffer.time_step < scene.time_step


def test_it_runs_and_saves_its_state(scene, tmp_path):
    r = jmpm.simulate(jmpm.Params(), scene)
    s = np.asarray(r.fields["toy_strain"])
    assert s.shape == (scene.n_frames, 32) and np.all(s[0] == 0) and np.all(np.diff(s, axis=0) >= 0) and s[-1].min() > 0
    assert float(r.settlement[-1]) > 0
    # the hardening acts: without it the column settles more
    soft = jmpm.simulate(jmpm.Params(toy_hardening=0.0), scene)
    assert float(soft.settlement[-1]) > float(r.settlement[-1])
    run = hdf5.load(hdf5.save(r, str(tmp_path / "toy.h5")))
    np.testing.assert_array_equal(run["fields"]["toy_strain"], s)
    assert run["attrs"]["params"]["toy_modulus"] == 3000.0 and "E" not in run["attrs"]["params"]
    assert "toy_strain -" in run["attrs"]["units"]


def test_an_interrupted_run_resumes_from_its_checkpoint(scene, tmp_path):
    path = str(tmp_path / "resumed.h5")
    params = jmpm.Params(toy_modulus=3200.0)
    writer = hdf5.RunWriter(path, scene, params)
    chunks = simulate_chunks(params, scene, 2)
    writer.append(next(chunks))  # frames 0..2, then the run is cut off
    writer.close(complete=False)

    stored = hdf5.load(path)
    assert stored["attrs"]["frames_done"] == 3 and not stored["attrs"]["complete"]
    again = jmpm.Params.from_flat(stored["attrs"]["params"])
    assert again.toy_modulus == 3200.0
    model = jmpm.discretize(stored["scene"])
    state = hdf5.read_checkpoint(path, initial_state(again.resolve(stored["scene"], jnp.float64), model))
    writer = hdf5.RunWriter(path, stored["scene"], again, mode="a")
    for chunk in simulate_chunks(again, stored["scene"], 2, state=state, first_frame=3):
        writer.append(chunk)
    writer.close(complete=True)

    whole = jmpm.simulate(params, scene)
    done = hdf5.load(path)
    np.testing.assert_allclose(done["settlements"], np.asarray(whole.settlements), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(done["fields"]["toy_strain"], np.asarray(whole.fields["toy_strain"]), rtol=1e-12,
                               atol=1e-15)
    np.testing.assert_allclose(np.asarray(chunk["state"].law["toy_strain"]), np.asarray(whole.final.law["toy_strain"]),
                               rtol=1e-12, atol=1e-15)


def test_the_gradient_wrt_its_own_parameter_is_the_finite_difference(scene):
    def settle(E0):
        return jmpm.simulate(jmpm.Params(toy_modulus=E0), scene).settlement[-1]

    E0, h = 3000.0, 1.0
    g = float(jax.grad(settle)(E0))
    fd = (float(settle(E0 + h)) - float(settle(E0 - h))) / (2 * h)
    assert g < 0
    np.testing.assert_allclose(g, fd, rtol=1e-5)


def _write(path, text):
    path.write_text(text)
    return path


def test_it_reads_the_hoop_strain_of_an_axisymmetric_scene(scene):
    """The law's (3, 3) gradient in axisymmetry (`jmpm.laws.base`): the hoop strain du_r / r at [2, 2]
    enters its trace and its zz stress; the (2, 2) gradient of plane strain is the case without it.
    Its scene runs as an axisymmetric one (it declares both geometries)."""
    from jmpm.laws.kinematics import with_hoop  # (the kinematics only this test builds by hand)

    params = jmpm.Params().resolve(scene, jnp.float64)
    law, state = scene.material.law, {"toy_strain": jnp.asarray(0.0)}
    g = jnp.array([[-1e-3, 2e-4], [0.0, -2e-3]])
    _, plane = law.update(params, state, jnp.zeros(4), g, 1.0)
    _, no_hoop = law.update(params, state, jnp.zeros(4), with_hoop(g, jnp.asarray(0.0)), 1.0)
    np.testing.assert_allclose(no_hoop, plane, rtol=1e-14)
    _, hoop = law.update(params, state, jnp.zeros(4), with_hoop(jnp.zeros((2, 2)), jnp.asarray(-1e-3)), 1.0)
    E, nu = 3000.0, 0.3
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    np.testing.assert_allclose(hoop, [-1e-3 * lam, -1e-3 * lam, 0.0, -1e-3 * (lam + 2 * mu)], rtol=1e-12)
    axi = scene.replace(geometry="axisymmetric", t_end=1.0)
    r = jmpm.simulate(jmpm.Params(), axi)
    assert r.settlement[-1] > 0
