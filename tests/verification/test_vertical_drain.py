"""Radial consolidation to a vertical drain with a smear zone: Hansbo's equal-strain solution
(`jmpm.analytic.HansboSmear`) checked on its own (Barron's where there is no smear, the mean of its
pressure profile by quadrature, the profile against the flow equation it solves), then the MPM's unit
cell with a remoulded annulus of lower k (a second body, its boundary on a cell face) against it."""

import functools

import numpy as np
import pytest
from test_axisymmetric import EqualStrainCell

import jmpm
from jmpm.analysis.analytic import BarronEqualStrain, HansboSmear

R_W = 0.1  # m: the drain's radius in the MPM cells


def _hansbo(n, s, ratio, k=1e-7, M=1346.0):
    return HansboSmear(R_W, s * R_W, n * R_W, k, k / ratio, M)


# -- the closed form on its own ---------------------------------------------------------------------


@pytest.mark.parametrize("n", [3.0, 5.0, 20.0])
def test_without_smear_it_is_barrons(n):
    """s = 1 (no annulus) or k_s = k (the annulus undisturbed) is Barron's cell; a cell smeared out to
    r_e is Barron's with k_s (mu scaled by k / k_s)."""
    barron = BarronEqualStrain(R_W, n * R_W, 1e-7, 1346.0)
    t = barron.time_for(np.array([0.1, 0.5, 0.9]))
    for h in (_hansbo(n, 1.0, 3.0), _hansbo(n, 2.5, 1.0)):
        assert abs(h.mu / barron.mu - 1) < 1e-12
        np.testing.assert_allclose(h.degree_of_consolidation(t), [0.1, 0.5, 0.9], rtol=1e-12)
        r = np.linspace(R_W, n * R_W, 7)
        np.testing.assert_allclose(h.pressure(r, t, 10.0), barron.pressure(r, t, 10.0), rtol=1e-6, atol=1e-12)
    assert abs(_hansbo(n, n, 2.0).mu / barron.mu - 2.0) < 1e-12


def test_the_mean_of_its_pressure_profile_is_its_degree_of_consolidation():
    """The r-weighted mean of u(r) over the annulus (adaptive quadrature, the break at r_s) is
    (1 - U_h) q: the closed-form mu is the integral of the profile."""
    from scipy.integrate import quad  # only this check integrates

    for n, s, ratio in ((5.0, 2.0, 3.0), (10.0, 2.0, 2.0), (24.0, 3.0, 3.0)):
        th = _hansbo(n, s, ratio)
        t = th.time_for(0.3)
        mean = sum(quad(lambda r, th=th, t=t: th.pressure(r, t, 10.0)[0, 0] * r, a, b, epsabs=0, epsrel=1e-12)[0]
                   for a, b in ((th.r_w, th.r_s), (th.r_s, th.r_e))) / ((th.r_e**2 - th.r_w**2) / 2)
        assert abs(mean / (0.7 * 10.0) - 1) < 1e-9


def test_its_profile_solves_the_radial_flow_equation():
    """u(r, t) against the equal-strain flow equation by central differences: (k(r) / gamma_w) (1/r)
    d/dr (r du/dr) = d eps/dt = -(1 / M) d u_bar / dt inside each zone, the flux k du/dr continuous at
    r_s, u = 0 at the drain and du/dr = 0 at r_e."""
    th = _hansbo(5.0, 2.0, 3.0)
    t, dt, dr = th.time_for(0.4), th.time_for(0.4) * 1e-5, 1e-5

    def u(r, tt=t):
        return th.pressure(np.atleast_1d(r), tt, 10.0)[0]

    eps_rate = -(10.0 * (th.degree_of_consolidation(t - dt) - th.degree_of_consolidation(t + dt))) / (2 * dt) / th.M
    for r, k in ((0.13, th.k_s), (0.17, th.k_s), (0.25, th.k), (0.45, th.k)):
        lap = ((r + dr / 2) * (u(r + dr) - u(r)) - (r - dr / 2) * (u(r) - u(r - dr))) / (r * dr**2)
        assert abs(k / th.gamma_w * lap / eps_rate + 1) < 1e-5
    flux = [k * (u(th.r_s + sgn * 2 * dr) - u(th.r_s + sgn * dr)) / dr * sgn for sgn, k in ((-1, th.k_s), (1, th.k))]
    assert abs(flux[0] / flux[1] - 1) < 1e-3
    assert u(th.r_w)[0] == 0.0
    assert abs(u(th.r_e)[0] - u(th.r_e - dr)[0]) < 1e-8 * u(th.r_e)[0]


def test_hansbos_simplified_factor_is_the_limit_of_large_spacings():
    """mu -> ln(n / s) + (k / k_s) ln(s) - 3/4 as n grows (the difference O(s^2 / n^2))."""
    gaps = [abs(_hansbo(n, 2.5, 3.0).mu - _hansbo(n, 2.5, 3.0).mu_hansbo) for n in (20.0, 200.0, 2000.0)]
    assert gaps[0] > 1e-3 and gaps[1] < gaps[0] / 50 and gaps[2] < gaps[1] / 50


