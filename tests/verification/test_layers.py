"""Layered ground: each body its own material, `Params` per material, gravity with a water table.

The references are computed here, independently of the solver: a 1-D finite-volume consolidation
of the layered column and the hand-summed geostatic stress.
"""

import jax
import numpy as np
import pytest
import scipy.linalg

import jmpm

DT = 0.008  # s (stable for both materials below on 0.5 m cells)
SOFT = jmpm.Material(E=2500.0, k=1e-5)  # the lower 5 m of the column: softer and 5.5x less permeable
H, H_SOFT = 10.0, 5.0


def _layered_column(**kw):
    base = jmpm.scenes.seed_column(dt=DT, **kw)
    col = base.bodies[0]
    return base.replace(bodies=(col, jmpm.Rectangle(col.x0, 0.0, col.x1, H_SOFT, material=SOFT)))


def _constrained(m):
    return m.E * (1 - m.nu) / ((1 + m.nu) * (1 - 2 * m.nu))


def layered_consolidation(scene, times, n_cells=400, dt=0.5, soft=SOFT):
    """1-D small-strain consolidation of the two-layer column (drained top, impermeable base),
    compressible pore water, the scene's load history; backward Euler on cells, harmonic-mean face
    permeability.  Returns settlement (len(times),) [m] and p(z, t) as a function."""
    dz = H / n_cells
    zc = (np.arange(n_cells) + 0.5) * dz
    mats = [soft if z < H_SOFT else scene.material for z in zc]
    mv = np.array([1.0 / _constrained(m) for m in mats])
    k = np.array([m.k for m in mats])
    gw = scene.material.rho_w * scene.g
    storage = mv + scene.material.porosity / scene.material.Kf
    kf = 2 * k[:-1] * k[1:] / (k[:-1] + k[1:])  # interior faces
    T = np.zeros(n_cells + 1)
    T[1:-1] = kf / gw / dz**2
    T[-1] = 2 * k[-1] / gw / dz**2  # the drained top, half a cell away
    A = np.diag(storage / dt + T[:-1] + T[1:]) - np.diag(T[1:-1], 1) - np.diag(T[1:-1], -1)
    lu = scipy.linalg.lu_factor(A)
    tab = scene.loads[0].q.table()
    q_of = lambda t: np.interp(t, tab.times, tab.values)  # noqa: E731
    p = np.zeros(n_cells)
    t, out_s, out_p = 0.0, [], []
    for t_next in times:
        while t < t_next - 1e-9:
            h = min(dt, t_next - t)
            if h != dt:
                step_lu = scipy.linalg.lu_factor(A + np.diag(storage / h - storage / dt))
            else:
                step_lu = lu
            p = scipy.linalg.lu_solve(step_lu, storage / h * p + mv * (q_of(t + h) - q_of(t)) / h)
            t += h
        out_s.append(np.sum(mv * (q_of(t) - p)) * dz)
        out_p.append(p.copy())
    return np.array(out_s), lambda z, i: np.interp(z, zc, out_p[i])


@pytest.fixture(scope="module")
def column_run():
    scene = _layered_column(t_end=2000.0, output_interval=50.0)
    return scene, jmpm.simulate(jmpm.Params(), scene)


def test_the_last_body_decides_and_materials_are_listed(column_run):
    scene, r = column_run
    assert scene.materials == (scene.material, SOFT)
    assert scene.body_material_index(1) == 1 and scene.body_material_index(0) == 0
    model = jmpm.discretisation.discretize(scene)
    y = np.asarray(model.x0_p[:, 1])
    np.testing.assert_array_equal(np.asarray(model.material_p), (y < H_SOFT).astype(int))
    # dt = "auto" and the stability check take the most demanding material
    limits = [scene.replace(bodies=scene.bodies[:1], material=m).stability_limit() for m in scene.materials]
    assert scene.stability_limit() == pytest.approx(min(limits))


