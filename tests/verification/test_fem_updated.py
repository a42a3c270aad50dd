"""The updated-Lagrangian elasto-plastic FEM (`jmpm.fem.updated`) against closed forms.

* The trial elastic strain's derivative is that of the map (central differences), and the
  displacement gradient's symmetric part is the small-strain (B-bar) strain of `plastic.Model`.
* A rigid strip footing at a tiny settlement: the updated path's pressure equals the small-strain
  path's to 1e-3, and the difference is of first order in the settlement (it halves with it): the
  two differ only by the mid-step map L = G - G^2/2 + ... and the moved geometry.
* An elastic confined column (oedometer) of height H compressed by s = 0.3 H: the hypoelastic law
  with the increments on the mid-step configuration integrates to sigma_yy = -M ln(H / (H - s)),
  sigma_xx = -lambda ln(H / (H - s)); the error is of second order in the increment (10 and 20
  increments).  The small-strain path's -M s / H misses by far more.
* A rigid-body rotation of a prestressed patch (boundary nodes prescribed, inner nodes free) by
  90 degrees in 8 increments: the stress is the rotated initial one (invariants unchanged) to
  round-off, and the nodes lie on the rotated positions.
"""

import math

import numpy as np
import pytest

pytest.importorskip("skfem")

from jmpm.fem import footing, plastic, updated  # noqa: E402

S_U = 10.0


def test_trial_strain_derivative_is_that_of_the_map():
    rng = np.random.default_rng(0)
    g, eps = rng.normal(size=(30, 5)) * 0.1, rng.normal(size=(30, 4)) * 1e-3
    _, J = updated.trial_strain(g, eps)
    h = 1e-7
    fd = np.stack([(updated.trial_strain(g + h * e, eps)[0] - updated.trial_strain(g - h * e, eps)[0]) / (2 * h)
                   for e in np.eye(5)], -1)
    assert np.abs(fd - J).max() < 1e-8 * np.abs(J).max()


@pytest.mark.parametrize("axisymmetric", [False, True], ids=["plane", "axi"])
@pytest.mark.parametrize("bbar", [True, False], ids=["bbar", "plain"])
def test_gradient_operator_symmetric_part_is_the_small_strain_operator(bbar, axisymmetric):
    mesh = footing.tensor_mesh(np.array([0.0, 0.3, 0.7, 1.2]), np.array([-1.0, -0.4, 0.0]))
    model = plastic.Model(mesh, bbar, axisymmetric)
    op = updated.gradient_operator(model)
    sym = np.zeros((4, 5))
    sym[0, 0] = sym[1, 3] = sym[2, 4] = sym[3, 1] = sym[3, 2] = 1.0
    assert np.abs(np.einsum("kl,eqlj->eqkj", sym, op) - model.B).max() < 1e-12 * np.abs(model.B).max()


def _footing_pressure(settlement, updated_path):
    soil = plastic.MohrCoulombSoil(E=3000 * S_U, nu=0.3, cohesion=S_U)
    fp = footing.FootingProblem(soil, footing.footing_mesh(1.0, 1), 1.0, updated=updated_path)
    assert fp.try_step(settlement)
    return fp.pressure


@pytest.mark.parametrize("geometry", ["curved", "straight"])
def test_updated_footing_equals_small_strain_at_a_tiny_settlement(geometry):
    """s = 1e-4 b (elastic: 1/17 of q_ref b / E): the relative difference is below 1e-3 and of first
    order in s (the ratio of the differences at s and s / 2 is 2 within 10%)."""
    s = 1e-4
    diff = []
    for si in (s, s / 2):
        small, large = _footing_pressure(si, None), _footing_pressure(si, geometry)
        diff.append((large - small) / small)
    assert abs(diff[0]) < 1e-3
    assert diff[0] / diff[1] == pytest.approx(2.0, rel=0.1)