def test_bad_cells_are_refused():
    with pytest.raises(ValueError, match="r_w <= r_s <= r_e"):
        HansboSmear(0.1, 0.05, 1.0, 1e-7, 1e-8, 1000.0)
    with pytest.raises(ValueError, match="r_w <= r_s <= r_e"):
        HansboSmear(0.1, 1.2, 1.0, 1e-7, 1e-8, 1000.0)
    with pytest.raises(ValueError, match="k_s, M and gamma_w > 0"):
        HansboSmear(0.1, 0.2, 1.0, 1e-7, 0.0, 1000.0)


# -- the MPM's unit cell ----------------------------------------------------------------------------


def smear_cell(r_e, h, s=2.0, ratio=3.0, k=1e-7, n_out=40, per=4, q=10.0, t_end=None):
    """Barron's unit cell (`test_axisymmetric._unit_cell`: one row of cells of h [m] around a drain of
    radius 0.1 m out to r_e [m], drained at the drain, a load q [kPa] at t = 0 on a rigid smooth top, no
    radial motion, implicit steps of 1/per of an output interval, to U_h = 0.95 or t_end [s]) whose soil
    out to r_s = s r_w is a second body of permeability k / ratio (ratio = 1: one body, no smear; r_s
    must be on a cell face).  Returns (scene, HansboSmear theory, final settlement [m])."""
    r_s = s * R_W
    assert abs((r_s - R_W) / h - round((r_s - R_W) / h)) < 1e-9, "the smear zone's edge must be a cell face"
    mat = jmpm.Material(E=1000.0, nu=0.3, k=k, Kf=1e9)
    th = HansboSmear(R_W, r_s, r_e, k, k / ratio, mat.constrained_modulus, mat.rho_w * 9.81)
    bodies = (jmpm.Rectangle(R_W, 0.0, r_e, h),) if ratio == 1 else (
        jmpm.Rectangle(R_W, 0.0, r_s, h, material=jmpm.Material(E=1000.0, nu=0.3, k=k / ratio, Kf=1e9)),
        jmpm.Rectangle(r_s, 0.0, r_e, h))
    dt_out = (t_end or th.time_for(0.95)) / n_out
    scene = jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round((r_e - R_W) / h), 1), origin=(R_W, 0.0)),
                       bodies=bodies, material=mat,
                       walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                       drainage=jmpm.Drainage(left=True, right=False, bottom=False, top=False),
                       loads=(jmpm.SurfaceLoad(R_W, r_e, jmpm.Step(q)),),
                       gauges=(jmpm.SettlementGauge(R_W, r_e, name="top"),), boundary=(EqualStrainCell(),),
                       geometry="axisymmetric", integrator="implicit", dt=dt_out / per, t_end=dt_out * n_out,
                       output_interval=dt_out)
    return scene, th, q * h / mat.constrained_modulus


@functools.lru_cache(maxsize=8)
def degree_of_consolidation(r_e, h, s=2.0, ratio=3.0):
    """(times [s], the MPM's U = settlement / final settlement, the theory) of `smear_cell`."""
    scene, th, s_final = smear_cell(r_e, h, s, ratio)
    r = jmpm.simulate(jmpm.Params(), scene)
    return np.asarray(r.times), np.asarray(r.settlement) / s_final, th


def t50(t, U):
    """The time [s] at which U = 0.5, interpolated in ln(1 - U) (exact for an exponential decay)."""
    return float(np.interp(np.log(0.5), np.log(1 - U)[::-1], t[::-1]))


@pytest.mark.parametrize("r_e", [0.5, 1.0], ids=["n5", "n10"])
def test_radial_consolidation_with_smear_is_hansbos(r_e):
    """Smear out to 2 r_w, k_s = k / 3, 0.025 m cells (four across the annulus): the average degree of
    consolidation within 2% of Hansbo's U_h wherever U_h is 10-90% (and within 0.01 of it), at spacing
    ratios n = 5 and 10."""
    t, U, th = degree_of_consolidation(r_e, 0.025)
    U_h = th.degree_of_consolidation(t)
    sel = (U_h >= 0.1) & (U_h <= 0.9)
    assert sel.sum() >= 20
    assert np.max(np.abs(U[sel] / U_h[sel] - 1)) < 0.02, (U[sel], U_h[sel])
    assert np.max(np.abs(U[sel] - U_h[sel])) < 0.01


def test_smear_slows_consolidation_as_the_closed_form_says():
    """At n = 5 the smear zone (2 r_w, k / 3) more than doubles t50 (mu 2.14 against Barron's 0.94):
    the MPM's ratio of t50 with and without it within 0.5% of the closed forms' mu_smear / mu_Barron."""
    t_s, U_s, th_s = degree_of_consolidation(0.5, 0.025)
    t_b, U_b, _ = degree_of_consolidation(0.5, 0.025, ratio=1.0)
    expected = th_s.mu / BarronEqualStrain(R_W, 0.5, th_s.k, th_s.M, th_s.gamma_w).mu
    assert expected > 2.0
    assert abs(t50(t_s, U_s) / t50(t_b, U_b) / expected - 1) < 0.005
