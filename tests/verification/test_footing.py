"""Rigid footings (displacement control) and bearing capacity on Mohr-Coulomb soil.

References independent of the solver: the oedometric force of a footing over a whole column
(sigma = M ln(stretch), the law's one-dimensional limit); Prandtl's bearing capacity
(2 + pi) s_u for a smooth strip on weightless Tresca soil, and c N_c with
N_c = (N_q - 1) cot(phi), N_q = exp(pi tan(phi)) tan^2(45 + phi/2) for a weightless c-phi soil.
"""

import math

import numpy as np
import pytest

import jmpm


def column_under_footing(velocity, strain, h=0.5, rough=False):
    """A dry elastic column 1 m wide, 4 m high, pushed down over its whole top."""
    H, W = 4.0, 1.0
    mat = jmpm.Material(E=1.0e4, nu=0.3, rho=1.8)
    t_end = strain * H / velocity
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round(W / h), round(H / h) + 2)),
                      bodies=(jmpm.Rectangle(0, 0, W, H),), material=mat, water=False,
                      footings=(jmpm.RigidFooting(0.0, W, velocity=velocity, rough=rough),),
                      t_end=t_end, output_interval=t_end / 100)


def test_footing_over_a_whole_column_gives_the_oedometric_force():
    """Pushed to 10% strain (the base crosses cells): the settlement is the prescribed one, and the
    force (the mean over each output interval) is W M ln(H / (H - s)), the rate law's 1D limit,
    within the ringing of the push at every cell size: the footing's push is spread over its base
    cell's two nodes as the base's interpolation, so a uniform stress under it is an equilibrium
    wherever the base is (`jmpm.boundary.footing`; median 0.74 / 0.77%, worst 1.6% at h = 0.5 /
    0.25 m).  Driving only the nearer node of each column instead overloads the slice between the base
    and the free node, and the force misses by several percent."""
    velocity, strain = 0.04, 0.1
    median, worst = [], []
    for h in (0.5, 0.25):
        sc = column_under_footing(velocity, strain, h)
        r = jmpm.simulate(jmpm.Params(), sc)
        t = np.asarray(r.times)
        s = np.asarray(r.footing_settlement[:, 0])
        np.testing.assert_allclose(s, velocity * t, rtol=1e-12, atol=1e-15)
        expected = 1.0 * sc.material.constrained_modulus * np.log(4.0 / (4.0 - s))
        F = np.asarray(r.footing_force[:, 0])
        late = t > 0.3 * t[-1]  # after the start-up ringing
        err = np.abs(F[late] / expected[late] - 1)
        median.append(np.median(err))
        worst.append(err.max())
    assert max(median) < 0.01 and max(worst) < 0.02, (median, worst)


def test_force_controlled_footing_over_a_whole_column_settles_as_the_oedometer():
    """A force ramped to F and held on the whole top of a dry elastic column: the reported force is
    the applied one, the settlement that of the rate law's 1D limit, s = H (1 - exp(-F / (W M))), in the
    mean over the held time (0.009% at h = 0.25 m, 0.003% at 0.125 m).  The footing has no mass and its
    reaction is the force in every step (`jmpm.boundary.footing.BasePairs`); the undamped column rings
    after the ramp's end (its first period is 0.19 s): the settlement swings by up to 3.7% around its
    mean (3.9% at 0.125 m)."""
    H, W, F = 4.0, 1.0, 100.0  # 100 kPa on a 1 m wide column: 0.74% strain
    sc = column_under_footing(0.01, 0.01, h=0.25).replace(
        footings=(jmpm.RigidFooting(0.0, W, force=jmpm.Ramp(F, 1.0)),), t_end=3.0, output_interval=0.1)
    r = jmpm.simulate(jmpm.Params(), sc)
    t = np.asarray(r.times)
    held = t > 1.5
    np.testing.assert_allclose(np.asarray(r.footing_force[:, 0])[held], F, rtol=0.02)
    expected = H * (1 - math.exp(-F / (W * sc.material.constrained_modulus)))
    s = np.asarray(r.footing_settlement[:, 0])[held]
    assert abs(np.mean(s) / expected - 1) < 1e-3, (np.mean(s), expected)
    assert np.max(np.abs(s / expected - 1)) < 0.1  # the ringing of the undamped column


