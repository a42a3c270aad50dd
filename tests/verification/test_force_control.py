"""Explicit force control: a force-controlled rigid plate whose force balance is solved within the
step (`jmpm.boundary.footing.BasePairs`).

References independent of the solver: the applied force itself (a plate without mass: the soil's
reaction is the force at every step); Mandel's closed-form settlement of a saturated specimen
squeezed by a smooth rigid plate (Abousleiman et al. 1996, plane strain; the undrained settlement
sigma b (1 - nu_u) / (2 G) at once, the drained sigma b (1 - nu) / (2 G) in the end); the same
scene run under displacement control at the settlement rate the forced run found.
"""

import numpy as np
import pytest
from scipy.optimize import brentq

import jmpm

MAT = dict(E=1.0e4, nu=0.3, rho=1.8, k=1.0e-4)  # c_v = k M / gamma_w = 0.137 m2/s


def mandel_specimen(cells, t_ramp, sigma=10.0, t_end=None, damping=0.0, safety=0.9, output_interval=None):
    """A quarter of a saturated specimen 2 m x 2 m (half-width a = 1 m, half-height b = 1 m, symmetry
    rollers on the left and bottom), drained on its free right side, squeezed over its whole top by a
    smooth rigid impermeable plate pushed by sigma a [kN/m] (ramped over t_ramp [s]), `cells` cells per
    half-width, explicit (local damping `damping`, dt = `safety` x the stability limit)."""
    h = 1.0 / cells
    t_end = t_end if t_end is not None else 2.0 * t_ramp + 0.2
    out = output_interval if output_interval is not None else t_end / 20
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(cells + 2, cells + 2)),
                      bodies=(jmpm.Rectangle(0, 0, 1.0, 1.0),), material=jmpm.Material(**MAT),
                      walls=jmpm.Walls(left="roller", right="free", bottom="roller", top="free"),
                      drainage=jmpm.Drainage(left=False, right=True, bottom=False, top=False),
                      footings=(jmpm.RigidFooting(0.0, 1.0, force=jmpm.Ramp(sigma * 1.0, t_ramp)),),
                      integrator=jmpm.Explicit(damping=damping, safety=safety), t_end=t_end, output_interval=out)


def force_error(scene, t_after):
    """The largest relative error of the frames' mean plate force against its target after t_after [s],
    and the run."""
    r = jmpm.simulate(jmpm.Params(), scene, throw=False)
    t = np.asarray(r.times)
    F = np.asarray(r.footing_force[:, 0])
    target = scene.footings[0].force.q
    late = t > t_after
    return float(np.max(np.abs(F[late] / target - 1))), r


def layer_under_footing(drive, t_end, h=0.125):
    """A dry elastic layer 2 m wide, 1 m deep on a fixed base (half model), a smooth rigid footing
    0.5 m wide (half-width) on it, driven by ``drive`` (the `jmpm.RigidFooting` keywords)."""
    W, D = 2.0, 1.0
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round(W / h), round(D / h) + 2)),
                      bodies=(jmpm.Rectangle(0, 0, W, D),), material=jmpm.Material(E=1.0e4, nu=0.3, rho=1.8),
                      water=False, footings=(jmpm.RigidFooting(0.0, 0.5, **drive),), t_end=t_end,
                      output_interval=t_end / 40)


def mandel_settlement(t, sigma=10.0, a=1.0, b=1.0, E=1.0e4, nu=0.3, k=1.0e-4, Kf=2.2e6, porosity=0.4, g=9.81):
    """Mandel's settlement [m] of the plate at times t (n,) [s] after a step load sigma [kPa] (Abousleiman
    et al. 1996, incompressible grains, plane strain): s = (sigma b / (2 G)) [(1 - nu) - 2 (1 - nu_u)
    sum_i sin(a_i) cos(a_i) / (a_i - sin(a_i) cos(a_i)) exp(-a_i^2 c t / a^2)], tan(a_i) = a_i (1 - nu) /
    (nu_u - nu), B = 1 / (1 + n K / Kf), nu_u = (3 nu + B (1 - 2 nu)) / (3 - B (1 - 2 nu)), c = 2 kappa
    B^2 G (1 - nu) (1 + nu_u)^2 / (9 (1 - nu_u) (nu_u - nu)), kappa = k / g (rho_w = 1 t/m3).
    Returns (s (n,), s undrained, s drained)."""
    G, K = E / (2 * (1 + nu)), E / (3 * (1 - 2 * nu))
    B = 1.0 / (1.0 + porosity * K / Kf)
    nu_u = (3 * nu + B * (1 - 2 * nu)) / (3 - B * (1 - 2 * nu))
    c = 2 * (k / g) * B**2 * G * (1 - nu) * (1 + nu_u) ** 2 / (9 * (1 - nu_u) * (nu_u - nu))
    r = (1 - nu) / (nu_u - nu)
    # (r > 1: one root in each (i pi, i pi + pi / 2), i >= 0)
    roots = np.array([brentq(lambda x: np.tan(x) - r * x, i * np.pi + 1e-6, i * np.pi + np.pi / 2 - 1e-9)
                      for i in range(400)])
    weight = np.sin(roots) * np.cos(roots) / (roots - np.sin(roots) * np.cos(roots))
    series = np.exp(-np.outer(np.asarray(t, float), roots**2) * c / a**2) @ weight
    scale = sigma * b / (2 * G)
    return scale * ((1 - nu) - 2 * (1 - nu_u) * series), scale * (1 - nu_u), scale * (1 - nu)


