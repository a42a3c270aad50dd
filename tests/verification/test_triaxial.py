"""Triaxial compression of one axisymmetric element (`jmpm.analysis.triaxial`): jmpm's Modified
Cam-Clay, driven through drained and undrained tests with mixed control, against the closed forms
of the law (the undrained effective stress path, the critical states, the pore pressure, the drained
volume change) and the law's rate equations integrated by scipy, independently of its return
mapping.  Each run is repeated with half the strain increment (the same program: half the strain
range in as many increments) to show that the step size is far inside the tolerance.
"""

from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest

import jmpm
from jmpm.analysis.triaxial import CamClayTriaxial, isotropic_start, triaxial
from jmpm.laws.cam_clay import CamClayLaw
from jmpm.laws.linear_elastic import LinearElastic

LAM, KAP, M, NU, N0, P0 = 0.2, 0.04, 1.2, 0.3, 0.5, 100.0  # N0 the porosity: v0 = 2
TOL = 0.01  # the 1%
LAW = CamClayLaw()


def _params(OCR):
    return jmpm.Params(**jmpm.CamClay(nu=NU, porosity=N0, lambda_=LAM, kappa=KAP, M=M, OCR=OCR).values())


def _closed(OCR):
    return CamClayTriaxial(lambda_=LAM, kappa=KAP, M=M, nu=NU, v0=1 / (1 - N0), p0=P0, OCR=OCR)


def _run(OCR, eps_end, n, drained):
    pr = _params(OCR)
    state, sigma = isotropic_start(LAW, pr, P0)
    assert float(state["pc"]) == pytest.approx(OCR * P0)
    return triaxial(LAW, pr, state, sigma, np.linspace(0, eps_end, n + 1)[1:], drained=drained)


def _rel(a, b, scale):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / scale)


