"""A dry granular column collapsing on a rough floor (`jmpm.scenes.granular_collapse`: cohesionless
Mohr-Coulomb, phi = 30 degrees, no dilation) against the scaling of the published two-dimensional
experiments; the tall column (a = 3), which runs on the Mohr-Coulomb law's opening state (the
cohesionless material's default, `jmpm.MohrCoulomb.opening_strain`), and that state on one point
against its definition.

References (written here from the papers, not computed by jmpm):
* Lube, Huppert, Sparks and Freundt 2005 (Phys. Rev. E 72, 041301), quasi-2D channel, four
  granular media: runout Delta L / L0 = 1.2 a for a < 1.8 and 1.9 a^(2/3) for a > 2.8 (a = H0 / L0);
  final height H_inf = H0 for a < 1.15 (the top is left in place), H_inf / L0 = a^0.4 above.
* Balmforth and Kerswell 2005 (J. Fluid Mech. 538), wide channels: Delta L / L0 ~ a^(0.9 +- 0.1),
  H0 / H_inf ~ a^0.6, prefactors that depend on the material.
* Rods (true 2D, arXiv:1512.05180): H_inf = H0 for a < 0.65, H0 / H_inf = 1.42 a^(2/3) above: at
  a = 2 the two series' final heights span 0.89 .. 1.32 L0.
"""

import dataclasses
import math
import types

import jax.numpy as jnp
import numpy as np
import pytest

import jmpm
from jmpm.laws.mohr_coulomb import MohrCoulombLaw
from jmpm.problem.scenefile import scene_from_text
from jmpm.problem.scenes import deposit_extent, granular_collapse

L0 = 0.2


def collapse(a, cell_size=0.02, opening_strain=None, throw=True):
    """(runout, height, creep in the last 0.2 s over L0, result); opening_strain None: the material's
    default."""
    scene = granular_collapse(a, cell_size=cell_size, width=L0, output=jmpm.OutputOptions(save_fields=True))
    if opening_strain is not None:
        scene = dataclasses.replace(scene, material=dataclasses.replace(scene.material, opening_strain=opening_strain))
    r = jmpm.simulate(jmpm.Params(), scene, throw=throw)
    runout, height = deposit_extent(r, scene)
    frames_per_02s = round(0.2 / scene.output_interval)
    return (runout[-1] - L0) / L0, height[-1] / L0, (runout[-1] - runout[-1 - frames_per_02s]) / L0, r


def kinetic_energy(r):
    """sum 0.5 V0 |v|^2 per frame [m^4/s^2] (the kinetic energy over rho: one material)."""
    v = np.asarray(r.fields["velocity"])
    return 0.5 * np.sum(np.asarray(r.fields["vol"])[0] * np.sum(v * v, axis=-1), axis=-1)


@pytest.fixture(scope="module")
def low_and_high():
    return {a: collapse(a) for a in (0.5, 2.0)}


def test_low_column_runs_out_as_lubes_linear_law_and_keeps_its_top(low_and_high):
    spread, height, creep, r = low_and_high[0.5]
    assert abs(spread / (1.2 * 0.5) - 1) < 0.10, spread  # -1.3% here
    assert height > 0.98 * 0.5, height  # H_inf = H0 (to a point spacing)
    assert abs(creep) < 0.01 * spread, creep  # at rest at the end
    assert float(r.settlement[-1]) < 0.01 * 0.5 * L0  # the gauge on the top by the back wall stays put


def test_high_column_spreads_between_the_fits_and_settles_within_the_experiments_heights(low_and_high):
    a = 2.0
    spread, height, creep, r = low_and_high[a]
    # a = 2 lies between Lube's two regimes; his data there lie between the two fits
    assert 0.9 * 1.2 * a < spread < 1.1 * 1.9 * a ** (2 / 3), spread  # 2.70 here (fits: 2.40 .. 3.02)
    assert a ** (1 / 3) / 1.42 < height < a ** 0.4, height  # 1.15 here (0.89 .. 1.32)
    assert abs(creep) < 0.01 * spread, creep
    assert float(r.settlement[-1]) > 0.1 * a * L0  # the top came down


