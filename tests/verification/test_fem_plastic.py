"""The elasto-plastic FEM reference (`jmpm.fem.plastic`, `.footing`, `.slope`) against theory.

* The return mapping is the closest point of the Mohr-Coulomb surface in the elastic energy norm
  (checked against a general constrained minimiser) and its tangent is the derivative of the map
  (central finite differences).
* A rigid strip footing on weightless Tresca soil collapses at Prandtl's (2 + pi) s_u, smooth
  and rough; on weightless c-phi soil (phi = 20 deg, associated) at c N_c with
  N_c = (N_q - 1) cot(phi), N_q = e^{pi tan phi} tan^2(45 + phi / 2).  CI: the coarsest graded
  mesh (refinement 1, 4 elements under the footing) within 3%, the bound for a mesh that coarse
  (benchmarks/fem_plastic.py prints the table: the error falls with refinement); slow:
  refinement 2 within 1%.
* Axisymmetry: the internal forces are the derivative of the elastic energy and the tangent that
  of the internal forces (central differences, hoop strain and B-bar's r-weighted mean in both);
  Lame's thick cylinder within 1e-4, and missed without the hoop strain; a smooth and a rough
  rigid circular footing on weightless Tresca soil within 1% of Eason and Shield's 5.69 and 6.05
  on the coarse mesh (slow: 0.5% at refinement 2); `jmpm fem` on an axisymmetric footing scene.
* The slope of tests/verification/test_slope.py: the factor of safety by strength reduction within
  2% of Bishop's simplified method (computed there, independently) on 1 m elements (CI) and 0.5 m
  (slow).
"""

import math
import os

import numpy as np
import pytest

pytest.importorskip("skfem")

from scipy.optimize import minimize  # noqa: E402
from test_slope import CREST, RHO, TOE, X_END, Y_CREST, Y_TOE, C, G, critical_circle  # noqa: E402
from test_slope import PHI as PHI_SLOPE  # noqa: E402

import jmpm  # noqa: E402
from jmpm import fem  # noqa: E402
from jmpm.fem import footing, plastic, slope  # noqa: E402

S_U = 10.0
PRANDTL = 2.0 + math.pi
PHI = 20.0
N_Q = math.exp(math.pi * math.tan(math.radians(PHI))) * math.tan(math.radians(45.0 + PHI / 2.0)) ** 2
N_C = (N_Q - 1.0) / math.tan(math.radians(PHI))
TRESCA = plastic.MohrCoulombSoil(E=3000.0 * S_U, nu=0.49, cohesion=S_U)
C_PHI = plastic.MohrCoulombSoil(E=3000.0 * S_U, nu=0.3, cohesion=S_U, friction_angle=PHI)


def _planes(stress, soil):
    """The Mohr-Coulomb function of each of the six planes (n, 6) [kPa] of Voigt stresses (n, 4):
    (s_i - s_j) + (s_i + s_j) sin(phi) - 2 c cos(phi) over the ordered pairs of principal values."""
    sxx, syy, szz, sxy = np.asarray(stress).T
    m, r = 0.5 * (sxx + syy), np.hypot(0.5 * (sxx - syy), sxy)
    pr = np.stack([m + r, m - r, szz], 1)
    sf, cf = math.sin(math.radians(soil.friction_angle)), math.cos(math.radians(soil.friction_angle))
    return np.stack([pr[:, i] - pr[:, j] + (pr[:, i] + pr[:, j]) * sf - 2.0 * soil.cohesion * cf
                     for i in range(3) for j in range(3) if i != j], 1)


def _yield(stress, soil):
    """The largest Mohr-Coulomb function (n,) [kPa]."""
    return _planes(stress, soil).max(1)