def test_layered_column_matches_a_1d_finite_volume_solution(column_run):
    scene, r = column_run
    t = np.asarray(r.times)
    check = t >= 200.0
    s_ref, p_ref = layered_consolidation(scene, t[check])
    s = np.asarray(r.settlement)[check]
    assert np.max(np.abs(s / s_ref - 1)) < 0.01, np.max(np.abs(s / s_ref - 1))
    z = scene.sensor_positions[:, 1]
    pp = np.asarray(r.pore_pressure)[check]
    # a sensor reads the cell pressures interpolated between cell centres: the reference is sampled the
    # same way (at the interface, y = 5 m, the profile has a kink that a point value would not average)
    h = scene.grid.cell_size
    centres = (np.arange(int(H / h)) + 0.5) * h
    err = max(np.max(np.abs(pp[i] - np.interp(z, centres, p_ref(centres, i)))) for i in range(len(s)))
    assert err < 0.02 * 50.0, err
    # the layers matter: against the column of the top material alone the misfit is many times larger
    uniform_s, _ = layered_consolidation(scene, t[check], soft=scene.material)
    assert np.max(np.abs(s / uniform_s - 1)) > 5 * np.max(np.abs(s / s_ref - 1))


@pytest.mark.slow  # CI time; gradient checks of one-material, implicit and batched runs stay
def test_gradients_reach_each_layers_values():
    scene = _layered_column(t_end=200.0, output_interval=50.0)

    def settle(E1, k1):
        p = jmpm.Params(materials={1: jmpm.Params(E=E1, k=k1)})
        return jmpm.simulate(p, scene).settlement[-1]

    E1, k1 = SOFT.E, SOFT.k
    gE, gk = jax.grad(settle, argnums=(0, 1))(E1, k1)
    for g, f, x in ((gE, lambda e: settle(e, k1), E1), (gk, lambda kk: settle(E1, kk), k1)):
        d = 1e-4 * x
        fd = (float(f(x + d)) - float(f(x - d))) / (2 * d)
        assert float(g) == pytest.approx(fd, rel=1e-4)
    assert float(gE) < 0 and float(gk) > 0  # a stiffer layer settles less, a more permeable one faster


def test_params_address_a_layer_by_flat_name_and_refuse_what_is_not_there():
    scene = _layered_column(t_end=100.0, output_interval=50.0)
    p = jmpm.Params(k=1e-4, materials={1: jmpm.Params(E=2000.0)})
    flat = p.flat(scene)
    assert flat["k"] == 1e-4 and flat["E[1]"] == 2000.0 and flat["k[1]"] == SOFT.k and "Kf[1]" not in flat
    assert jmpm.Params.from_flat(flat).flat(scene) == flat
    assert p.with_flat({"k[1]": 2e-6}).flat(scene)["k[1]"] == 2e-6
    with pytest.raises(jmpm.ConfigError, match=r"params.materials\[2\]: no such material"):
        jmpm.simulate(jmpm.Params(materials={2: jmpm.Params(E=1.0)}), scene)
    with pytest.raises(jmpm.ConfigError, match=r"params.materials\[1\].E .*must be > 0"):
        jmpm.simulate(jmpm.Params(materials={1: jmpm.Params(E=-1.0)}), scene)
    with pytest.raises(jmpm.ConfigError, match="one fluid"):
        jmpm.simulate(jmpm.Params(materials={1: jmpm.Params(Kf=1e6)}), scene)
    with pytest.raises(jmpm.ConfigError, match=r"params.materials\[1\].cohesion is set"):
        jmpm.simulate(jmpm.Params(materials={1: jmpm.Params(cohesion=5.0)}), scene)
    with pytest.raises(jmpm.ConfigError, match="one fluid"):
        scene.replace(bodies=(scene.bodies[0], jmpm.Rectangle(0, 0, 0.5, 5, material=jmpm.Material(Kf=1e6))))
    with pytest.raises(jmpm.ConfigError, match="rectangle.material must be a jmpm.Material"):
        jmpm.Rectangle(0, 0, 1, 1, material="clay")
    with pytest.raises(jmpm.ConfigError, match="not a parameter name"):
        jmpm.Params.from_flat({"E[x]": 1.0})