@pytest.mark.slow
def test_force_control_brackets_the_bearing_capacity_of_displacement_control():
    """Prandtl's strip (Tresca, h = B/4): 0.9 x the capacity found under displacement control (at the
    knee, s = 0.02 B) settles a little and holds; 1.1 x flows plastically to many times that settlement
    (it stops once the geometric hardening beyond the knee carries it, near 0.1 B)."""
    sc = strip_on_weightless_soil(0.25, 0.0, "bbar")
    q_u = bearing_capacity(sc)
    settle = []
    for frac in (0.9, 1.1):
        F = frac * q_u * 0.5  # the half model carries half
        r = jmpm.simulate(jmpm.Params(), sc.replace(footings=(jmpm.RigidFooting(0.0, 0.5, force=jmpm.Ramp(F, 1.0)),),
                                                     t_end=2.0, output_interval=0.25))
        np.testing.assert_allclose(np.asarray(r.footing_force[-2:, 0]), F, rtol=0.02)
        settle.append(float(r.footing_settlement[-1, 0]))
    assert settle[0] < 0.02 and settle[1] > 5 * settle[0], settle


def test_footing_inputs_are_checked():
    sc = column_under_footing(0.02, 0.01)
    with pytest.raises(jmpm.ConfigError, match="grid line"):
        sc.replace(bodies=(jmpm.Rectangle(0, 0, 1.0, 3.9),))
    with pytest.raises(jmpm.ConfigError, match="x1 > x0"):
        jmpm.RigidFooting(1.0, 0.5, velocity=0.01)
    with pytest.raises(jmpm.ConfigError, match="footing.velocity"):
        jmpm.RigidFooting(0.0, 0.5, velocity="fast")
    with pytest.raises(jmpm.ConfigError, match="not both"):
        jmpm.RigidFooting(0.0, 0.5, velocity=0.01, force=10.0)
    with pytest.raises(jmpm.ConfigError, match="footing.force"):
        jmpm.RigidFooting(0.0, 0.5, force=float("nan"))
    with pytest.raises(jmpm.ConfigError, match="covers no grid node"):
        sc.replace(footings=(jmpm.RigidFooting(0.1, 0.2, velocity=0.01),))


def strip_on_weightless_soil(h, phi, anti_locking="bbar", c=10.0, velocity=0.02, settlement=None):
    """Half model of a smooth rigid strip B = 1 m wide on weightless, dry Mohr-Coulomb soil
    (associated flow), pushed down to `settlement` / B: by default just past the knee of the
    load-settlement curve, where the mechanism has formed (0.02 B on Tresca soil, 0.035 B with
    phi = 20: its elastic settlement to failure is larger).  Beyond the knee the force keeps rising
    (~1.1 (2 + pi) c per unit s / B on Tresca soil at h = B/10 and B/20 alike: the large
    deformation's geometric hardening, which Prandtl's small-strain solution leaves out)."""
    B = 1.0
    if settlement is None:
        settlement = 0.02 if phi == 0 else 0.035
    W, D = (2.5, 2.0) if phi == 0 else (4.0, 2.5)
    mat = jmpm.MohrCoulomb(E=1.0e4, nu=0.3, rho=1.8, cohesion=c, friction_angle=phi, dilation_angle=phi)
    t_end = settlement * B / velocity
    W = h * round(W / h)  # the far boundary on a grid line (h = 0.2: 2.4 m)
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round(W / h), round(D / h) + math.ceil(0.3 / h))),
                      bodies=(jmpm.Rectangle(0, 0, W, D),), material=mat, water=False,
                      walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                      footings=(jmpm.RigidFooting(0.0, B / 2, velocity=velocity),),
                      anti_locking=anti_locking, t_end=t_end, output_interval=t_end / 16)


def bearing_capacity(scene):
    """The largest mean footing pressure [kPa] (the half model's force over the half width)."""
    r = jmpm.simulate(jmpm.Params(), scene)
    return float(np.max(np.asarray(r.footing_force[:, 0]))) / 0.5


def n_c(phi):
    if phi == 0:
        return 2 + math.pi
    t = math.tan(math.radians(phi))
    n_q = math.exp(math.pi * t) * math.tan(math.radians(45 + phi / 2)) ** 2
    return (n_q - 1) / t


@pytest.mark.slow
def test_the_curve_has_no_steps_where_the_base_crosses_a_cell():
    """At h = B/20 pushed to 0.06 B the force never falls between frames by more than 1% of
    Prandtl's nor rises by more than 2% once the mechanism has formed: the push is spread over the
    base cell's two nodes, so nothing jumps when the base crosses a cell (a single driven node per
    column makes the curve step each time the driven row changes).  The collapse load itself under
    refinement: tests/verification/test_bearing_convergence.py."""
    ref = n_c(0.0) * 10.0
    sc = strip_on_weightless_soil(0.05, 0.0, "bbar", settlement=0.06)
    r = jmpm.simulate(jmpm.Params(), sc.replace(output_interval=sc.t_end / 40))
    q = np.asarray(r.footing_force[:, 0]) / 0.5 / ref
    s = np.asarray(r.footing_settlement[:, 0])
    jumps = np.diff(q)[s[1:] > 0.02]
    assert jumps.min() > -0.01 and jumps.max() < 0.02, (jumps.min(), jumps.max())