def test_runout_grows_with_the_aspect_ratio_as_the_experiments_scale(low_and_high):
    exponent = math.log(low_and_high[2.0][0] / low_and_high[0.5][0]) / math.log(4.0)
    # Lube's fits give 1.0 .. 1.16 from a = 0.5 to 2; Balmforth and Kerswell 0.9 +- 0.1
    assert 0.8 < exponent < 1.16, exponent  # 1.09 here


def test_collapse_inputs_are_checked():
    with pytest.raises(jmpm.ConfigError, match="column width"):
        granular_collapse(0.5, cell_size=0.03)
    with pytest.raises(jmpm.ConfigError, match="> 0"):
        granular_collapse(-1.0)
    scene = granular_collapse(0.5)
    with pytest.raises(jmpm.ConfigError, match="save_fields"):
        deposit_extent(types.SimpleNamespace(fields={}), scene)


def tall_column_checks(a, spread, height, creep, r):
    """At rest (kinetic energy < 0.1% of its peak, the front still) with the runout between 0.9 x
    Lube's linear fit and 1.1 x his power fit, and the final height within the experiments'."""
    assert int(r.status) == 0
    ke = kinetic_energy(r)
    assert ke[-1] < 1e-3 * ke.max(), ke[-1] / ke.max()
    assert abs(creep) < 0.01 * spread, creep
    # a = 3 lies at the start of Lube's upper regime (a > 2.8: 1.9 a^(2/3) = 3.95); his four media
    # scatter about 10% about the fits, and the linear law gives 3.6
    assert 0.9 * 1.2 * a < spread < 1.1 * 1.9 * a ** (2 / 3), spread
    assert a ** (1 / 3) / 1.42 < height < a ** 0.4, height


def test_tall_column_runs_to_rest_within_lubes_scatter():
    a = 3.0
    spread, height, creep, r = collapse(a)
    tall_column_checks(a, spread, height, creep, r)  # 4.01 and 1.32 here (0.02 m cells)


@pytest.mark.slow
def test_tall_column_on_finer_cells():
    a = 3.0
    spread, height, creep, r = collapse(a, cell_size=0.01)
    tall_column_checks(a, spread, height, creep, r)  # 3.73 and 1.29 here


@pytest.mark.slow
def test_high_column_on_finer_cells():
    """a = 2 on 0.01 m cells, where the plain law (opening_strain = None) fails too."""
    a = 2.0
    spread, height, creep, r = collapse(a, cell_size=0.01)
    tall_column_checks(a, spread, height, creep, r)  # 2.66 and 1.12 here


@pytest.mark.slow
def test_tall_column_without_the_opening_state_fails():
    """The failure the opening state removes: points at the free surface and thrown off the front
    swell stress-free (det F above 50 by 1 s here), are stiff again at each compression at their
    swollen volume, and the run fails (NaN, a negative volume, points off the grid)."""
    *_, r = collapse(3.0, opening_strain=math.inf, throw=False)
    assert int(r.status) != 0


@pytest.mark.slow
@pytest.mark.parametrize("a", [0.5, 1.0, 2.0])
def test_the_opening_state_leaves_the_lower_columns_as_the_plain_law(a):
    """The opening state (the default) against the plain law (opening_strain = inf): runout and
    final height within 2% for the columns the plain law runs to rest (the issue's bound; the
    scheme's own scatter, a 5% smaller step, is up to 3% in runout)."""
    default, plain = collapse(a), collapse(a, opening_strain=math.inf)
    assert abs(default[0] / plain[0] - 1) < 0.02, (default[0], plain[0])
    assert abs(default[1] / plain[1] - 1) < 0.02, (default[1], plain[1])


E, NU = 2000.0, 0.3
K = E / (3 * (1 - 2 * NU))  # bulk modulus [kPa]
LAM = E * NU / ((1 + NU) * (1 - 2 * NU))
MU = E / (2 * (1 + NU))


