"""Modified Cam-Clay (Roscoe and Burland 1968) in one file: the law `CamClayLaw` (behind the
`jmpm.laws.base` interface) and its material `CamClay` (parameters, bounds and rules, the stand-in
stiffness of the time step), registered as ``"cam_clay"`` in scene files; the soft clays of levee
foundations.

Invariants in effective stress, compression positive: p' = -tr(sigma)/3, q = sqrt(3/2 s:s) with s
the deviator of the 3-D stress (sigma_zz included: plane strain).

* Yield surface (an ellipse through the origin and the preconsolidation pressure p_c):
  f = q^2 / M^2 + p' (p' - p_c) <= 0, associated flow.
* Elasticity: bulk modulus K = v p' / kappa (v = 1 + e the specific volume), shear modulus
  G = 3 K (1 - 2 nu) / (2 (1 + nu)) (constant Poisson's ratio); K is floored at p' = `P_FLOOR`.
* Hardening: dp_c / p_c = v d eps_v^p / (lambda - kappa) (plastic volumetric strain, compression
  positive), integrated exactly over a step: p_c = p_c^n exp(v d eps_v^p / (lambda - kappa)).
  On the isotropic axis this gives the normal compression line v = N - lambda ln p' and on
  unloading the swelling lines v = v_k - kappa ln p'.

Return mapping: backward Euler with the moduli of the start of the step (the steps of the explicit
scheme are small), two unknowns (p', d lambda) solved by Newton's method (`NEWTON_ITERATIONS`,
unrolled, so `jax.grad` sees the converged map); the deviator shrinks radially,
q = q_trial / (1 + 6 G d lambda / M^2).

The geostatic start uses the law's normally consolidated K0 (`normal_k0`).  The initial
preconsolidation pressure follows the initial (geostatic) stress: p_c0 = OCR x the p_c of
the ellipse through it, p' + q^2 / (M^2 p'), and at least `preconsolidation` [kPa] (a weightless
specimen starting from zero stress needs it).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jmpm.laws.linear_elastic import Material
from jmpm.laws.registry import StateVariable, parameter, register
from jmpm.problem.checks import require

P_FLOOR = 1.0  # kPa: the elastic stiffness never falls below that of p' = 1 kPa (a soil at zero stress has none)
NEWTON_ITERATIONS = 12


def invariants(sigma):
    """(p' [kPa], q [kPa], deviator (4,)) of a stored stress (xx, yy, xy, zz), compression-positive p'."""
    mean = (sigma[0] + sigma[1] + sigma[3]) / 3.0
    s = sigma - mean * jnp.array([1.0, 1.0, 0.0, 1.0], sigma.dtype)
    ss = s[0] ** 2 + s[1] ** 2 + s[3] ** 2 + 2 * s[2] ** 2
    q = jnp.sqrt(jnp.where(ss > 0, 1.5 * ss, 1.0)) * (ss > 0)
    return -mean, q, s


def moduli(params, p, v):
    """(K, G) [kPa] at mean effective stress p' and specific volume v."""
    K = v * jnp.maximum(p, P_FLOOR) / params.kappa
    return K, 1.5 * K * (1 - 2 * params.nu) / (1 + params.nu)


def normal_k0(params):
    """K0 = sigma'_h / sigma'_v of normally consolidated 1-D compression (no lateral strain; in plane
    strain sigma_xx = sigma_zz by symmetry, so it is the triaxial K0).  On that path eta = q/p' stays
    constant on the yield surface, and the strain ratio d eps_q / d eps_v = 2/3 of 1-D straining gives

        eta kappa / (3 g) + 2 eta (lambda - kappa) / (M^2 - eta^2) = 2 lambda / 3,   g = G/K,

    solved for eta in (0, M) (the left side grows from 0 to infinity); K0 = (3 - eta) / (3 + 2 eta)."""
    g = 1.5 * (1 - 2 * params.nu) / (1 + params.nu)
    lam, kap, M = params.lambda_, params.kappa, params.M

    def h(eta):
        return eta * kap / (3 * g) + 2 * eta * (lam - kap) / (M**2 - eta**2) - 2 * lam / 3

    lo, hi = jnp.zeros_like(M), M
    for _ in range(60):  # bisection, then Newton steps so that derivatives follow the root
        mid = 0.5 * (lo + hi)
        up = h(mid) > 0
        lo, hi = jnp.where(up, lo, mid), jnp.where(up, mid, hi)
    eta = 0.5 * (lo + hi)
    for _ in range(3):
        eta = eta - h(eta) / jax.grad(h)(eta)
    return (3 - eta) / (3 + 2 * eta)


@dataclass(frozen=True)
class CamClayLaw:
    """Modified Cam-Clay (see the module docstring).

    Parameters (from `jmpm.Params`): nu [-], lambda_ and kappa (slopes of the normal compression and
    swelling lines in v-ln p' [-]), M (critical-state stress ratio [-]), OCR [-] and
    preconsolidation [kPa] (the initial p_c), porosity (the initial v = 1 / (1 - n)).

    State per particle: ``pc`` the preconsolidation pressure [kPa], ``v`` the specific volume 1 + e
    [-], ``plastic_strain`` (4,) and ``eq_plastic_strain`` [-] (as `jmpm.laws.mohr_coulomb.MohrCoulombLaw`).
    """

    geometries = ("plane_strain", "axisymmetric")  # reads the hoop strain grad_du[2, 2] (`jmpm.laws.base`)
    param_names = ("nu", "porosity", "lambda_", "kappa", "M", "OCR", "preconsolidation")
    state_variables = (
        StateVariable("pc", "kPa", description="preconsolidation pressure"),
        StateVariable("v", "-", saved=False, description="specific volume 1 + e"),
        StateVariable("plastic_strain", "-", (4,), description="accumulated plastic strain (xx, yy, xy, zz)"),
        StateVariable("eq_plastic_strain", "-", description="accumulated equivalent plastic strain"),
    )

    def init_state(self, params, n_p: int, dtype) -> dict:
        v0 = 1.0 / (1.0 - params.porosity)
        return {"pc": jnp.broadcast_to(jnp.asarray(params.preconsolidation, dtype), (n_p,)),
                "v": jnp.broadcast_to(jnp.asarray(v0, dtype), (n_p,)),
                "plastic_strain": jnp.zeros((n_p, 4), dtype), "eq_plastic_strain": jnp.zeros((n_p,), dtype)}

    def at_rest(self, params, state, sigma):
        """The state of a particle that starts at stress ``sigma`` (4,): p_c from the OCR."""
        p, q, _ = invariants(sigma)
        p_safe = jnp.maximum(p, P_FLOOR)
        through = p_safe + q**2 / (params.M**2 * p_safe)
        return {**state, "pc": jnp.maximum(params.OCR * through, params.preconsolidation)}

    def k0(self, params):
        """K0 of the geostatic start: that of the law's own normally consolidated one-dimensional
        compression (`normal_k0`), so that a normally consolidated layer starts on its yield surface
        at the stress ratio its further 1-D loading keeps."""
        return normal_k0(params)

    def update(self, params, state, sigma, grad_du, dt):
        p_n, _, _ = invariants(sigma)
        v_n, pc_n = state["v"], state["pc"]
        K, G = moduli(params, p_n, v_n)
        exx, eyy = grad_du[0, 0], grad_du[1, 1]
        exy = 0.5 * (grad_du[0, 1] + grad_du[1, 0])
        tr = exx + eyy
        if grad_du.shape[-1] == 3:  # axisymmetry: the hoop strain du_r / r (plane strain: zero)
            ezz = grad_du[2, 2]
            tr = tr + ezz
            d_sigma = jnp.stack([K * tr + 2 * G * (exx - tr / 3), K * tr + 2 * G * (eyy - tr / 3), 2 * G * exy,
                                 K * tr + 2 * G * (ezz - tr / 3)])
        else:
            d_sigma = jnp.stack([K * tr + 2 * G * (exx - tr / 3), K * tr + 2 * G * (eyy - tr / 3), 2 * G * exy,
                                 K * tr - 2 * G * tr / 3])
        trial = sigma + d_sigma
        p_tr, q_tr, s_tr = invariants(trial)
        M2, lk = params.M**2, params.lambda_ - params.kappa

        def residual(x):
            p, dlam = x
            pc = pc_n * jnp.exp(v_n * (p_tr - p) / (K * lk))
            q = q_tr / (1 + 6 * G * dlam / M2)
            return jnp.stack([(p - p_tr + K * dlam * (2 * p - pc)) / pc_n, (q**2 / M2 + p * (p - pc)) / pc_n**2])

        f_trial = q_tr**2 / M2 + p_tr * (p_tr - pc_n)
        plastic = f_trial > 0
        x = jnp.stack([p_tr, jnp.zeros_like(p_tr)])
        for _ in range(NEWTON_ITERATIONS):
            r = residual(x)
            J = jax.jacfwd(residual)(x)
            det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
            det = jnp.where(jnp.abs(det) > 1e-300, det, 1.0)
            step = jnp.stack([J[1, 1] * r[0] - J[0, 1] * r[1], -J[1, 0] * r[0] + J[0, 0] * r[1]]) / det
            x = jnp.where(plastic, x - step, x)
        p, dlam = x[0], jnp.where(plastic, x[1], 0.0)
        p = jnp.where(plastic, p, p_tr)
        shrink = 1.0 / (1 + 6 * G * dlam / M2)
        s_new = s_tr * shrink
        sigma_new = s_new - p * jnp.array([1.0, 1.0, 0.0, 1.0], sigma.dtype)
        d_epv = jnp.where(plastic, (p_tr - p) / K, 0.0)  # plastic volumetric strain, compression positive
        pc = jnp.where(plastic, pc_n * jnp.exp(v_n * d_epv / lk), pc_n)
        deps = 3 * dlam * s_new / M2 - (d_epv / 3) * jnp.array([1.0, 1.0, 0.0, 1.0], sigma.dtype)
        norm2 = deps[0] ** 2 + deps[1] ** 2 + 2 * deps[2] ** 2 + deps[3] ** 2
        eq = jnp.sqrt(jnp.where(norm2 > 0, 2.0 / 3.0 * norm2, 1.0)) * (norm2 > 0)
        new_state = {"pc": pc, "v": v_n * jnp.exp(tr), "plastic_strain": state["plastic_strain"] + deps,
                     "eq_plastic_strain": state["eq_plastic_strain"] + eq}
        return new_state, sigma_new


@register("cam_clay", law=CamClayLaw)
@dataclass(frozen=True)
class CamClay(Material):
    """Modified Cam-Clay soil skeleton (plane strain), saturated with water.

    Args:
        E [kPa]: not a property of the law (its stiffness is K = v p'/kappa): the stiffest Young's
            modulus the run reaches, 3 (1 - 2 nu) v p'_max / kappa at the largest mean effective stress
            p'_max, which sets the explicit time step (dt = "auto" and the stability check).
        nu [-], rho [Mg/m3], k [m/s], Kf [kPa], rho_w [Mg/m3]: as `jmpm.Material`.
        porosity: the initial porosity n0 [-] (the initial specific volume v0 = 1 / (1 - n0)).
        lambda_: slope of the normal compression line in v-ln p' [-] (lambda = Cc / ln 10).
        kappa: slope of the swelling lines [-], 0 < kappa < lambda_.
        M: critical-state stress ratio q/p' [-] (M = 6 sin(phi_cs) / (3 - sin(phi_cs)) in compression).
        OCR: overconsolidation ratio of the initial p_c to that of the yield surface through the
            initial (geostatic) stress, >= 1.
        preconsolidation: a lower bound of the initial p_c [kPa] (needed without gravity, where the
            initial stress is zero).
    """

    E: float = parameter(10000.0, "kPa", "Young's modulus", lower=0.0, lower_open=True, label=True)
    lambda_: float = parameter(0.2, "-", "slope of the normal compression line")
    kappa: float = parameter(0.03, "-", "slope of the swelling lines", lower=0.0, lower_open=True)
    M: float = parameter(1.0, "-", "critical-state stress ratio", lower=0.0, lower_open=True, label=True)
    OCR: float = parameter(1.0, "-", "overconsolidation ratio", lower=1.0)
    preconsolidation: float = parameter(0.0, "kPa", "lower bound of the initial p_c", lower=0.0)

    @classmethod
    def check_rules(cls, values: dict, prefix: str = "") -> None:
        """lambda_ > kappa (a normal compression line steeper than the swelling lines)."""
        require(values["lambda_"] > values["kappa"],
                 f"{prefix}lambda_ must be > kappa = {values['kappa']}, got {values['lambda_']}")

    @classmethod
    def time_step_stiffness(cls, values: dict) -> tuple[float, float]:
        """(E, nu): the stand-in E (the stiffest Young's modulus the run reaches, see the class
        docstring) and Poisson's ratio, from which the time step is computed."""
        return values["E"], values["nu"]

    @property
    def law(self):
        """`CamClayLaw`."""
        return CamClayLaw()


__all__ = ["CamClay", "CamClayLaw", "invariants"]
