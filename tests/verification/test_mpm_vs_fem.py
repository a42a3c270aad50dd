"""MPM forward results against the stored FEM reference histories (package data, made by
`python -m jmpm.fem.references src/jmpm/data`), the paper's own verification made permanent."""

import functools

import numpy as np
import pytest

import jmpm
from jmpm.analysis.compare import mpm_dt
from jmpm.fem.references import first_tenth, load_reference, load_scale, reference_path


@functools.lru_cache(maxsize=2)
def _simulated(name, t_end=None):
    """(scene, result): MPM on the scene's defaults (0.5 m cells, 2 x 2 points per cell, stable dt),
    up to t_end (default: the whole stored history); kept for the tests of this module."""
    base = getattr(jmpm.scenes, name)()
    scene = base.replace(dt=mpm_dt(base), t_end=t_end or base.t_end)
    return scene, jmpm.simulate(jmpm.Params(), scene)


def _run(name, t_end=None):
    """`_simulated` against every stored time after the first tenth of the loading."""
    base = getattr(jmpm.scenes, name)()
    scene, r = _simulated(name, t_end)
    ref = load_reference(reference_path(name))
    t = np.asarray(r.times)
    n = len(t)
    np.testing.assert_allclose(t, ref["times"][:n])
    assert t[0] == 0 and np.all(ref["settlements"][0] == 0)
    later = t > first_tenth(base)
    q, _ = load_scale(scene)
    s_mpm, s_fem = np.asarray(r.settlements)[later], ref["settlements"][:n][later]
    dp = np.max(np.abs(np.asarray(r.pore_pressure)[later] - ref["pore_pressure"][:n][later]), axis=0) / q
    return scene, s_mpm, s_fem, dp


def test_seed_column_against_fem():
    _, s_mpm, s_fem, dp = _run("seed_column")
    rel = np.abs(s_mpm[:, 0] / s_fem[:, 0] - 1)
    assert rel.max() < 0.005, rel.max()
    assert dp.max() < 0.02, dp


def _check_strip(scene, s_mpm, s_fem, dp):
    names = [g.name for g in scene.gauges]
    for g in ("centre", "edge"):
        i = names.index(g)
        rel = np.abs(s_mpm[:, i] / s_fem[:, i] - 1)
        assert rel.max() < 0.03, (g, rel.max())
    assert dp.max() < 0.03, dp


@pytest.mark.slow  # CI time (5 min); seed_column against the FEM and the implicit strip footing against it stay
def test_strip_footing_against_fem_through_loading_and_early_consolidation():
    # the first 300 s (the 100 s ramp and the first half of the consolidation) keep CI short; the
    # main consolidation (1000 s, about 3 min) and the full history (about 12 min) are slow tests
    _check_strip(*_run("strip_footing", t_end=300.0))


@pytest.mark.slow
def test_strip_footing_against_fem_through_the_main_consolidation():
    _check_strip(*_run("strip_footing", t_end=1000.0))


@pytest.mark.slow
def test_strip_footing_against_fem_whole_history():
    _check_strip(*_run("strip_footing"))


@pytest.mark.slow
def test_bank_load_against_fem():
    scene, s_mpm, s_fem, dp = _run("bank_load")
    scale = np.abs(s_fem[:, 0])[:, None]  # the crest moves little: compare against the load's settlement
    assert np.max(np.abs(s_mpm - s_fem) / scale) < 0.03
    assert dp.max() < 0.03, dp


def test_explicit_and_implicit_runs_of_the_seed_column_agree():
    # the same scene, the paper's explicit scheme at its stable dt and the implicit mode at dt = 10 s
    # (3 orders of magnitude apart): settlement histories within 0.5% of the final settlement, sensor
    # pressures within 0.5% of the load.  (Frame by frame the relative difference peaks at 0.59% just
    # after the first tenth of the ramp, where the explicit mode is itself 0.47% off the FEM and the
    # implicit one 0.14%: the explicit run's cell-centred drained boundary early on.)
    scene, explicit_run = _simulated("seed_column")
    r = jmpm.simulate(jmpm.Params(), scene.replace(integrator="implicit", dt=10.0))
    t = np.asarray(r.times)
    np.testing.assert_allclose(t, np.asarray(explicit_run.times))
    later = t > first_tenth(scene)
    s_imp, s_exp = np.asarray(r.settlements)[later, 0], np.asarray(explicit_run.settlements)[later, 0]
    assert np.abs(s_imp - s_exp).max() < 0.005 * abs(s_exp[-1]), np.abs(s_imp - s_exp).max() / abs(s_exp[-1])
    assert np.abs(s_imp / s_exp - 1).max() < 0.007  # frame by frame (see above)
    dp = np.abs(np.asarray(r.pore_pressure)[later] - np.asarray(explicit_run.pore_pressure)[later]).max()
    assert dp < 0.005 * 50.0, dp