def point(cohesion=0.0, opening_strain=0.0):
    return types.SimpleNamespace(E=jnp.asarray(E), nu=jnp.asarray(NU), cohesion=jnp.asarray(cohesion),
                                 friction_angle=jnp.asarray(30.0), dilation_angle=jnp.asarray(0.0),
                                 opening_strain=jnp.asarray(opening_strain))


def path(law, p, sigma0, increments):
    """(stress, state) after each of the in-plane isotropic strain increments e (grad du = e I)."""
    state = {k: v[0] for k, v in law.init_state(p, 1, jnp.float64).items()}
    sigma, out = jnp.asarray(sigma0), []
    for e in increments:
        state, sigma = law.update(p, state, sigma, e * jnp.eye(2), 1e-4)
        out.append((np.asarray(sigma), {k: np.asarray(v) for k, v in state.items()}))
    return out


SIGMA0 = np.array([-1.0, -2.0, 0.0, -1.5])  # kPa: inside the cone (phi = 30 degrees)
E_STEP = 0.002


def test_a_dilating_point_opens_and_regains_stress_only_at_its_stress_free_density():
    law = MohrCoulombLaw(opening=True)
    steps = [E_STEP] * 4 + [-E_STEP] * 6
    out = path(law, point(), SIGMA0, steps)
    # the first step frees the point: its opening is the volumetric strain beyond zero stress,
    # tr(sigma0) / (3 K) + 2 e (the elastic strain of sigma0 undone first)
    first = SIGMA0[[0, 1, 3]].sum() / (3 * K) + 2 * E_STEP
    expected = [first + 2 * E_STEP * n for n in range(4)] + [first + 2 * E_STEP * (3 - n) for n in range(1, 4)]
    for (sigma, st), g in zip(out[:7], expected):
        assert np.all(sigma == 0.0) and st["open"] == 1.0
        assert st["opening"] == pytest.approx(g, rel=1e-12)
    # the 8th step closes the opening by first = 0.0031 of its 0.004: the rest, f = 0.225 of the
    # increment, loads from zero stress (plane strain: sxx = syy = 2 (lam + mu) f e, szz = 2 lam f e)
    f = 1.0 - first / (2 * E_STEP)
    sigma, st = out[7]
    np.testing.assert_allclose(sigma, [-2 * (LAM + MU) * f * E_STEP, -2 * (LAM + MU) * f * E_STEP, 0.0,
                                       -2 * LAM * f * E_STEP], rtol=1e-12, atol=1e-12)
    assert st["open"] == 0.0 and st["opening"] == 0.0
    # then it is elastic again: each step adds the full increment's stress
    np.testing.assert_allclose(out[8][0] - out[7][0], [-2 * (LAM + MU) * E_STEP] * 2 + [0.0, -2 * LAM * E_STEP],
                               rtol=1e-12, atol=1e-12)


def test_without_the_opening_state_a_freed_point_is_stiff_at_once():
    """The plain law (the contrast): compressed after the same dilation, the point carries stress
    at the first compressive step, at whatever volume it has."""
    out = path(MohrCoulombLaw(), point(), SIGMA0, [E_STEP] * 4 + [-E_STEP])
    np.testing.assert_allclose(out[-1][0], [-2 * (LAM + MU) * E_STEP] * 2 + [0.0, -2 * LAM * E_STEP], rtol=1e-12)


def test_a_point_dilated_less_than_the_opening_strain_or_cohesive_keeps_the_plain_law():
    steps = [E_STEP] * 4 + [-E_STEP] * 3
    plain = path(MohrCoulombLaw(), point(), SIGMA0, steps)
    loose = path(MohrCoulombLaw(opening=True), point(opening_strain=0.02), SIGMA0, steps)  # 0.0151 < 0.02
    cohesive = path(MohrCoulombLaw(opening=True), point(cohesion=1.0), SIGMA0, steps)
    plain_c = path(MohrCoulombLaw(), point(cohesion=1.0), SIGMA0, steps)
    for (s0, _), (s1, st1), (s2, st2), (s3, _) in zip(plain, loose, cohesive, plain_c):
        np.testing.assert_array_equal(s0, s1)
        np.testing.assert_array_equal(s3, s2)
        assert st1["open"] == 0.0 and st2["open"] == 0.0
    assert loose[3][1]["opening"] == pytest.approx(SIGMA0[[0, 1, 3]].sum() / (3 * K) + 8 * E_STEP, rel=1e-12)