def _oedometer(n_steps, s, geometry, H=1.0):
    """An elastic column 0.2 m wide, H high (P2, 1 x 4 cells), rollers on the sides, fixed base,
    its top pushed down by s [m] in n_steps increments: (sigma_yy from the top's reaction,
    sigma_xx at the Gauss points) [kPa], and the soil."""
    soil = plastic.MohrCoulombSoil(E=3e4, nu=0.3, cohesion=math.inf)
    ul = updated.UpdatedLagrangian(soil, footing.tensor_mesh(np.array([0.0, 0.2]), np.linspace(0.0, H, 5)),
                                   geometry=geometry)
    x, y = ul.x.T
    fixed = np.zeros(ul.u.shape, bool)
    fixed[0::2] = np.isclose(x, 0.0) | np.isclose(x, 0.2)
    fixed[1::2] = np.isclose(y, 0.0) | np.isclose(y, H)
    du = np.zeros(ul.u.shape)
    du[1::2][np.isclose(y, H)] = -s / n_steps
    for _ in range(n_steps):
        assert ul.step(fixed, du, np.zeros(ul.u.shape))
    top = 2 * np.flatnonzero(np.isclose(y, H)) + 1
    return ul.reaction[top].sum() / 0.2, ul.stress[..., 0], soil


@pytest.mark.parametrize("geometry", ["curved", "straight"])
def test_elastic_oedometer_matches_the_logarithmic_closed_form_at_second_order(geometry):
    H, s = 1.0, 0.3
    errors = []
    for n in (10, 20):
        syy, sxx, soil = _oedometer(n, s, geometry, H)
        lam, mu = soil.lame
        log = math.log(H / (H - s))
        errors.append(abs(syy / (-(lam + 2 * mu) * log) - 1))
        assert np.abs(sxx / (-lam * log) - 1).max() < 2 * errors[-1] + 1e-12  # uniform, the same law
    # the mid-step rule's own error per increment, ln(1/(1 - x)) - x/(1 - x/2) = x^3/12 + ... for
    # x = ds / H_n, sums to 1.0e-4 of the stress here at 10 increments
    x = (s / 10) / (H - np.arange(10) * s / 10)
    assert errors[0] == pytest.approx(np.sum(x**3 / 12) / log, rel=0.1)
    assert errors[1] < errors[0] / 3  # second order: 1/4
    assert abs((s / H) / log - 1) > 0.1  # the small strain's M s / H is 16% off here


@pytest.mark.parametrize("geometry", ["curved", "straight"])
def test_rigid_rotation_of_a_prestressed_patch_keeps_the_stress_invariants(geometry):
    soil = plastic.MohrCoulombSoil(E=3e4, nu=0.3, cohesion=S_U)
    ul = updated.UpdatedLagrangian(soil, footing.tensor_mesh(np.linspace(0, 1, 3), np.linspace(0, 1, 3)), geometry=geometry)
    s0 = np.array([-25.0, -15.0, -20.0, 4.0])  # [xx, yy, zz, xy] inside the Tresca surface (2 c = 20 kPa)
    ul.prestress(s0)
    x0 = ul.x.copy()
    boundary = np.isclose(x0, 0).any(1) | np.isclose(x0, 1).any(1)
    fixed = np.repeat(boundary, 2)
    n, total = 8, 0.5 * math.pi
    c, s = math.cos(total / n), math.sin(total / n)
    R = np.array([[c, -s], [s, c]])
    for _ in range(n):
        du = ((ul.x - 0.5) @ R.T + 0.5 - ul.x).ravel()  # the patch turned about its centre
        assert ul.step(fixed, du, np.zeros(ul.u.shape), tol=1e-13)  # (the inner nodes to round-off)
    Rt = np.array([[0.0, -1.0], [1.0, 0.0]])  # the total rotation
    assert np.abs(ul.x - ((x0 - 0.5) @ Rt.T + 0.5)).max() < 1e-12
    S0 = np.array([[s0[0], s0[3]], [s0[3], s0[1]]])
    S = Rt @ S0 @ Rt.T  # xx <- yy, yy <- xx, xy <- -xy
    expected = np.array([S[0, 0], S[1, 1], s0[2], S[0, 1]])
    assert np.abs(ul.stress - expected).max() < 1e-9 * np.abs(s0).max()
    sig = ul.stress.reshape(-1, 4)
    mean = sig[:, :3].sum(1) / 3
    radius = np.hypot(0.5 * (sig[:, 0] - sig[:, 1]), sig[:, 3])
    assert np.abs(mean - s0[:3].sum() / 3).max() < 1e-9 * 25
    assert np.abs(radius - math.hypot(5.0, 4.0)).max() < 1e-9 * 25
