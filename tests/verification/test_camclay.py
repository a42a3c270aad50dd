"""Modified Cam-Clay, one material point at a time (plane strain), and in a run.

References independent of the return mapping: the closed-form normal compression and swelling lines
(v = N - lambda ln p', v = v_k - kappa ln p') of an oedometric path; the closed-form undrained
(isochoric) stress path of a normally consolidated sample, p'/p'_0 = (M^2 / (M^2 + eta^2))^((lambda -
kappa) / lambda), ending on the critical state line q = M p'; the yield function itself.
"""

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jmpm
from jmpm.laws.cam_clay import CamClayLaw, invariants

LAM, KAP, M, NU = 0.2, 0.04, 1.2, 0.3
LAW = CamClayLaw()


def params(OCR=1.0, pre=0.0, porosity=0.5):
    return SimpleNamespace(nu=jnp.asarray(NU), porosity=jnp.asarray(porosity), lambda_=jnp.asarray(LAM),
                           kappa=jnp.asarray(KAP), M=jnp.asarray(M), OCR=jnp.asarray(OCR),
                           preconsolidation=jnp.asarray(pre))


def start(p0, OCR=1.0):
    """A particle at rest under the isotropic p0 [kPa] with its p_c from the OCR."""
    sigma = jnp.array([-p0, -p0, 0.0, -p0])
    pr = params(OCR)
    st = jax.tree_util.tree_map(lambda a: a[0], LAW.init_state(pr, 1, jnp.float64))
    return pr, LAW.at_rest(pr, st, sigma), sigma


def drive(pr, state, sigma, grad, n):
    """n equal strain increments `grad` (2, 2); the stress path as arrays."""
    step = jax.jit(lambda st, s: LAW.update(pr, st, s, grad, 1.0))
    path = []
    for _ in range(n):
        state, sigma = step(state, sigma)
        path.append((sigma, state))
    return path


def test_oedometer_follows_the_normal_compression_and_swelling_lines():
    pr, st, sig = start(50.0)
    load = drive(pr, st, sig, jnp.array([[0.0, 0.0], [0.0, -2e-4]]), 1500)  # 30% vertical compression
    p = np.array([float(invariants(s)[0]) for s, _ in load])
    v = np.array([float(x["v"]) for _, x in load])
    lnp = np.log(p)
    late = p > 4 * 50.0  # past the transition to the K0 stress ratio
    slope = np.polyfit(lnp[late], v[late], 1)[0]
    assert slope == pytest.approx(-LAM, rel=0.01)
    # on the NCL the stress stays on the yield surface
    s_end, x_end = load[-1]
    pe, qe, _ = invariants(s_end)
    assert abs(float(qe**2 / M**2 + pe * (pe - x_end["pc"]))) < 1e-8 * float(x_end["pc"]) ** 2
    unload = drive(pr, x_end, s_end, jnp.array([[0.0, 0.0], [0.0, 1e-4]]), 300)
    p_u = np.array([float(invariants(s)[0]) for s, _ in unload])
    v_u = np.array([float(x["v"]) for _, x in unload])
    slope_u = np.polyfit(np.log(p_u), v_u, 1)[0]
    assert slope_u == pytest.approx(-KAP, rel=0.01)
    assert all(float(x["eq_plastic_strain"]) == float(x_end["eq_plastic_strain"]) for _, x in unload)  # elastic


def test_undrained_path_of_a_normally_consolidated_sample_is_the_closed_form():
    p0 = 100.0
    pr, st, sig = start(p0)
    # plane-strain isochoric shear: du_x/dx = -du_y/dy, no volume change
    path = drive(pr, st, sig, jnp.array([[5e-5, 0.0], [0.0, -5e-5]]), 2000)
    Lam = (LAM - KAP) / LAM
    err = []
    for s, x in path:
        p, q, _ = (float(a) if np.ndim(a) == 0 else a for a in invariants(s))
        eta = q / p
        err.append(abs(p / p0 - (M**2 / (M**2 + eta**2)) ** Lam))
        assert float(x["v"]) == pytest.approx(float(st["v"]), rel=1e-12)
    assert max(err) < 2e-3, max(err)
    p_end, q_end, _ = invariants(path[-1][0])
    assert float(q_end / p_end) == pytest.approx(M, rel=1e-3)  # at the critical state
    assert float(p_end) == pytest.approx(p0 * 2.0 ** (-Lam), rel=2e-3)


def test_overconsolidated_sample_is_elastic_inside_its_surface_and_yields_on_it():
    pr, st, sig = start(50.0, OCR=4.0)
    assert float(st["pc"]) == pytest.approx(200.0)
    path = drive(pr, st, sig, jnp.array([[0.0, 0.0], [0.0, -1e-4]]), 400)
    pc = np.array([float(x["pc"]) for _, x in path])
    f = np.array([float(invariants(s)[1] ** 2 / M**2 + invariants(s)[0] * (invariants(s)[0] - x["pc"]))
                  for s, x in path])
    first = int(np.argmax(pc > 200.0 * (1 + 1e-12)))
    assert first > 10  # elastic at first
    assert np.all(f[:first] < 0) and np.all(np.abs(f[first:]) < 1e-8 * pc[first:] ** 2)