@pytest.mark.parametrize("phi", [0.0, 20.0])
def test_return_mapping_is_the_closest_point_of_the_yield_surface(phi):
    soil = plastic.MohrCoulombSoil(E=3e4, nu=0.3, cohesion=10.0, friction_angle=phi)
    eps = np.random.default_rng(1).normal(size=(40, 4)) * 1e-3
    stress, _, region = plastic.return_mapping(eps, soil)
    assert np.all(_yield(stress, soil) <= 1e-9 * soil.cohesion)
    assert set(region) >= ({0, 1, 2, 3} if phi == 0 else {0, 1, 2, 3, 4}), np.bincount(region)
    D = plastic.elastic_matrix(soil)
    Dinv = np.linalg.inv(D)
    for e, s in zip(eps, stress):
        trial = D @ e

        def energy(x, trial=trial):
            return 0.5 * (x - trial) @ Dinv @ (x - trial)

        best = min((minimize(energy, x0, method="SLSQP", options=dict(ftol=1e-14, maxiter=500),
                             constraints=[dict(type="ineq", fun=lambda x: -_planes(x[None], soil)[0])])
                    for x0 in (s, np.zeros(4))), key=lambda r: r.fun)
        assert energy(s) <= best.fun * (1 + 1e-6) + 1e-12, (e, s, best.x)  # no point of the surface is nearer


def test_consistent_tangent_is_the_derivative_of_the_return():
    rng = np.random.default_rng(0)
    for phi in (0.0, 20.0):
        soil = plastic.MohrCoulombSoil(E=3e4, nu=0.3, cohesion=10.0, friction_angle=phi)
        eps = rng.normal(size=(300, 4)) * 1e-3
        _, D, region = plastic.return_mapping(eps, soil)
        h = 1e-9
        fd = np.stack([(plastic.return_mapping(eps + h * np.eye(4)[j], soil)[0]
                        - plastic.return_mapping(eps - h * np.eye(4)[j], soil)[0]) / (2 * h) for j in range(4)], -1)
        assert np.abs(fd - D).max() < 1e-6 * soil.E, np.bincount(region)


@pytest.mark.parametrize("rough", [False, True], ids=["smooth", "rough"])
def test_tresca_footing_collapses_within_3_percent_of_prandtl_on_the_coarse_mesh(rough):
    r = footing.strip_footing(TRESCA, rough=rough, refinement=1)
    assert r.plateau
    assert r.collapse_pressure / (PRANDTL * S_U) == pytest.approx(1.0, abs=0.03)
    assert np.all(np.diff(r.pressure) >= -1e-9 * r.collapse_pressure)  # a rising curve up to the plateau


def test_c_phi_footing_collapses_within_3_percent_of_c_nc_on_the_coarse_mesh():
    r = footing.strip_footing(C_PHI, refinement=1)
    assert r.plateau
    assert r.collapse_pressure / (N_C * S_U) == pytest.approx(1.0, abs=0.03)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["smooth", "rough", "c-phi"])
def test_footing_collapse_within_1_percent_on_the_refined_mesh(case):
    soil, rough, exact = {"smooth": (TRESCA, False, PRANDTL), "rough": (TRESCA, True, PRANDTL),
                          "c-phi": (C_PHI, False, N_C)}[case]
    r = footing.strip_footing(soil, rough=rough, refinement=2)
    assert r.plateau
    assert r.collapse_pressure / (exact * S_U) == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("cell", [1.0, pytest.param(0.5, marks=pytest.mark.slow)])
def test_slope_factor_of_safety_within_2_percent_of_bishop(cell):
    """Associated flow (the strength reduction keeps psi = phi / F), on 1 m and 0.5 m elements."""
    F_b, _ = critical_circle(C, PHI_SLOPE, RHO * G)
    soil = plastic.MohrCoulombSoil(E=2e4, nu=0.3, cohesion=C, friction_angle=PHI_SLOPE, unit_weight=RHO * G)
    ground = ((0.0, Y_CREST), (CREST, Y_CREST), (TOE, Y_TOE), (X_END, Y_TOE))
    r = slope.slope_factor_of_safety(soil, ground, cell=cell)
    assert r.factor_failed - r.factor_of_safety < 0.005 * F_b
    assert r.factor_of_safety == pytest.approx(F_b, rel=0.02)


# -- axisymmetry ---------------------------------------------------------------------------------

EASON_SHIELD = {False: 5.69, True: 6.05}  # N_c of a smooth and a rough circular footing (Eason & Shield 1960)


def _axi_model(bbar=True):
    """A small axisymmetric P2 model reaching the axis (r = 0 .. 1.2 m, y = -1 .. 0 m)."""
    mesh = footing.tensor_mesh(np.array([0.0, 0.3, 0.7, 1.2]), np.array([-1.0, -0.4, 0.0]))
    return plastic.Model(mesh, bbar, axisymmetric=True)