def test_the_loosening_adds_up_over_the_run_and_an_open_point_closes_at_the_loosest_state():
    """Dilation at the apex interrupted by a compression that loads the point still adds up: the point
    opens once the sum passes opening_strain, and compressed it carries stress again at that
    loosest state, not at its initial density."""
    limit = 0.02
    steps = [E_STEP] * 4 + [-E_STEP] + [E_STEP] * 4 + [-E_STEP] * 2
    out = path(MohrCoulombLaw(opening=True), point(opening_strain=limit), SIGMA0, steps)
    first = SIGMA0[[0, 1, 3]].sum() / (3 * K) + 8 * E_STEP  # 0.0151 after the four dilating steps
    one = np.array([-2 * (LAM + MU) * E_STEP] * 2 + [0.0, -2 * LAM * E_STEP])  # one compression from zero stress
    # the compression loads the point elastically; its loosening stays; the next step unloads it
    np.testing.assert_allclose(out[4][0], one, rtol=1e-12)
    assert out[4][1]["opening"] == pytest.approx(first, rel=1e-12) and out[4][1]["open"] == 0.0
    assert np.all(out[5][0] == 0.0) and out[5][1]["opening"] == pytest.approx(first, rel=1e-12)
    # then each step dilates by 2 e: 0.0191 (closed), 0.0231 (open), 0.0271
    for i, n, is_open in ((6, 1, 0.0), (7, 2, 1.0), (8, 3, 1.0)):
        assert out[i][1]["open"] == is_open and out[i][1]["opening"] == pytest.approx(first + 2 * n * E_STEP, rel=1e-12)
        assert np.max(np.abs(out[i][0])) < 1e-12
    # compressed by 2 e it is still 0.0031 looser than the limit: open, no stress
    assert out[9][1]["open"] == 1.0 and np.all(out[9][0] == 0.0)
    assert out[9][1]["opening"] == pytest.approx(first + 4 * E_STEP, rel=1e-12)
    # the next compression passes the limit: its part f beyond loads the point from zero stress
    f = 1.0 - (first + 4 * E_STEP - limit) / (2 * E_STEP)  # 0.225
    sigma, st = out[10]
    assert st["open"] == 0.0 and st["opening"] == limit
    np.testing.assert_allclose(sigma, f * one, rtol=1e-12, atol=1e-12)


def test_the_opening_state_is_the_materials_choice():
    """On by default for a cohesionless material; the plain law for a cohesive one and with
    opening_strain = None (inf is the same), which a scene file writes as inf and reads back."""
    assert jmpm.MohrCoulomb(cohesion=0.0).law == MohrCoulombLaw(opening=True)
    assert jmpm.MohrCoulomb(cohesion=0.0).opening_strain == 2.0
    assert jmpm.MohrCoulomb(cohesion=1.0).law == MohrCoulombLaw()
    for off in (math.inf, None):
        mat = jmpm.MohrCoulomb(cohesion=0.0, opening_strain=off)
        assert mat.law == MohrCoulombLaw() and mat.opening_strain is None
    assert "opening_strain" in MohrCoulombLaw(opening=True).param_names
    assert "opening_strain" not in MohrCoulombLaw().param_names
    scene = granular_collapse(0.5)
    for value in (None, 0.5):
        s = scene.replace(material=dataclasses.replace(scene.material, opening_strain=value))
        assert scene_from_text(jmpm.dump_scene(s)).material == s.material
    assert "opening_strain = inf" in jmpm.dump_scene(scene.replace(material=jmpm.MohrCoulomb(opening_strain=None)))
    for bad, match in ((-0.1, ">= 0"), (-math.inf, "finite"), (math.nan, "finite")):
        with pytest.raises(jmpm.ConfigError, match=f"opening_strain must be {match}"):
            jmpm.MohrCoulomb(cohesion=0.0, opening_strain=bad)