def test_the_return_is_differentiable_and_matches_finite_differences():
    pr, st, sig = start(80.0)

    @jax.jit
    def final_q(e):  # the 30 increments of `drive`, as one scanned program
        grad = jnp.array([[e, 0.0], [0.0, -e]])

        def one(c, _):
            return LAW.update(pr, c[0], c[1], grad, 1.0), None

        (_, sigma), _ = jax.lax.scan(one, (st, sig), None, length=30)
        return invariants(sigma)[1]

    e = 1e-3
    g = jax.jit(jax.grad(final_q))(e)
    d = 1e-7
    fd = (final_q(e + d) - final_q(e - d)) / (2 * d)
    assert float(g) == pytest.approx(float(fd), rel=1e-5)


def test_cam_clay_material_values_are_checked_and_scene_files_take_it():
    with pytest.raises(jmpm.ConfigError, match="lambda_ must be > kappa"):
        jmpm.CamClay(lambda_=0.02, kappa=0.03)
    with pytest.raises(jmpm.ConfigError, match="OCR must be >= 1"):
        jmpm.CamClay(OCR=0.5)
    sc = jmpm.scenes.seed_column(t_end=10.0, material=jmpm.CamClay(E=2e4, preconsolidation=60.0), gravity=True)
    text = jmpm.problem.scenefile.dump_scene(sc)
    assert 'model = "cam_clay"' in text and jmpm.problem.scenefile.scene_from_text(text) == sc
    with pytest.raises(jmpm.ConfigError, match='lambda_ needs model = "cam_clay"'):
        jmpm.problem.scenefile.scene_from_text(text.replace('model = "cam_clay"\n', ""))
    with pytest.raises(jmpm.ConfigError, match=r"params.kappa must be > 0"):
        jmpm.simulate(jmpm.Params(kappa=-1.0), sc)


def test_normally_consolidated_k0_is_kept_by_one_dimensional_loading():
    """From rest at the law's normal K0 on its yield surface, 1-D (oedometric) loading keeps the stress
    ratio: sigma_xx / sigma_yy stays K0 (`jmpm.laws.cam_clay.normal_k0`, the closed form of that path)."""
    from jmpm.laws.cam_clay import normal_k0

    pr = params()
    k0 = float(normal_k0(pr))
    sv = -60.0
    sigma = jnp.array([k0 * sv, sv, 0.0, k0 * sv])
    st = LAW.at_rest(pr, jax.tree_util.tree_map(lambda a: a[0], LAW.init_state(pr, 1, jnp.float64)), sigma)
    path = drive(pr, st, sigma, jnp.array([[0.0, 0.0], [0.0, -1e-4]]), 500)
    ratio = np.array([float(s[0] / s[1]) for s, _ in path])
    assert np.max(np.abs(ratio - k0)) < 2e-3 * k0, (k0, ratio.min(), ratio.max())
    assert float(path[-1][0][1]) < 1.5 * sv  # it was loaded well past its start


# -- a run: consolidation of a normally consolidated clay under a fill, against a 1-D solution ---------

CLAY = dict(lambda_=0.05, kappa=0.01, M=1.2, nu=0.3, rho=1.8, k=1e-3, porosity=0.5)
FILL = dict(E=2.0e4, nu=0.3, rho=2.0, k=1e-3, porosity=0.5)
H_CLAY, H_FILL, Q = 4.0, 2.0, 10.0


def clay_under_fill(t_end, h=0.5):
    clay = jmpm.CamClay(E=1.5e4, **CLAY)  # E: the stiffest state of the run (about 60 kPa), for the time step
    fill = jmpm.Material(**FILL)
    H = H_CLAY + H_FILL
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(1, round(H / h) + 1)),
                      bodies=(jmpm.Rectangle(0.0, 0.0, h, H), jmpm.Rectangle(0.0, 0.0, h, H_CLAY, material=clay)),
                      material=fill, gravity=True, loads=(jmpm.SurfaceLoad(0.0, h, jmpm.Step(Q)),),
                      gauges=(jmpm.SettlementGauge(0.0, h),), sensors=tuple((h / 2, y) for y in (0.5, 1.5, 2.5, 3.5)),
                      walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                      drainage=jmpm.Drainage(left=False, right=False, bottom=False, top=True),
                      t_end=t_end, output_interval=25.0)