@pytest.mark.parametrize("OCR", [1.0, 1.5])
def test_undrained_path_pore_pressure_and_critical_state(OCR):
    ref = _closed(OCR)
    p_f, q_f, u_f = ref.undrained_failure()
    run = _run(OCR, 0.3, 1200, drained=False)
    assert np.max(np.abs(run.eps_v)) < 1e-12  # the volume is held
    # inside the yield surface the path is exact: p' = p'_0, q = 3 G_0 eps_a (p' and v, so G, constant)
    G0 = ref.shear_modulus(P0, ref.v0)
    elastic = run.q < ref.undrained_yield() * (1 - 1e-9)
    assert elastic.sum() == np.sum(3 * G0 * run.eps_a < ref.undrained_yield())  # yields where it should (NC: at once)
    assert np.allclose(run.q[elastic], 3 * G0 * run.eps_a[elastic], rtol=1e-12, atol=1e-9)
    assert np.allclose(run.p[elastic], P0, rtol=1e-13)
    # the effective stress path p'(q) and the pore pressure u(q), all along it
    q = np.minimum(run.q, q_f)
    assert _rel(run.p, ref.undrained_p(q), ref.p0) < TOL
    assert _rel(run.u, ref.undrained_pore_pressure(q), u_f) < TOL
    # against the strain too: the law's rate equations integrated by scipy
    p_ode, q_ode, u_ode = ref.undrained(run.eps_a)
    assert _rel(run.q, q_ode, q_f) < TOL and _rel(run.u, u_ode, u_f) < TOL
    # the critical state at the end (the closed form's path is within 1e-5 of it at 30% strain)
    assert q_ode[-1] == pytest.approx(q_f, rel=1e-5)
    assert run.q[-1] / run.p[-1] == pytest.approx(M, rel=TOL)
    assert run.p[-1] == pytest.approx(p_f, rel=TOL)
    assert run.q[-1] == pytest.approx(q_f, rel=TOL)
    assert run.u[-1] == pytest.approx(u_f, rel=TOL)
    # converged in the increment: half of it moves q(eps_a) by far less than the tolerance
    half = _run(OCR, 0.15, 1200, drained=False)
    assert _rel(half.q[::2], run.q[: half.q.size // 2 + 1], q_f) < 0.1 * TOL
    assert _rel(half.u[::2], run.u[: half.q.size // 2 + 1], u_f) < 0.1 * TOL


def test_undrained_heavily_overconsolidated_path_runs_on_the_dry_side():
    ref = _closed(4.0)
    p_f, q_f, u_f = ref.undrained_failure()
    run = _run(4.0, 0.3, 1200, drained=False)
    on = run.p > P0 * (1 + 1e-9)  # past first yield p' rises along the yield surface to the critical state
    assert on.sum() > 100
    assert _rel(run.q[on], ref.undrained_q(run.p[on]), q_f) < TOL
    _, q_ode, u_ode = ref.undrained(run.eps_a)
    assert _rel(run.q, q_ode, q_f) < TOL
    assert _rel(run.u, u_ode, q_f / 3) < TOL  # u_f is near zero (-4.5 kPa): of the total stress change q_f/3
    assert run.q[-1] / run.p[-1] == pytest.approx(M, rel=TOL)
    assert run.p[-1] == pytest.approx(p_f, rel=TOL) and run.q[-1] == pytest.approx(q_f, rel=TOL)
    assert abs(run.u[-1] - u_f) < TOL * q_f / 3


@pytest.mark.parametrize("OCR", [1.0, 1.5])
def test_drained_path_volume_change_and_critical_state(OCR):
    ref = _closed(OCR)
    p_f, q_f, ev_f = ref.drained_failure()
    run = _run(OCR, 0.8, 2000, drained=True)
    assert run.residual < 1e-8  # sigma'_r held [kPa]
    assert np.all(run.u == 0)
    assert _rel(run.p, ref.p0 + run.q / 3, ref.p0) < 1e-9  # the total stress path dp'/dq = 1/3
    # the volume change as the closed form of the deviator, all along the path
    assert _rel(run.eps_v, ref.drained_volumetric_strain(run.q), ev_f) < TOL
    p_ode, q_ode, ev_ode = ref.drained(run.eps_a)
    assert _rel(run.q, q_ode, q_f) < TOL and _rel(run.eps_v, ev_ode, ev_f) < TOL
    # the critical state is approached as eps_a grows: at 80% the rate equations are within 0.3% of it
    assert q_ode[-1] == pytest.approx(q_f, rel=3e-3) and ev_ode[-1] == pytest.approx(ev_f, rel=3e-3)
    assert run.p[-1] == pytest.approx(p_f, rel=TOL)
    assert run.q[-1] == pytest.approx(q_f, rel=TOL)
    assert run.eps_v[-1] == pytest.approx(ev_f, rel=TOL)
    assert float(run.state["v"]) == pytest.approx(ref.v0 * np.exp(-run.eps_v[-1]), rel=1e-12)  # the law's own volume
    half = _run(OCR, 0.4, 2000, drained=True)
    assert _rel(half.q[::2], run.q[: half.q.size // 2 + 1], q_f) < 0.1 * TOL
    assert _rel(half.eps_v[::2], run.eps_v[: half.q.size // 2 + 1], ev_f) < 0.1 * TOL


def test_closed_forms_agree_with_the_textbook_and_their_own_rate_equations():
    nc = _closed(1.0)
    # Wood (1990): the normally consolidated undrained path p'/p'_0 = (M^2 / (M^2 + eta^2))^((lambda-kappa)/lambda)
    p = np.linspace(nc.undrained_failure()[0] * 1.0001, P0, 7)
    eta = nc.undrained_q(p) / p
    assert np.allclose(p / P0, (M**2 / (M**2 + eta**2)) ** ((LAM - KAP) / LAM), rtol=1e-12)
    oc = _closed(1.5)
    # the undrained rate equations stay on the closed-form path and end at the closed-form critical state
    p_ode, q_ode, _ = oc.undrained(np.linspace(0.001, 0.5, 50))
    late = q_ode > oc.undrained_yield()
    assert np.allclose(q_ode[late], oc.undrained_q(p_ode[late]), rtol=1e-7)
    assert (p_ode[-1], q_ode[-1]) == pytest.approx(oc.undrained_failure()[:2], rel=1e-7)
    # drained: the rate equations (q(eps_a)) reach the closed-form critical state at large strain
    _, q_d, ev_d = oc.drained([0.1, 3.0])
    assert (q_d[-1], ev_d[-1]) == pytest.approx(oc.drained_failure()[1:], rel=1e-6)
    # the elastic start of the undrained test: eps_a = q / (3 G0)
    G0 = 1.5 * (1 - 2 * NU) / (1 + NU) * 2.0 * P0 / KAP
    assert oc.undrained([1e-4])[1][0] == pytest.approx(3 * G0 * 1e-4, rel=1e-12)


def test_the_driver_runs_any_law_linear_elasticity():
    E = 2.0e4
    pr = jmpm.Params(E=E, nu=NU)
    state, sigma = {}, jnp.array([-P0, -P0, 0.0, -P0])
    eps = np.linspace(0, 1e-3, 11)[1:]
    drained = triaxial(LinearElastic(), pr, state, sigma, eps, drained=True)
    assert drained.q[-1] == pytest.approx(E * 1e-3, rel=1e-10)  # q = E eps_a at constant sigma_r
    assert drained.eps_r[-1] == pytest.approx(-NU * 1e-3, rel=1e-10)
    undrained = triaxial(LinearElastic(), pr, state, sigma, eps, drained=False)
    G = E / (2 * (1 + NU))
    assert undrained.q[-1] == pytest.approx(3 * G * 1e-3, rel=1e-10)
    assert undrained.u[-1] == pytest.approx(undrained.q[-1] / 3, rel=1e-10)  # p' stays: u = q/3
    # parameters that are not a pytree (a namespace) are constants of the program: the same answer
    plain = triaxial(LinearElastic(), SimpleNamespace(E=E, nu=NU), state, sigma, eps, drained=True)
    assert np.allclose(plain.sigma, drained.sigma, rtol=1e-14, atol=1e-12)


def test_bad_input_is_refused():
    pr = jmpm.Params(E=1e4, nu=0.3)
    sigma = jnp.array([-P0, -P0, 0.0, -P0])
    with pytest.raises(ValueError, match="increasing from 0"):
        triaxial(LinearElastic(), pr, {}, sigma, np.array([0.01, 0.005]))

    class PlaneOnly:
        def update(self, params, state, sigma, grad_du, dt):
            return state, sigma

    with pytest.raises(ValueError, match="axisymmetric"):
        triaxial(PlaneOnly(), pr, {}, sigma, np.array([0.01]))
    with pytest.raises(ValueError, match="kappa < lambda_"):
        CamClayTriaxial(lambda_=0.03, kappa=0.04, M=M, nu=NU, v0=2.0, p0=P0)
    with pytest.raises(ValueError, match="no critical state"):
        CamClayTriaxial(lambda_=LAM, kappa=KAP, M=3.2, nu=NU, v0=2.0, p0=P0).drained_failure()
    with pytest.raises(ValueError, match="q must lie"):
        _closed(1.0).undrained_p([-1.0])
    with pytest.raises(ValueError, match="not single-valued"):
        _closed(4.0).undrained_p([10.0])
