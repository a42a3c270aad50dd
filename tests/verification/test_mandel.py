"""Mandel's problem against its closed-form solution (`jmpm.analysis.analytic.Mandel`).

A plane-strain saturated specimen 2a = 2 m wide and b = 1 m high, modelled as its right half: the
centre line x = 0 a roller (symmetry, impermeable), the bottom a roller, the side x = a free and
drained (the empty cells beyond it), the top a smooth rigid impermeable plate (a force-controlled
`jmpm.RigidFooting` over the whole top, the grid's top wall impermeable) under a force ramped over
1% of the consolidation time a^2 / c and held.  The centre pressure is read by a sensor at
(0, b / 2); the series is independent of the solver.
"""

import numpy as np
import pytest
import scipy.linalg

import jmpm
from jmpm.analysis.analytic import Mandel

A, HEIGHT, Q = 1.0, 1.0, 10.0  # half-width, height [m], mean plate stress [kPa] (0.1% strain)
MATERIAL = dict(E=1.0e4, nu=0.2, k=1.0e-4, rho=2.0)
T_END = 9.0  # about the consolidation time a^2 / c (8.85 s)
RAMP = T_END / 100


def reference(n_terms=400):
    m = jmpm.Material(**MATERIAL)
    return Mandel(a=A, E=m.E, nu=m.nu, k=m.k, gamma_w=m.rho_w * 9.81, porosity=m.porosity, Kf=m.Kf,
                  force=jmpm.Ramp(Q * A, RAMP), n_terms=n_terms)


def specimen(cells, integrator="implicit", dt="auto", frames=40, empty=2):
    """The quarter specimen at `cells` per half-width, `empty` columns of empty cells beyond its side."""
    h = A / cells
    return jmpm.Scene(
        grid=jmpm.Grid(cell_size=h, shape=(cells + empty, round(HEIGHT / h))), bodies=(jmpm.Rectangle(0, 0, A, HEIGHT),),
        material=jmpm.Material(**MATERIAL), walls=jmpm.Walls(left="roller", right="free", bottom="roller", top="free"),
        drainage=jmpm.Drainage(left=False, right=False, bottom=False, top=False),
        footings=(jmpm.RigidFooting(0.0, A, force=jmpm.Ramp(Q * A, RAMP)),), sensors=((0.0, HEIGHT / 2),),
        integrator=integrator, dt=dt, t_end=T_END, output_interval=T_END / frames, name="mandel")