def test_scene_files_and_run_files_carry_footings_and_mohr_coulomb(tmp_path):
    """A scene with a Mohr-Coulomb soil and a rough footing goes through its TOML text unchanged;
    the run file keeps the footing histories and the plastic strain fields (VTK too)."""
    mat = jmpm.MohrCoulomb(E=1.0e4, nu=0.3, rho=1.8, cohesion=5.0, friction_angle=25.0, dilation_angle=5.0,
                           tension_cutoff=1.0)
    sc = column_under_footing(0.04, 0.01).replace(
        material=mat, footings=(jmpm.RigidFooting(0.0, 1.0, velocity=jmpm.Ramp(0.04, 0.2), rough=True, name="f"),),
        output=jmpm.OutputOptions(save_fields=True))
    assert jmpm.problem.scenefile.scene_from_text(jmpm.dump_scene(sc)) == sc
    forced = sc.replace(footings=(jmpm.RigidFooting(0.0, 1.0, force=jmpm.Ramp(30.0, 0.2)),))
    assert jmpm.problem.scenefile.scene_from_text(jmpm.dump_scene(forced)) == forced
    text = jmpm.dump_scene(sc).replace('model = "mohr_coulomb"\n', "")
    with pytest.raises(jmpm.ConfigError, match="mohr_coulomb"):
        jmpm.problem.scenefile.scene_from_text(text)
    r = jmpm.simulate(jmpm.Params(), sc)
    path = jmpm.io.save(r, str(tmp_path / "run.h5"))
    run = jmpm.io.load(path)
    np.testing.assert_array_equal(run["footing_force"], np.asarray(r.footing_force))
    np.testing.assert_array_equal(run["footing_settlement"], np.asarray(r.footing_settlement))
    assert run["fields"]["eq_plastic_strain"].shape == (len(r.times), r.fields["x"].shape[1])
    files = jmpm.io.export_vtk(path, str(tmp_path / "vtk"))
    assert files


def test_params_reach_the_strength_and_are_checked():
    """Params.cohesion changes the answer (traced leaf), and a strength value for an elastic soil is refused."""
    sc = strip_on_weightless_soil(0.25, 0.0, "bbar", settlement=0.02)
    q_weak = float(np.max(np.asarray(jmpm.simulate(jmpm.Params(cohesion=5.0), sc).footing_force)))
    q_strong = float(np.max(np.asarray(jmpm.simulate(jmpm.Params(), sc).footing_force)))
    assert q_weak < 0.75 * q_strong
    with pytest.raises(jmpm.ConfigError, match="cohesion"):
        jmpm.simulate(jmpm.Params(cohesion=5.0), column_under_footing(0.04, 0.01))
    with pytest.raises(jmpm.ConfigError, match="friction_angle"):
        jmpm.simulate(jmpm.Params(friction_angle=95.0), sc)


@pytest.mark.slow  # CI time; gradients by layer and through an implicit run stay
def test_footing_force_gradients_match_central_differences():
    """d(mean footing force)/d(cohesion, E) by jax.grad through a plastic footing run (Tresca,
    B-bar, 216 steps to 1% of B, past the elastic range) against central differences at a relative step of 1e-5: the active sets of
    the return mapping do not change within the step, so the response is smooth there."""
    import jax
    import jax.numpy as jnp

    sc = strip_on_weightless_soil(0.25, 0.0, "bbar", settlement=0.01)

    def mean_force(c, E):
        return jnp.mean(jmpm.simulate(jmpm.Params(cohesion=c, E=E), sc).footing_force[:, 0])

    c, E = 10.0, 1.0e4
    g = jax.grad(mean_force, argnums=(0, 1))(jnp.asarray(c), jnp.asarray(E))
    rel = 1e-5
    fd_c = (mean_force(c * (1 + rel), E) - mean_force(c * (1 - rel), E)) / (2 * c * rel)
    fd_E = (mean_force(c, E * (1 + rel)) - mean_force(c, E * (1 - rel))) / (2 * E * rel)
    np.testing.assert_allclose([float(g[0]), float(g[1])], [float(fd_c), float(fd_E)], rtol=1e-4)
    # the soil under the footing has yielded by then: these are gradients of an elasto-plastic response
    final = jmpm.simulate(jmpm.Params(cohesion=c, E=E), sc).final
    assert float(jnp.max(final.law["eq_plastic_strain"])) > 1e-3


