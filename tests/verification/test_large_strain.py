"""Large deformation: soft columns to 30% strain against the large-strain reference
(`jmpm.analytic.LargeStrainConsolidation`), a wide column staying one-dimensional, a soft strip
footing converging under refinement, mass conservation and gradients through a large-strain run."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jmpm
from jmpm.analysis.analytic import LargeStrainConsolidation
from jmpm.problem.scene import Material, Ramp, Step, SurfaceLoad

SOIL = dict(E=1000.0, nu=0.25, k=2e-3)  # M = 1200 kPa, c_v = 0.245 m2/s: 93% consolidated at 500 s
M = 1200.0
RAMP = 25.0  # s


def _column(strain, ramp, h, ppc, width=1, t_end=500.0, output_interval=5.0, **kw):
    q = M * math.log(1.0 / (1.0 - strain))  # final strain 1 - exp(-q / M)
    load = Ramp(q, RAMP) if ramp else Step(q)
    return q, jmpm.scenes.seed_column(cell_size=h, points_per_cell=ppc, t_end=t_end, width_cells=width,
                                      output_interval=output_interval, material=Material(**SOIL),
                                      loads=(SurfaceLoad(0.0, width * h, load),), **kw)


def _errors(q, ramp, scene, result):
    ref = LargeStrainConsolidation.for_scene(scene)
    s, s_ref = np.asarray(result.settlement), ref.settlement(result.times)
    final = ref.final_settlement()
    after = result.times >= (RAMP if ramp else 0.0)
    ys = np.array([y for _, y in scene.sensor_positions])
    p_ref = ref.pressure(10.0 - ys, result.times)
    return (np.max(np.abs(s - s_ref)[after]) / final, np.max(np.maximum(-np.diff(s), 0.0)) / final,
            np.max(np.abs(np.asarray(result.pore_pressure) - p_ref)[1:]) / q)


def _check_column(strain, ramp, h, ppc):
    q, scene = _column(strain, ramp, h, ppc)
    r = jmpm.simulate(jmpm.Params(), scene)
    s_err, back, p_err = _errors(q, ramp, scene, r)
    label = f"strain {strain}, {'ramp' if ramp else 'step'}, h {h}, {ppc}x{ppc}"
    assert s_err < 0.01, (label, s_err)
    assert p_err < 0.02, (label, p_err)
    assert back < 1e-3, (label, back)
    return s_err


# every grid and every points-per-cell count, every strain and both loads, in six runs (the full
# 36-run matrix is the slow test below and `benchmarks/large_strain.py`)
# each strain, ramp and step, both cell sizes and 1-3 points per cell once (CI time); all 36 are the slow matrix
CI_CASES = [(0.1, True, 0.5, 1), (0.3, False, 0.5, 3), (0.2, True, 0.25, 2)]


@pytest.mark.parametrize("strain, ramp, h, ppc", CI_CASES)
def test_soft_columns_to_30_percent_strain_follow_the_large_strain_reference(strain, ramp, h, ppc):
    """Settlement within 1% of the reference from the end of the ramp on, pore pressure within 2% of
    the load, never moving backwards by more than 0.1% of the final settlement."""
    _check_column(strain, ramp, h, ppc)


@pytest.mark.slow
@pytest.mark.parametrize("h, ppc", [(0.5, 1), (0.5, 2), (0.5, 3), (0.25, 1), (0.25, 2), (0.25, 3)])
def test_soft_columns_full_matrix(h, ppc):
    for strain in (0.1, 0.2, 0.3):
        for ramp in (True, False):
            _check_column(strain, ramp, h, ppc)


def test_halving_the_cells_does_not_increase_the_error():
    errs = []
    for h in (0.5, 0.25):
        q, scene = _column(0.3, True, h, 2)
        errs.append(_errors(q, True, scene, jmpm.simulate(jmpm.Params(), scene))[0])
    assert errs[1] <= errs[0], errs


def test_the_paper_shape_functions_fail_the_same_column():
    """The diagnosis, kept as a test: with the paper's linear (Q4) shape functions the 10% strain
    column is off by several percent (cell crossing), while GIMP is within 1%."""
    q, scene = _column(0.1, True, 0.5, 2, shape_functions="linear")
    r = jmpm.simulate(jmpm.Params(), scene, throw=False)
    assert r.failed or _errors(q, True, scene, r)[0] > 0.02


def test_a_column_four_cells_wide_stays_laterally_uniform_at_20_percent_strain():
    q, scene = _column(0.2, True, 0.5, 2, width=4, t_end=250.0, output_interval=25.0, output=jmpm.OutputOptions(save_fields=True))
    r = jmpm.simulate(jmpm.Params(), scene)
    x, u = np.asarray(r.fields["x"][-1]), np.asarray(r.fields["u"][-1])
    x0 = x - u
    rows = np.round(x0[:, 1], 6)
    settle = float(r.settlement[-1])
    assert settle > 0.5 * 10.0 * 0.2  # past half of the final 20% strain at t = 250 s
    for y in np.unique(rows):
        uy = u[rows == y, 1]
        assert np.ptp(uy) < 1e-6 * settle, (y, np.ptp(uy))
    assert np.max(np.abs(u[:, 0])) < 1e-6 * settle  # no lateral motion
    assert _errors(q, True, scene, r)[0] < 0.01


def _soft_footing(h, **kw):
    """A soft strip footing (half model, half-width 1 m) on a 6 m x 4 m dry elastic layer, loaded
    over 2 s and held: it settles by 0.24 m, 12% of its width (2 m)."""
    W, H = 6.0, 4.0
    return jmpm.Scene(
        grid=jmpm.Grid(cell_size=h, shape=(int(W / h), int(H / h) + 2)),
        bodies=(jmpm.Rectangle(0.0, 0.0, W, H),), material=Material(E=1000.0, nu=0.3, rho=1.8),
        points_per_cell=2, t_end=4.0, output_interval=0.5, water=False,
        walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
        loads=(SurfaceLoad(0.0, 1.0, Ramp(120.0, 2.0)),), gauges=(jmpm.SettlementGauge(0.0, 1.0, name="footing"),),
        name="soft_footing", **kw)


@pytest.mark.slow  # CI time; the columns' refinement test stays
def test_soft_strip_footing_converges_under_refinement_and_conserves_mass():
    s = {}
    for h in (0.5, 0.25, 0.125):
        scene = _soft_footing(h, output=jmpm.OutputOptions(save_fields=True))
        r = jmpm.simulate(jmpm.Params(), scene)
        s[h] = float(r.settlement[-1])
        # mass: the points' masses are fixed, and the grid receives exactly all of them (partition of unity)
        vol = np.asarray(r.fields["vol"][-1])
        model = jmpm.discretisation.discretize(scene)
        sup = jmpm.kernels.shape.support("gimp", model.spec, jnp.asarray(r.fields["x"][-1]),
                                 jnp.asarray(r.fields["F"][-1]), model.vol0_p, jnp.asarray(vol))
        np.testing.assert_allclose(np.asarray(sup.N.sum(axis=1)), 1.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(sup.frac.sum(axis=1)), 1.0, rtol=0, atol=1e-12)
        assert np.all(vol > 0)
    assert s[0.125] > 0.1 * 2.0  # more than 10% of the footing width
    d1, d2 = abs(s[0.25] - s[0.5]), abs(s[0.125] - s[0.25])
    assert d2 < d1, s


@pytest.mark.slow  # CI time; gradients of small-strain, layered and implicit runs stay
def test_gradients_through_a_20_percent_strain_run_match_central_differences():
    """jax.grad of the settlement after 150 s of a 20%-strain column (12% reached) against central
    differences.  With GIMP the weights are continuous but their slopes jump when a domain edge
    crosses a cell face, so the settlement is piecewise smooth in E and k: a difference quotient
    over 1e-6 of the value sees one smooth piece and matches the gradient to 1e-4; over 1e-2 it
    averages over many kinks and is within 1% (0.2-0.3% here)."""
    q, scene = _column(0.2, True, 0.5, 2, t_end=150.0, output_interval=50.0)
    base = dict(E=SOIL["E"], k=SOIL["k"])

    def settlement(E, k):
        return jmpm.simulate(jmpm.Params(E=E, k=k), scene).settlement[-1]

    g = jax.grad(settlement, argnums=(0, 1))(jnp.asarray(base["E"]), jnp.asarray(base["k"]))
    for i, name in enumerate(("E", "k")):
        for rel, tol in ((1e-6, 1e-4), (1e-2, 1e-2)):
            step = rel * base[name]
            hi = dict(base, **{name: base[name] + step})
            lo = dict(base, **{name: base[name] - step})
            fd = (float(settlement(**hi)) - float(settlement(**lo))) / (2 * step)
            assert abs(float(g[i]) / fd - 1) < tol, (name, rel, float(g[i]), fd)