def clay_reference(times, g=9.81, n=240, dt=0.25):
    """1-D consolidation of the clay (on its normal compression line: log strain
    -ln(1 - lambda ln(sigma'/sigma'_0) / v0)) under the elastic fill (log strain (sigma' - sigma'_0)/M),
    drained top, impermeable base, compressible water; backward Euler, Newton on each step.
    Returns settlement of the top (len(times),) and the excess pressure p(z, i)."""
    from scipy.linalg import solve_banded

    H = H_CLAY + H_FILL
    dz = H / n
    z = (np.arange(n) + 0.5) * dz
    clay = z < H_CLAY
    gw = 1.0 * g
    v0 = 1.0 / (1.0 - CLAY["porosity"])
    M_fill = FILL["E"] * (1 - FILL["nu"]) / ((1 + FILL["nu"]) * (1 - 2 * FILL["nu"]))
    s0 = np.where(clay, (FILL["rho"] - 1) * g * H_FILL + (CLAY["rho"] - 1) * g * (H_CLAY - z), (FILL["rho"] - 1) * g * (H - z))
    k = np.where(clay, CLAY["k"], FILL["k"])
    storage = np.where(clay, CLAY["porosity"], FILL["porosity"]) / 2.2e6

    def strain(s):
        return np.where(clay, -np.log(1 - CLAY["lambda_"] * np.log(s / s0) / v0), (s - s0) / M_fill)

    def dstrain(s):
        x = 1 - CLAY["lambda_"] * np.log(s / s0) / v0
        return np.where(clay, CLAY["lambda_"] / (v0 * s * x), 1.0 / M_fill)

    T = np.zeros(n + 1)  # face transmissibilities / dz^2
    T[1:-1] = 2 * k[:-1] * k[1:] / (k[:-1] + k[1:]) / gw / dz**2
    T[-1] = 2 * k[-1] / gw / dz**2
    out_s, out_p, t = [], [], 0.0
    # the step load at t = 0+: undrained, the water takes it (storage against the skeleton)
    u = Q * np.ones(n) * 1.0
    for _ in range(30):
        r = strain(s0 + Q - u) - storage * u
        u = u + r / (dstrain(s0 + Q - u) + storage)
    for t_next in times:
        while t < t_next - 1e-9:
            h = min(dt, t_next - t)
            u_old, eps_old = u.copy(), strain(s0 + Q - u)
            for _ in range(20):
                s = s0 + Q - u
                lap = -(T[:-1] + T[1:]) * u
                lap[1:] += T[1:-1] * u[:-1]
                lap[:-1] += T[1:-1] * u[1:]
                # compression rate = outflow of water + its own compression: d eps/dt = -lap + S du/dt
                r = (strain(s) - eps_old) / h - storage * (u - u_old) / h + lap
                ab = np.zeros((3, n))  # dr/du, tridiagonal
                ab[0, 1:] = T[1:-1]
                ab[1] = -dstrain(s) / h - storage / h - (T[:-1] + T[1:])
                ab[2, :-1] = T[1:-1]
                du = solve_banded((1, 1), ab, -r)
                u = u + du
                if np.max(np.abs(du)) < 1e-12:
                    break
            t += h
        out_s.append(np.sum(dz * (1 - np.exp(-strain(s0 + Q - u)))))
        out_p.append(u.copy())
    return np.array(out_s), lambda zz, i: np.interp(zz, z, out_p[i])


def _against_clay_reference(scene):
    """Run the clay under its fill; assert settlement within 2% and pressures within 2% of the load
    of `clay_reference` from t = 50 s on; return the result."""
    r = jmpm.simulate(jmpm.Params(), scene)
    t = np.asarray(r.times)
    check = t >= 50.0
    s_ref, p_ref = clay_reference(t[check])
    s = np.asarray(r.settlement)[check] - float(r.settlement[0])
    assert np.max(np.abs(s / s_ref - 1)) < 0.02, (s, s_ref)
    z = scene.sensor_positions[:, 1]
    pp = np.asarray(r.pore_pressure)[check]
    err = max(np.max(np.abs(pp[i] - p_ref(z, i))) for i in range(len(s)))
    assert err < 0.02 * Q, err
    return r


@pytest.mark.slow  # CI time; the oedometer's NCL/swelling test stays
def test_normally_consolidated_clay_consolidates_as_the_1d_solution():
    _against_clay_reference(clay_under_fill(200.0))


@pytest.mark.slow  # CI time: the implicit Cam-Clay runs in the trial embankment and the triaxial tests
def test_implicit_steps_consolidate_the_clay_as_the_1d_solution():
    """The same clay under its fill in the implicit mode, 40 steps of 5 s (Newton on the Cam-Clay
    return's consistent tangent by AD): within the explicit run's tolerances of the 1-D solution
    (settlement 0.31%, pressures 0.24% of the load, 3.4 Newton iterations a step, at most 5)."""
    r = _against_clay_reference(clay_under_fill(200.0).replace(dt=5.0, integrator="implicit"))
    assert r.cg_iterations_per_step < 6, r.cg_iterations_per_step