@pytest.mark.parametrize("bbar", [True, False], ids=["bbar", "plain"])
def test_axisymmetric_internal_force_is_the_derivative_of_the_elastic_energy(bbar):
    """f_int(u) = dW/du for W = sum over Gauss points of eps:D:eps / 2 r dA, the strain with the
    hoop term and B-bar's r-weighted volumetric mean: central differences of W along random
    directions."""
    model = _axi_model(bbar)
    soil = plastic.MohrCoulombSoil(E=3e4, nu=0.3, cohesion=math.inf)
    D = plastic.elastic_matrix(soil)
    rng = np.random.default_rng(3)
    u = rng.normal(size=model.ndof) * 1e-3

    def energy(v):
        eps = model.strain(v)
        return 0.5 * np.einsum("eqk,kl,eql,eq->", eps, D, eps, model.dx)

    f = model.internal(model.strain(u) @ D.T)
    for _ in range(5):
        d = rng.normal(size=model.ndof)
        h = 1e-4
        fd = (energy(u + h * d) - energy(u - h * d)) / (2 * h)
        assert fd == pytest.approx(f @ d, rel=1e-9)


@pytest.mark.parametrize("bbar", [True, False], ids=["bbar", "plain"])
def test_axisymmetric_tangent_is_the_derivative_of_the_internal_force(bbar):
    """The assembled consistent tangent against central differences of the internal force, with
    Tresca points on the main plane and on both edges; symmetric (associated flow)."""
    model = _axi_model(bbar)
    soil = plastic.MohrCoulombSoil(E=3e4, nu=0.3, cohesion=10.0)
    rng = np.random.default_rng(4)
    u = rng.normal(size=model.ndof) * 2e-3
    eps_p = np.zeros(model.dx.shape + (4,))
    _, D, region = model.state(u, eps_p, soil)
    assert set(region.ravel()) >= {1, 2, 3}, np.bincount(region.ravel())
    K = model.stiffness(D).toarray()
    h = 1e-9
    fd = np.stack([(model.internal(model.state(u + h * e, eps_p, soil)[0])
                    - model.internal(model.state(u - h * e, eps_p, soil)[0])) / (2 * h) for e in np.eye(model.ndof)], 1)
    assert np.abs(fd - K).max() < 1e-6 * np.abs(K).max()
    assert np.abs(K - K.T).max() < 1e-10 * np.abs(K).max()


def _lame(model, a, b, p, soil):
    """Lame's thick cylinder a <= r <= b [m] under the internal pressure p [kPa], axially plane
    (u_y = 0 on the ends): the FEM with u_r(a) prescribed from the closed form; returns (u_r at
    the outer face / its closed form, the inner face's force per radian / p a H)."""
    lam, mu = soil.lame
    A, B = p * a**2 / (b**2 - a**2), p * a**2 * b**2 / (b**2 - a**2)  # sigma_rr = A - B/r^2, sigma_tt = A + B/r^2

    def u_r(r):  # eps_rr = du/dr, eps_tt = u/r, eps_yy = 0: u = C r + E / r with sigma_rr(a) = -p, sigma_rr(b) = 0
        return A / (2 * (lam + mu)) * r + B / (2 * mu) / r

    x, y = model.x[:, 0], model.x[:, 1]
    inner, outer = np.isclose(x, a), np.isclose(x, b)
    fixed = np.zeros(model.ndof, bool)
    fixed[0::2] = inner
    fixed[1::2] = np.isclose(y, y.min()) | np.isclose(y, y.max())
    u_fixed = np.zeros(model.ndof)
    u_fixed[0::2][inner] = u_r(a)
    state, _ = plastic.newton(model, soil, plastic.initial_state(model, soil), fixed, u_fixed, np.zeros(model.ndof))
    force = model.internal(state.stress)[0::2][inner].sum()
    return state.u[0::2][outer].mean() / u_r(b), force / (p * a * np.ptp(y))


