"""Calibration of a staged fill's clay and forecasts from it (`jmpm.analysis.forecast`).

The scene: a half model of two 1 m lifts (2:1 slopes, drained fill) placed 60 days apart on 4 m of
elastic clay drained at its top and base, implicit.  Its synthetic record (the model itself at the
truth, with noise) is fitted from starts a factor of 3 off.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jmpm
from jmpm.analysis import forecast, inverse

DAY = 86400.0
K_TRUE, E_TRUE = 1e-9, 2000.0
BOUNDS = {"k": (1e-11, 1e-7), "E": (200.0, 2e4)}


def staged_clay(t_end_days=240.0, interval_days=20.0):
    fill = jmpm.Material(E=2.0e4, nu=0.3, rho=2.0, k=1e-5)
    return jmpm.Scene(
        grid=jmpm.Grid(cell_size=1.0, shape=(12, 7)),
        bodies=(jmpm.Rectangle(0.0, 0.0, 12.0, 4.0),
                jmpm.Polygon(((0.0, 4.0), (6.0, 4.0), (4.0, 5.0), (0.0, 5.0)), material=fill, name="lift 1"),
                jmpm.Polygon(((0.0, 5.0), (4.0, 5.0), (2.0, 6.0), (0.0, 6.0)), material=fill, name="lift 2")),
        material=jmpm.Material(E=E_TRUE, nu=0.3, rho=1.6, k=K_TRUE, porosity=0.5),
        stages=(jmpm.Stage(0.0, 20 * DAY, activate=("lift 1",)), jmpm.Stage(60 * DAY, 20 * DAY, activate=("lift 2",))),
        walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
        drainage=jmpm.Drainage(left=False, right=False, bottom=True, top=True),
        gravity=True, water_table=4.0, gauges=(jmpm.SettlementGauge(0.0, 1.0, name="centre"),),
        sensors=((0.25, 2.0),), integrator=jmpm.Implicit(steps_per_consolidation_time=40.0), dt="auto",
        t_end=t_end_days * DAY, output_interval=interval_days * DAY, name="staged_clay")


def test_the_staged_fill_settlement_gradient_is_the_central_difference():
    """What the calibration below descends on: d/d ln k and d/d ln E of the sum of the centre plate's
    settlements over two lifts (implicit, the implicit function theorem at each step, through the
    lagged Newton matrices of the staged fill) equal central differences in log space."""
    scene = staged_clay(t_end_days=120.0)

    def f(log_k, log_E):
        r = jmpm.simulate(jmpm.Params(k=jnp.exp(log_k), E=jnp.exp(log_E)), scene)
        return jnp.sum(r.settlements[:, 0])

    x0 = (float(np.log(K_TRUE)), float(np.log(E_TRUE)))
    g = jax.grad(f, argnums=(0, 1))(*x0)
    for i in range(2):
        h = 1e-4
        xp, xm = list(x0), list(x0)
        xp[i] += h
        xm[i] -= h
        fd = (float(f(*xp)) - float(f(*xm))) / (2 * h)
        assert np.isfinite(float(g[i])) and abs(float(g[i]) / fd - 1) < 1e-5, (i, g[i], fd)


@pytest.mark.slow  # CI time: 40 calibration steps of an implicit staged run; its gradient is checked above
def test_the_staged_fill_calibration_recovers_k_and_E_and_its_standard_errors_cover_them():
    """1% noise on the centre plate and a mid-depth piezometer: k and E within 2% of the truth, each
    within two standard errors of it."""
    scene = staged_clay()
    obs = inverse.synthetic(scene, jmpm.Params(k=K_TRUE, E=E_TRUE), noise=0.01, seed=1)
    cal = inverse.calibrate(scene, obs, jmpm.Params(k=3 * K_TRUE, E=E_TRUE / 3), steps=40, bounds=BOUNDS)
    for name, truth in (("k", K_TRUE), ("E", E_TRUE)):
        assert abs(cal.fitted[name] / truth - 1) < 0.02, cal.fitted
        assert abs(cal.fitted[name] - truth) < 2 * cal.std_errors[name], (name, cal.fitted, cal.std_errors)


def test_up_to_cuts_each_history_and_refuses_what_cannot_be_cut():
    t = np.linspace(0.0, 10.0, 11)
    a = inverse.Series("settlement", 0, t, t**2, sigma=np.full(11, 0.5))
    b = inverse.Series("pressure", 1, t + 5.0, t, sigma=0.1)
    cut = forecast.up_to([a, b], 4.5)
    assert len(cut) == 1 and np.array_equal(cut[0].times, t[:5]) and np.array_equal(cut[0].values, t[:5] ** 2)
    assert cut[0].sigma.shape == (5,)
    both = forecast.up_to([a, b], 7.0)
    assert [len(o.times) for o in both] == [8, 3] and both[1].sigma == 0.1
    with pytest.raises(jmpm.ConfigError, match="no observation"):
        forecast.up_to([b], 1.0)
    with pytest.raises(jmpm.ConfigError, match="finite time"):
        forecast.up_to([a], float("nan"))


def _linear_prediction_check(scene, cal, pred):
    """The band's first-order std against central differences of the history in log space."""
    base = np.log([cal.fitted[n] for n in cal.names])
    for i in range(len(cal.names)):
        h = 1e-4
        hist = []
        for s in (+h, -h):
            lp = base.copy()
            lp[i] += s
            params = cal.params.with_flat({n: float(np.exp(lp[j])) for j, n in enumerate(cal.names)})
            hist.append(np.asarray(jmpm.simulate(params, scene).settlements[:, 0]))
        fd = (hist[0] - hist[1]) / (2 * h)
        np.testing.assert_allclose(pred.sensitivity[:, i], fd, rtol=1e-4, atol=1e-6 * np.max(np.abs(fd)))