def mandel_ramp_settlement(t, t_ramp, **kw):
    """Mandel's settlement under a load ramped over t_ramp and held (Duhamel's integral of
    `mandel_settlement`, by the trapezoid rule over 400 pieces of the loading), at times t (n,) [s]."""
    out = []
    for ti in np.asarray(t, float):
        if ti <= 0:
            out.append(0.0)
            continue
        tau = np.linspace(0.0, min(ti, t_ramp), 401)
        out.append(np.trapezoid(mandel_settlement(ti - tau, **kw)[0], tau) / t_ramp)
    return np.array(out)


@pytest.mark.parametrize("cells", [pytest.param(4, marks=pytest.mark.slow), 8])  # CI time: the finer one
def test_force_controlled_plate_on_a_saturated_specimen_carries_its_force_after_a_short_ramp(cells):
    """The force reached in 0.02 s (under a third of the specimen's first vertical period, about
    0.07 s): the plate's reaction is its force within 1% in every frame after the ramp, and the plate
    rings about Mandel's settlement with a swing that does not grow (the lagged feedback of a plate
    with a numerical mass swung the force by 95%, growing)."""
    t_ramp, t_end = 0.02, 0.3
    sc = mandel_specimen(cells, t_ramp, t_end=t_end, output_interval=0.01)
    err, r = force_error(sc, t_ramp + sc.output_interval)
    assert int(np.max(np.asarray(r.status))) == 0
    assert err < 0.01, err
    t, s = np.asarray(r.times), np.asarray(r.footing_settlement[:, 0])
    _, _, drained = mandel_settlement([0.0])
    assert np.all(s[1:] > 0) and np.all(s < 2 * drained), s / drained  # a step load's dynamic bound
    mid = 0.5 * (t_ramp + t_end)
    first, last = s[(t > t_ramp) & (t <= mid)], s[t > mid]
    assert np.ptp(last) <= np.ptp(first), (np.ptp(first) / drained, np.ptp(last) / drained)


@pytest.mark.parametrize("cells", [pytest.param(4, marks=pytest.mark.slow), 8])  # CI time: the finer one
def test_force_controlled_plate_on_a_saturated_specimen_follows_mandel_with_damping(cells):
    """The force ramped over 5% of the consolidation time a^2 / c (0.36 s) on the damped specimen (local
    damping 0.1): the reaction is the force within 1% after the ramp, and the settlement follows
    Mandel's closed form within 10% (-4 ... +5% at 4 cells, -6 ... +1% at 8; the implicit mode's
    quasi-static run at 8 cells is +5.5 ... +8% off it too: the discretisation's, not the plate's).
    dt is 0.8 x the stability limit: with local damping 0.1 the specimen under a plain surface load,
    without a footing, is unstable at 0.9 x at 8 cells."""
    t_ramp, t_end = 0.36, 0.56
    sc = mandel_specimen(cells, t_ramp, t_end=t_end, output_interval=0.04, damping=0.1, safety=0.8)
    err, r = force_error(sc, t_ramp + sc.output_interval)
    assert int(np.max(np.asarray(r.status))) == 0
    assert err < 0.01, err
    t, s = np.asarray(r.times), np.asarray(r.footing_settlement[:, 0])
    ref = mandel_ramp_settlement(t, t_ramp)
    late = t > t_ramp
    np.testing.assert_allclose(s[late], ref[late], rtol=0.1)


def test_force_controlled_footing_on_an_elastic_layer_settles_as_displacement_control():
    """A footing pushed 1 mm (in 0.5 s, a smooth velocity pulse) and held gives the force F; the same
    footing under F ramped in 0.5 s and held settles those 1 mm: within 1% in every held frame (mean
    -0.03%, swing 0.23%; the lagged feedback of a numerical mass swung the settlement by 150% and the
    force by 21%)."""
    t_ramp, s0, t_end = 0.5, 1.0e-3, 2.0
    pulse = jmpm.Table(times=(0.0, t_ramp / 2, t_ramp), values=(0.0, 2 * s0 / t_ramp, 0.0))
    pushed = jmpm.simulate(jmpm.Params(), layer_under_footing(dict(velocity=pulse), t_end, h=0.25))
    t = np.asarray(pushed.times)
    held = t > 2 * t_ramp
    np.testing.assert_allclose(np.asarray(pushed.footing_settlement[:, 0])[held], s0, rtol=1e-12)
    F = float(np.mean(np.asarray(pushed.footing_force[:, 0])[held]))
    forced = jmpm.simulate(jmpm.Params(), layer_under_footing(dict(force=jmpm.Ramp(F, t_ramp)), t_end, h=0.25))
    np.testing.assert_allclose(np.asarray(forced.footing_force[:, 0])[held], F, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(forced.footing_settlement[:, 0])[held], s0, rtol=0.01)