def test_mandel_series_meets_the_undrained_and_drained_limits():
    """Just after a jump the pressure is uniform, p0 = F B (1 + nu_u) / (3 a), and the plate settles
    as the undrained plane-strain body, F (1 - nu_u) b / (2 G a); at late time as the drained one,
    F (1 - nu) b / (2 G a), with no pressure left; in between the centre pressure rises above p0."""
    ref = Mandel(a=A, E=1.0e4, nu=0.2, k=1.0e-4, force=Q * A, Kf=2.2e6, n_terms=3000)
    G = ref.G
    K = 1.0e4 / (3 * (1 - 2 * 0.2))
    K_u = K + 2.2e6 / 0.4
    assert ref.B == pytest.approx((2.2e6 / 0.4) / K_u, rel=1e-12)
    assert ref.nu_u == pytest.approx((3 * K_u - 2 * G) / (2 * (3 * K_u + G)), rel=1e-12)
    t_c = A**2 / ref.c
    x = np.linspace(0.0, 0.9 * A, 7)
    p0 = ref.initial_pressure()
    np.testing.assert_allclose(ref.pressure(x, 1e-7 * t_c)[0], p0, rtol=2e-3)
    assert ref.settlement(0.0, HEIGHT)[0] == pytest.approx(Q * (1 - ref.nu_u) * HEIGHT / (2 * G), rel=1e-3)
    assert ref.settlement(20 * t_c, HEIGHT)[0] == pytest.approx(Q * (1 - 0.2) * HEIGHT / (2 * G), rel=1e-9)
    assert np.max(np.abs(ref.pressure(x, 20 * t_c))) < 1e-9 * p0
    assert ref.pressure(A, 0.05 * t_c)[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert ref.pressure(0.0, 0.07 * t_c)[0, 0] > 1.1 * p0  # the Mandel-Cryer effect (nu = 0.2)
    # with incompressible water: B = 1, nu_u = 1/2 and c = k M / gamma_w
    stiff = Mandel(a=A, E=1.0e4, nu=0.2, k=1.0e-4, force=Q * A)
    assert stiff.c == pytest.approx(1.0e-4 / 9.81 * jmpm.laws.kinematics.constrained_modulus(1.0e4, 0.2), rel=1e-12)
    # the ramp by superposition: a short ramp's response approaches the jump's
    ramp = Mandel(a=A, E=1.0e4, nu=0.2, k=1.0e-4, force=jmpm.Ramp(Q * A, 1e-6 * t_c), Kf=2.2e6)
    assert ramp.pressure(0.0, 0.1 * t_c)[0, 0] == pytest.approx(ref.pressure(0.0, 0.1 * t_c)[0, 0], rel=1e-4)


def _mandel_by_finite_differences(ref, times, n_cells, n_steps):
    """Mandel's problem solved on its own, without the series: the plate keeps e = eps_yy uniform and
    the free sides sigma_xx = 0, so that eps_xx = (p - lambda e) / M (M = lambda + 2 G) and the total
    sigma_yy = -2 G / M p + 4 G (lambda + G) / M e; cells of width a / n_cells for p (zero slope at
    x = 0, p = 0 at x = a), the plate's force balance a * mean(sigma_yy) = -F(t) and the continuity
    d/dt (eps_xx + e + n p / Kf) = k / gamma_w p'' in BDF2 (backward Euler first).  Returns (the
    centre pressure [kPa], the plate settlement at height HEIGHT [m]) at `times` (multiples of the
    step)."""
    G, nu, N = ref.G, ref.nu, n_cells
    lam = 2 * G * nu / (1 - 2 * nu)
    M, dx, dt = lam + 2 * G, ref.a / n_cells, times[-1] / n_steps
    lap = (np.diag(np.full(N - 1, 1.0), 1) + np.diag(np.full(N - 1, 1.0), -1) - 2 * np.eye(N))
    lap[0, 0], lap[-1, -1] = -1.0, -3.0  # no flux at x = 0; p = 0 on the face x = a, dx / 2 beyond the last centre
    Z = np.hstack([np.eye(N) * (1 / M + ref.porosity / ref.Kf), np.full((N, 1), 2 * G / M)])  # fluid content
    force_row = np.append(np.full(N, -2 * G / M * dx), 4 * G * (lam + G) / M * ref.a)
    k_dt = ref.k / ref.gamma_w * dt / dx**2

    def factor(w):
        return scipy.linalg.lu_factor(np.vstack([w * Z - k_dt * np.hstack([lap, np.zeros((N, 1))]), force_row]))

    lu = (factor(1.0), factor(1.5))
    x, z, z_prev, out = np.zeros(N + 1), np.zeros(N), np.zeros(N), {0: (0.0, 0.0)}
    for n in range(1, n_steps + 1):
        rhs = z if n == 1 else 2 * z - 0.5 * z_prev
        x = scipy.linalg.lu_solve(lu[n > 1], np.append(rhs, -ref.F(n * dt)))
        z_prev, z = z, Z @ x
        out[n] = ((9 * x[0] - x[1]) / 8, -x[N] * HEIGHT)  # the even quadratic through the first two cells at x = 0
    return np.array([out[round(t / dt)] for t in times]).T


def test_mandel_series_matches_a_finite_difference_solution():
    """The series (400 terms) against the same equations solved by finite differences in x (100 cells,
    3600 steps: second order in both, 3e-5 p0 from the series, 7e-6 at twice as fine), over the ramp
    and the consolidation: the Mandel-Cryer rise, the settlement, the ramp's superposition."""
    ref = reference()
    t = np.linspace(0.0, T_END, 41)
    p_fd, s_fd = _mandel_by_finite_differences(ref, t, 100, 3600)
    p0 = ref.initial_pressure()
    np.testing.assert_allclose(p_fd, ref.pressure(0.0, t)[:, 0], rtol=0, atol=1e-4 * p0)
    np.testing.assert_allclose(s_fd, ref.settlement(t, HEIGHT), rtol=0, atol=1e-4 * ref.settlement(T_END, HEIGHT)[0])
    assert np.max(p_fd) > 1.1 * p0  # (the rise is in both)


def _errors(r, ref):
    """(the centre pressure's largest error after the ramp over p0, its largest value over p0, the
    plate force's largest relative error after the ramp, the plate settlement's error at the end
    (relative), the centre pressure's last value over p0)."""
    t = np.asarray(r.times)
    after = t - (t[1] - t[0]) >= RAMP  # frames whose whole interval (the force is its mean) follows the ramp
    p = np.asarray(r.pore_pressure[:, 0])
    p0 = ref.initial_pressure()
    p_err = np.max(np.abs(p - ref.pressure(0.0, t)[:, 0])[after]) / p0
    F_err = np.max(np.abs(np.asarray(r.footing_force[after, 0]) / (Q * A) - 1))
    s = np.asarray(r.footing_settlement[:, 0])
    return p_err, np.max(p) / p0, F_err, s[-1] / ref.settlement(t[-1], HEIGHT)[0] - 1, p[-1] / p0


def _check_mandel(r, ref):
    assert int(r.final.status) == 0
    p_err, rise, F_err, s_err, p_end = _errors(r, ref)
    assert p_err < 0.01, p_err  # the centre pressure within 1% of p0 at every frame after the ramp
    assert rise > 1.07, rise  # it rises above p0 (the series: 1.107 p0 at t = 0.07 a^2 / c) ...
    assert p_end < 0.4, p_end  # ... before it falls (0.26 p0 at the end)
    assert F_err < 0.01, F_err  # the plate force on its target
    assert abs(s_err) < 0.01, s_err


def test_implicit_mandel_at_8_cells_per_half_width():
    """8 cells per half-width, 800 uniform steps: the centre pressure within 1% of p0 at every frame
    after the ramp (its worst error, at the Mandel-Cryer peak, falls with dt towards the cells' own,
    `benchmarks/mandel.py`), the rise, the plate force on its target."""
    _check_mandel(jmpm.simulate(jmpm.Params(), specimen(8, dt=T_END / 800)), reference())


@pytest.mark.slow  # CI time: tests/unit/test_pressure.py checks the open wall's transmissibilities
def test_a_free_side_one_empty_column_from_the_grid_wall_drains():
    """The side's points bulge into the last column of cells, whose outer face is the grid's free
    wall: that face is the specimen's free surface, drained as a face to an empty cell is (taken as
    the impermeable wall, it sealed the side and the specimen stayed undrained)."""
    ref = reference()
    p0 = ref.initial_pressure()
    runs = [jmpm.simulate(jmpm.Params(), specimen(4, dt=T_END / 100, frames=10, empty=n)) for n in (1, 2)]
    p1, p2 = (np.asarray(r.pore_pressure)[:, 0] for r in runs)
    assert np.max(np.abs(p1 - p2)) < 0.01 * p0, (p1 / p0, p2 / p0)
    assert p1[-1] < 0.4 * p0


def _dt_study(cells, steps, frames):
    """The centre pressure's worst error, the settlement's error and the late centre pressure over p0
    as dt is divided by 2, 4 and 8 (`_errors`)."""
    ref = reference()
    p_err, s_err, p_end = [], [], []
    for n in steps:
        r = jmpm.simulate(jmpm.Params(), specimen(cells, dt=T_END / n, frames=frames))
        assert int(r.final.status) == 0
        e = _errors(r, ref)
        p_err.append(e[0])
        s_err.append(e[3])
        p_end.append(e[4])
    return p_err, s_err, p_end


def _check_converging(p_err, s_err, p_end):
    """The centre pressure's worst error against the series does not grow as dt falls; the plate
    settlement and the late centre pressure converge, their changes from run to run shrinking at least
    twofold per halving of dt.  (Their errors tend to the cells' own, which the dt error approaches from
    the other side on this specimen: against the series alone they grow towards it by a few hundredths
    of a percent.)"""
    assert all(b <= a for a, b in zip(p_err, p_err[1:])), p_err
    for q in (s_err, p_end):
        changes = np.abs(np.diff(q))
        assert np.all(changes[1:] <= changes[:-1] / 2), q


@pytest.mark.slow  # CI time (four step programs): the implicit step's dt convergence stays in test_implicit.py (BDF2's order)
def test_implicit_mandel_converges_as_dt_falls():
    """4 cells per half-width, 100, 200, 400 and 800 uniform steps (BDF2, with the pressure-jump
    stabilisation a fictitious storage on the solved pressure's change, whose terms telescope over the
    steps; on the particles' re-averaged pressure the settlement's changes grew as dt fell)."""
    _check_converging(*_dt_study(4, (100, 200, 400, 800), 25))


@pytest.mark.slow
def test_implicit_mandel_at_8_cells_per_half_width_converges_as_dt_falls():
    """The same at 8 cells per half-width, 200, 400, 800 and 1600 uniform steps."""
    _check_converging(*_dt_study(8, (200, 400, 800, 1600), 40))


def test_explicit_mandel_at_8_cells_per_half_width():
    """The explicit mode at dt = "auto" on the same specimen, with local damping 0.2: the explicit
    scheme solves the dynamic problem, and the ramp (about one period of the specimen's undrained
    vertical vibration) sets it ringing around the quasi-static answer the series gives; the damping,
    which sees the mixture's force (the water carries the load), brings it to rest within a few periods
    and leaves the consolidation itself as it is (undamped, the specimen rings for many periods)."""
    _check_mandel(jmpm.simulate(jmpm.Params(), specimen(8, integrator=jmpm.Explicit(damping=0.2))), reference())