@pytest.mark.slow  # three calibrations of an implicit staged run (minutes)
def test_forecasts_after_80_and_160_days_cover_the_end_and_narrow():
    """Calibrated on the record up to 80 and to 160 days only, the predicted end settlement's 95% band
    covers the truth's, and the later band is the narrower; the band's sensitivities are the history's
    derivatives (central differences)."""
    scene = staged_clay()
    truth = jmpm.Params(k=K_TRUE, E=E_TRUE)
    obs = inverse.synthetic(scene, truth, noise=0.01, seed=1)
    end = float(jmpm.simulate(truth, scene).settlements[-1, 0])
    widths = []
    for days in (80, 160):
        cal = inverse.calibrate(scene.replace(t_end=days * DAY), forecast.up_to(obs, days * DAY),
                                jmpm.Params(k=3 * K_TRUE, E=E_TRUE / 3), steps=40, bounds=BOUNDS)
        pred = forecast.predict(scene, cal)
        value, lower, upper = pred.at(scene.t_end)
        assert lower < end < upper, (days, lower, end, upper)
        widths.append(upper - lower)
        if days == 160:
            _linear_prediction_check(scene, cal, pred)
    assert widths[1] < widths[0], widths


def test_predict_refuses_what_it_cannot_predict():
    scene = staged_clay(t_end_days=40.0)
    cal = inverse.Calibration(fitted={"k": K_TRUE, "E": E_TRUE}, params=jmpm.Params(k=K_TRUE, E=E_TRUE),
                              std_errors={"k": 0.0, "E": 0.0}, log_covariance=np.zeros((2, 2)), loss_history=[],
                              param_history=[], n_iter=0, converged=True, names=("k", "E"))
    with pytest.raises(jmpm.ConfigError, match="kind"):
        forecast.predict(scene, cal, "heave")
    with pytest.raises(jmpm.ConfigError, match="index 3"):
        forecast.predict(scene, cal, "pressure", 3)
    with pytest.raises(jmpm.ConfigError, match="level"):
        forecast.predict(scene, cal, level=1.5)
    bad = inverse.Calibration(**{**cal.__dict__, "names": ("k[5]",), "fitted": {"k[5]": 1.0}})
    with pytest.raises(jmpm.ConfigError, match="no parameter k\\[5\\]"):
        forecast.predict(scene, bad)
