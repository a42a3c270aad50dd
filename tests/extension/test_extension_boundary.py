"""A boundary condition defined here alone (`jmpm.Boundary`), touching nothing in the package: a
linear spring foundation (Winkler subgrade) under the base of an elastic column, in both integrators
through `jmpm.simulate`, checked against the column's analytic settlement, saved and resumed through
the run files, and differentiated (jax.grad against central finite differences)."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jmpm
from jmpm.integrators.step import initial_state
from jmpm.io import hdf5
from jmpm.run.simulate import simulate_chunks

H, W, Q = 2.0, 1.0, 20.0  # column height and width [m], surface load [kPa]
K_S = 4000.0  # subgrade modulus [kPa/m]: the base settles Q / K_S = 5 mm


@functools.partial(jax.tree_util.register_dataclass, data_fields=["k_s", "length"], meta_fields=["name", "x0", "x1"])
@dataclasses.dataclass(frozen=True)
class SpringBase(jmpm.Boundary):
    """A Winkler foundation under the grid's bottom row of nodes over x0..x1 [m]: a vertical traction
    -k_s u_y [kPa] (k_s [kPa/m], u_y the base's displacement, y up), lumped on the nodes as
    f_I = -k_s L_I u_I (L_I the node's share of the base [m]: h inside, h / 2 at the ends).

    Its state: "u" (n_nodes,) the vertical displacement of the bottom row's nodes [m], the sum of the
    steps' nodal increments.  It reports "force" (the springs' total force on the soil [kN/m],
    compression positive) and "settlement" (the base's mean settlement [m], down positive).
    """

    k_s: float
    x0: float
    x1: float
    length: object = None  # (n_nodes,) [m], filled by `discretise`
    name: str = "spring"

    def validate(self, scene):
        if scene.walls.bottom != "free":
            raise jmpm.ConfigError("a spring base needs walls.bottom = 'free' (the springs carry the base)")

    def discretise(self, scene, spec):
        xy = spec.node_xy()
        on = (np.abs(xy[:, 1] - spec.y0) < 1e-9) & (xy[:, 0] > self.x0 - 1e-9) & (xy[:, 0] < self.x1 + 1e-9)
        end = (np.abs(xy[:, 0] - self.x0) < 1e-9) | (np.abs(xy[:, 0] - self.x1) < 1e-9)
        return dataclasses.replace(self, length=np.where(on, np.where(end, 0.5, 1.0) * spec.h, 0.0))

    def init(self, model, dtype):
        return {"u": jnp.zeros((model.spec.n_nodes,), dtype)}

    def report(self, model, s):
        return {"force": -self.k_s * jnp.sum(self.length * s["u"]),
                "settlement": -jnp.sum(self.length * s["u"]) / jnp.sum(self.length)}

    def _force(self, u_y):
        f_y = -self.k_s * self.length * u_y
        return jnp.stack([jnp.zeros_like(f_y), f_y], axis=1)

    # explicit: the force at the Newmark predictor, the state from the step's increment
    def force(self, model, s, t, du):
        return self._force(s["u"] + du[:, 1])

    def explicit_update(self, model, s, record, multipliers, du_I):
        return {"u": s["u"] + du_I[:, 1]}

    # implicit: the force at the step's end, a function of the Newton increment
    def implicit_force(self, model, s, setup, du):
        return self._force(s["u"] + du[:, 1])

    def implicit_update(self, model, s, setup, aux, x, du_I, dt):
        return {"u": s["u"] + du_I[:, 1]}


def column(integrator, t_end=None, damping=0.15):
    """A dry elastic column H x W on springs, roller sides, loaded over its whole top: ramped over
    0.2 s and held (explicit, with local `damping`: nearly at rest by t_end), or in quasi-static steps."""
    h = 0.25
    explicit = integrator == "explicit"
    scheme = jmpm.Explicit(damping=damping) if explicit else jmpm.Implicit()
    t_end = t_end or (0.8 if explicit else 0.4)
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round(W / h), round(H / h) + 1)),
                      bodies=(jmpm.Rectangle(0.0, 0.0, W, H),), material=jmpm.Material(E=1.0e4, nu=0.3, rho=1.8),
                      water=False, walls=jmpm.Walls(left="roller", right="roller", bottom="free", top="free"),
                      loads=(jmpm.SurfaceLoad(0.0, W, jmpm.Ramp(Q, 0.2)),),
                      gauges=(jmpm.SettlementGauge(0.0, W, name="top"),),
                      boundary=(SpringBase(K_S, 0.0, W),), integrator=scheme, t_end=t_end,
                      output_interval=0.1 if explicit else 0.2, **({} if explicit else {"dt": 0.1}))


@pytest.mark.parametrize("integrator", ["explicit", "implicit"])
def test_spring_base_settles_as_the_column_on_springs(integrator):
    """At rest under Q the springs carry the load (their force Q W), the base settles Q / K_S and the
    top Q / K_S + Q H / M (M the constrained modulus: uniform vertical stress, no lateral strain)."""
    scene = column(integrator)
    r = jmpm.simulate(jmpm.Params(), scene)
    spring = r.boundary["spring"]
    assert set(spring) == {"force", "settlement"} and spring["force"].shape == r.times.shape
    M = scene.material.constrained_modulus
    if integrator == "explicit":  # the column on its springs still rings a little: the last frames' mean
        rest, rtol, rtol_top = slice(-4, None), 0.01, 0.01
    else:  # at rest in every step (the top: the large-strain kinematics, Q / M = 0.15% strain, add 0.15%)
        rest, rtol, rtol_top = slice(-1, None), 1e-9, 3e-3
    np.testing.assert_allclose(np.mean(spring["force"][rest]), Q * W, rtol=rtol)
    np.testing.assert_allclose(np.mean(spring["settlement"][rest]), Q / K_S, rtol=rtol)
    np.testing.assert_allclose(np.mean(r.settlement[rest]), Q / K_S + Q * H / M, rtol=rtol_top)
    assert r.footing_force.shape == (len(r.times), 0)  # no rigid footings: empty, as before


@pytest.mark.parametrize("integrator", ["explicit", pytest.param("implicit", marks=pytest.mark.slow)])  # CI time
def test_spring_base_is_saved_and_resumed(integrator, tmp_path):
    """A run interrupted after its first chunk and resumed from the file's checkpoint (the spring's
    state among the saved leaves) writes the same frames as one uninterrupted run; `jmpm.io.save` keeps
    `Result.boundary` too."""
    scene, params = column(integrator, t_end=None if integrator == "explicit" else 0.6), jmpm.Params()
    whole = jmpm.simulate(params, scene)

    path = tmp_path / "run.h5"
    w = hdf5.RunWriter(path, scene, params)
    w.append(next(simulate_chunks(params, scene, 2)))  # the first chunk, then the run is "killed"
    w.close(complete=False)
    done = int(hdf5.load(path)["attrs"]["frames_done"])
    assert 0 < done < scene.n_frames
    model = jmpm.discretize(scene)
    state = hdf5.read_checkpoint(path, initial_state(params.resolve(scene, model.x0_p.dtype), model))
    assert float(jnp.max(jnp.abs(state.boundary["spring"]["u"]))) > 0  # the spring's state was saved
    w = hdf5.RunWriter(path, scene, params, mode="a")
    for chunk in simulate_chunks(params, scene, 2, state=state, first_frame=done):
        w.append(chunk)
    w.close(complete=True)
    run = hdf5.load(path)
    for key in ("force", "settlement"):
        np.testing.assert_allclose(run["boundary"]["spring"][key], np.asarray(whole.boundary["spring"][key]),
                                   rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(run["settlements"], np.asarray(whole.settlements), rtol=1e-10, atol=1e-14)

    saved = jmpm.io.save(whole, tmp_path / "saved.h5")
    back = jmpm.io.load(saved)["boundary"]["spring"]
    for key in ("force", "settlement"):
        np.testing.assert_array_equal(back[key], np.asarray(whole.boundary["spring"][key]))


@pytest.mark.parametrize("integrator", [pytest.param("explicit", marks=pytest.mark.slow), "implicit"])  # CI time
def test_spring_base_gradient_matches_central_differences(integrator):
    """d(top settlement at the end)/dE through the spring's hooks equals central finite differences
    (explicit: undamped, local damping's sign(v) jumps where a nodal velocity changes sign)."""
    scene = column(integrator, t_end=0.4 if integrator == "explicit" else None, damping=0.0)

    def settlement(E):
        return jmpm.simulate(jmpm.Params(E=E), scene).settlement[-1]

    E, dE = 1.0e4, 1.0
    grad = float(jax.grad(settlement)(E))
    fd = (float(settlement(E + dE)) - float(settlement(E - dE))) / (2 * dE)
    assert grad < 0  # a stiffer column settles less
    np.testing.assert_allclose(grad, fd, rtol=1e-5)


def test_a_scene_refuses_contributions_it_cannot_tell_apart():
    """Contributions are named: a second one of the same name, or the rigid footings' name, is refused,
    and so is a scene the contribution cannot act in (its own `validate`)."""
    scene = column("implicit")
    with pytest.raises(jmpm.ConfigError, match="taken"):
        scene.replace(boundary=(SpringBase(K_S, 0.0, W), SpringBase(K_S, 0.0, 0.5)))
    with pytest.raises(jmpm.ConfigError, match="taken"):
        scene.replace(boundary=(SpringBase(K_S, 0.0, W, name="footings"),))
    with pytest.raises(jmpm.ConfigError, match="must be a jmpm.Boundary"):
        scene.replace(boundary=("spring",))
    with pytest.raises(jmpm.ConfigError, match="walls.bottom"):
        scene.replace(walls=jmpm.Walls(bottom="roller"))