def test_scene_files_carry_body_materials_and_the_water_table(tmp_path):
    mc = jmpm.MohrCoulomb(E=8000.0, cohesion=12.0, friction_angle=25.0)
    scene = _layered_column(t_end=100.0, output_interval=50.0, gravity=True, water_table=8.0)
    scene = scene.replace(bodies=scene.bodies + (jmpm.Rectangle(0.0, 8.0, 0.5, 10.0, material=mc),))
    text = jmpm.problem.scenefile.dump_scene(scene)
    back = jmpm.problem.scenefile.scene_from_text(text)
    assert back == scene and back.materials == scene.materials and back.water_table == 8.0
    bad = text.replace("cohesion = 12.0", "cohesion = -1.0")
    with pytest.raises(jmpm.ConfigError, match=r"bodies\[2\].material.cohesion must be >= 0"):
        jmpm.problem.scenefile.scene_from_text(bad)


def _sigma_v_by_hand(y, y_top, table, layers, rho_w, g):
    """Vertical effective stress at height y: the weight of each layer's part above, buoyant below the
    table.  layers: (y_bottom, y_top, rho) from the top down."""
    sv = 0.0
    for lo, hi, rho in layers:
        lo, hi = max(lo, y), min(hi, y_top)
        if hi <= lo:
            continue
        dry = max(0.0, hi - max(lo, table))
        wet = (hi - lo) - dry
        sv += g * (rho * dry + (rho - rho_w) * wet)
    return -sv


def test_layered_ground_with_a_water_table_starts_at_rest():
    # elastic fill over a Mohr-Coulomb clay (two laws: MixedLaw), the water table inside the fill
    clay = jmpm.MohrCoulomb(E=6000.0, nu=0.3, rho=1.7, k=1e-6, cohesion=15.0, friction_angle=20.0)
    fill = jmpm.Material(E=20000.0, nu=0.3, rho=1.9, k=1e-4)
    base = jmpm.scenes.seed_column(dt=0.004, t_end=10.0, output_interval=2.0, loads=(), gravity=True, width_cells=2,
                                   material=fill, water_table=7.0)
    col = base.bodies[0]
    scene = base.replace(bodies=(col, jmpm.Rectangle(col.x0, 0.0, col.x1, 5.0, material=clay)),
                         output=jmpm.OutputOptions(save_fields=True))
    assert isinstance(jmpm.discretisation.discretize(scene).law, jmpm.laws.base.MixedLaw)
    r = jmpm.simulate(jmpm.Params(), scene)
    x = np.asarray(r.fields["x"][0])
    sig = np.asarray(r.fields["sigma"][0])
    layers = [(5.0, 10.0, fill.rho), (0.0, 5.0, clay.rho)]
    sv = np.array([_sigma_v_by_hand(y, 10.0, 7.0, layers, 1.0, scene.g) for y in x[:, 1]])
    np.testing.assert_allclose(sig[:, 1], sv, rtol=1e-12, atol=1e-9)
    k0 = np.where(x[:, 1] < 5.0, 1 - np.sin(np.radians(20.0)), 0.3 / 0.7)  # Jaky in the clay, elastic in the fill
    np.testing.assert_allclose(sig[:, 0], k0 * sv, rtol=1e-12, atol=1e-9)
    # at rest: nothing moves or pressurises beyond discretisation noise, nothing yields
    assert np.max(np.abs(np.asarray(r.settlement))) < 1e-4
    assert np.max(np.abs(np.asarray(r.pore_pressure))) < 0.5
    assert float(np.max(np.asarray(r.fields["eq_plastic_strain"]))) == 0.0