@pytest.mark.parametrize("bbar", [True, False], ids=["bbar", "plain"])
def test_axisymmetric_elastic_thick_cylinder_matches_lame(bbar):
    """Lame (plane axial strain): the outer face's displacement and the inner face's force within
    1e-4 on 8 elements across the wall.  Without the hoop strain (its row of B zeroed: the
    r-weighted forms alone) the same model misses by far more than that."""
    soil = plastic.MohrCoulombSoil(E=3e4, nu=0.3, cohesion=math.inf)
    a, b, p = 1.0, 3.0, 100.0
    mesh = footing.tensor_mesh(a + footing.graded(b - a, 8, 1.5), np.array([0.0, 0.25, 0.5]))
    model = plastic.Model(mesh, bbar, axisymmetric=True)
    u_ratio, f_ratio = _lame(model, a, b, p, soil)
    assert u_ratio == pytest.approx(1.0, abs=1e-4)
    assert f_ratio == pytest.approx(1.0, abs=1e-4)
    if not bbar:  # (B-bar's mean would bring the hoop strain back into the normal strains)
        model.B[:, :, 2] = 0.0
        u_ratio, f_ratio = _lame(model, a, b, p, soil)
        assert abs(u_ratio - 1.0) > 0.1 or abs(f_ratio - 1.0) > 0.1, (u_ratio, f_ratio)


@pytest.mark.parametrize("rough", [False, True], ids=["smooth", "rough"])
def test_tresca_circular_footing_collapses_within_1_percent_of_eason_shield_on_the_coarse_mesh(rough):
    """The axisymmetric twin of the strip test on the same coarse mesh (in radii): q_c / s_u within
    1% of 5.69 (smooth) and 6.05 (rough), well clear of the strip's 2 + pi (8% lower)."""
    r = footing.circular_footing(TRESCA, rough=rough, refinement=1)
    assert r.plateau
    assert r.collapse_pressure / (EASON_SHIELD[rough] * S_U) == pytest.approx(1.0, abs=0.01)
    assert np.all(np.diff(r.pressure) >= -1e-9 * r.collapse_pressure)


@pytest.mark.slow
@pytest.mark.parametrize("rough", [False, True], ids=["smooth", "rough"])
def test_tresca_circular_footing_collapses_within_half_a_percent_on_the_refined_mesh(rough):
    r = footing.circular_footing(TRESCA, rough=rough, refinement=2)
    assert r.plateau
    assert r.collapse_pressure / (EASON_SHIELD[rough] * S_U) == pytest.approx(1.0, abs=0.005)


def test_jmpm_fem_on_an_axisymmetric_footing_scene_reads_a_circular_footing_per_radian():
    """examples/prandtl_tresca.toml made axisymmetric (a smooth disc of radius 0.5 m on the axis):
    the force per radian over a^2 / 2 is within 1% of Eason and Shield's 5.69 s_u at a settlement of
    0.08 a; the gauge over the disc (the annulus mean) moves with it.  An axisymmetric grid with an
    inner face (an annular footing) is refused."""
    path = os.path.join(os.path.dirname(__file__), "..", "..", "examples", "prandtl_tresca.toml")
    s = jmpm.load_scene(path).replace(geometry="axisymmetric", t_end=2.0, output_interval=1.0)
    r = fem.reference(None, s, refine=1)
    a = s.footings[0].x1
    assert r.info["geometry"] == "axisymmetric" and "kN/rad" in r.info["footing_force_unit"]
    assert r.footing_settlement[-1, 0] == pytest.approx(0.08 * a)
    assert r.footing_force[-1, 0] / (0.5 * a**2) / (EASON_SHIELD[False] * s.material.cohesion) == pytest.approx(1.0, abs=0.01)
    assert r.settlements[-1, 0] == pytest.approx(r.footing_settlement[-1, 0])
    g = s.grid
    annulus = s.replace(grid=jmpm.Grid(g.cell_size, g.shape, (0.5, 0.0)), bodies=(jmpm.Rectangle(0.5, 0.0, 3.0, 2.0),),
                        footings=(jmpm.RigidFooting(0.5, 1.0, velocity=0.02),), gauges=())
    with pytest.raises(jmpm.ConfigError, match="models a circular footing on the axis.*grid from r = 0.5"):
        fem.reference(None, annulus)