def test_jmpm_plot_draws_the_load_settlement_curve_and_the_plastic_strain(tmp_path):
    sc = strip_on_weightless_soil(0.25, 0.0, "bbar", settlement=0.02).replace(output=jmpm.OutputOptions(save_fields=True))
    path = jmpm.io.save(jmpm.simulate(jmpm.Params(), sc), str(tmp_path / "strip.h5"))
    assert jmpm.cli.main(["plot", path, "--out", str(tmp_path / "plots")]) == 0
    names = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert "strip_footing.png" in names and "strip_plastic_strain.png" in names, names


def saturated_strip(k, h=0.125):
    """A smooth strip B = 1 m (half model) pushed 5% of B into saturated Mohr-Coulomb soil under gravity
    (c = 2 kPa, phi = 30, psi = 0), drained at the surface; a sensor under the footing at 0.25 m depth."""
    B, W, D, v = 1.0, 3.0, 2.0, 0.02
    mat = jmpm.MohrCoulomb(E=1.0e4, nu=0.3, rho=1.8, k=k, cohesion=2.0, friction_angle=30.0, dilation_angle=0.0)
    t_end = 0.05 * B / v
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round(W / h), round(D / h) + 3)),
                      bodies=(jmpm.Rectangle(0, 0, W, D),), material=mat, gravity=True,
                      walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                      drainage=jmpm.Drainage(left=False, right=False, bottom=False, top=True),
                      footings=(jmpm.RigidFooting(0.0, B / 2, velocity=v),), sensors=((0.0, 1.75),),
                      anti_locking="bbar", t_end=t_end, output_interval=t_end / 10)


@pytest.mark.slow  # CI time; the drained bearing capacity stays
def test_undrained_loading_builds_pore_pressure_and_fails_at_a_lower_load_than_drained():
    """The same push at the same rate: in a soil of k = 1e-8 m/s the water cannot leave (undrained), with
    psi = 0 the skeleton cannot dilate, so the mean effective stress cannot grow and the strength stays
    at its geostatic level; at k = 1e-3 m/s the excess pressure drains as it builds and the effective
    stress (and strength) under the footing grows."""
    runs = {k: jmpm.simulate(jmpm.Params(), saturated_strip(k)) for k in (1e-8, 1e-3)}
    q = {k: np.asarray(r.footing_force[1:, 0]) / 0.5 for k, r in runs.items()}
    p = {k: np.asarray(r.pore_pressure[1:, 0]) for k, r in runs.items()}
    assert np.all(q[1e-8] < 0.7 * q[1e-3]) and q[1e-8][-1] < 0.5 * q[1e-3][-1], (q[1e-8], q[1e-3])
    assert p[1e-8][-1] > 10.0 and p[1e-8][-1] > 5 * p[1e-3][-1], (p[1e-8], p[1e-3])


def test_a_rough_footing_does_not_step_when_its_base_crosses_half_a_cell():
    """A rough strip (h = B/4, Tresca) pushed to a cell's depth: the force rises smoothly past s = h/2,
    where the nearer node of each column changes from the surface row to the one below.  The base
    holds the soil horizontally as it pushes it vertically, through the base cell's two nodes as the
    base's interpolation, so nothing changes there; holding the nearer node instead pins a row a
    cell deeper once it becomes the nearer one, and the force steps up (by five times the rise of a
    frame before it)."""
    before, across = rises_before_and_across_half_a_cell(jmpm.simulate(jmpm.Params(), rough_strip_to_a_cell()))
    assert np.all(before > 0) and across.max() < 2 * before.mean(), (before, across)


def rough_strip_to_a_cell():
    """A rough strip (h = B/4, Tresca) pushed to a cell's depth in 40 frames."""
    sc = strip_on_weightless_soil(0.25, 0.0, settlement=0.25)
    return sc.replace(footings=(jmpm.RigidFooting(0.0, 0.5, velocity=0.02, rough=True),), output_interval=sc.t_end / 40)


def rises_before_and_across_half_a_cell(result):
    """The frame-to-frame rises of `rough_strip_to_a_cell`'s mean pressure [kPa] before its base
    reaches half a cell (s = 0.06-0.12 m) and across it (0.12-0.15 m)."""
    rise = np.diff(np.asarray(result.footing_force[:, 0]) / 0.5)
    s = np.asarray(result.footing_settlement[1:, 0])
    return rise[(s > 0.06) & (s < 0.12)], rise[(s > 0.12) & (s < 0.15)]
