"""Triaxial compression of one homogeneous element: the closed forms of Modified Cam-Clay
(`CamClayTriaxial`) and a strain-driven driver that runs any jmpm law through the test (`triaxial`).

Triaxial variables are compression positive, as in soil testing: the mean effective stress
p' = (sigma'_a + 2 sigma'_r) / 3 [kPa], the deviator q = sigma'_a - sigma'_r [kPa], the axial and
volumetric strains eps_a, eps_v [-] (sums of logarithmic increments, so that the specific volume is
v = v0 exp(-eps_v) as `jmpm.laws.cam_clay` integrates it), the excess pore pressure u [kPa]
(`sigma = sigma' - u I`).  Stored stresses (4,) = (xx, yy, xy, zz) are tension positive as
everywhere in jmpm.  A conventional compression test holds the total radial (cell) stress and
raises the axial one, so the total stress path is dp/dq = 1/3: in a drained test p' = p'_0 + q/3,
in an undrained one (incompressible water, no volume change) u = p'_0 + q/3 - p'.

**The law the closed forms are for** is `jmpm.laws.cam_clay.CamClayLaw`, the textbook Modified
Cam-Clay with jmpm's elasticity: yield f = q^2/M^2 + p'(p' - p_c), associated flow; bulk modulus
K = v p'/kappa, shear modulus G = 3 K (1 - 2 nu) / (2 (1 + nu)) (constant Poisson's ratio, so G
follows p' and v); hardening dp_c/p_c = v d eps_v^p / (lambda - kappa).  With dv = -v d eps_v the
elastic and plastic volume changes integrate exactly:

    v + kappa ln p' + (lambda - kappa) ln p_c = v0 + kappa ln p'_0 + (lambda - kappa) ln p_c0.   (1)

*Undrained* (v = v0): inside the yield surface d eps_v = 0 gives dp' = 0, the path rises at
p' = p'_0 to q_y = M sqrt(p'_0 (p_c0 - p'_0)), with eps_a = q / (3 G_0) (undrained, eps_r = -eps_a/2,
so eps_a = eps_q).  On the surface (1) gives p_c = p_c0 (p'_0/p')^a, a = kappa / (lambda - kappa),
and the path is the yield surface through that p_c:

    q = M sqrt(p' (p_c0 (p'_0/p')^a - p')).

It ends on the critical state q = M p', p_c = 2 p': p'_f = (p_c0 / 2)^(1 - kappa/lambda) p'_0^(kappa/lambda)
(normally consolidated: p'_f / p'_0 = 2^-(lambda - kappa)/lambda), q_f = M p'_f,
u_f = p'_0 + q_f/3 - p'_f.

*Drained*: p' = p'_0 + q/3 reaches the critical state at p'_f = 3 p'_0 / (3 - M), q_f = M p'_f; on the
yield surface p_c = p' + q^2/(M^2 p') and (1) gives v(q) in closed form, so the volumetric strain
eps_v = ln(v0 / v) along the whole path, and at the critical state (p_c = 2 p'_f)
eps_v,f = ln(v0 / v_f), v_f = v0 - kappa ln(p'_f/p'_0) - (lambda - kappa) ln(2 p'_f / p_c0).

The axial strains along the plastic parts have no closed form: `CamClayTriaxial.undrained` and
`drained` integrate the rate equations of the law (elastic d eps_q = dq / (3 G), plastic
d eps_q^p / d eps_v^p = 2 q / (M^2 (2 p' - p_c)), d eps_a = d eps_q + d eps_v / 3) with
`scipy.integrate.solve_ivp`, independently of the law's code.  Both tests approach the critical
state only as eps_a grows without bound.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

ISOTROPIC = np.array([1.0, 1.0, 0.0, 1.0])


@dataclass(frozen=True)
class CamClayTriaxial:
    """Closed forms of Modified Cam-Clay (`jmpm.laws.cam_clay`) in conventional triaxial compression
    from an isotropic state (see the module docstring for the derivation).

    Args:
        lambda_, kappa: slopes of the normal compression and swelling lines in v-ln p' [-].
        M: critical-state stress ratio [-] (M < 3 for a drained test to reach the critical state).
        nu: Poisson's ratio of the elasticity [-].
        v0: specific volume 1 + e at the start of shearing [-].
        p0: the isotropic mean effective stress at the start of shearing, p'_0 [kPa].
        OCR: p_c0 / p'_0 [-], >= 1 (jmpm's OCR of an isotropic start).
    """

    lambda_: float
    kappa: float
    M: float
    nu: float
    v0: float
    p0: float
    OCR: float = 1.0

    def __post_init__(self):
        if not 0 < self.kappa < self.lambda_:
            raise ValueError(f"need 0 < kappa < lambda_, got kappa={self.kappa}, lambda_={self.lambda_}")
        if not (self.M > 0 and self.p0 > 0 and self.v0 > 1 and self.OCR >= 1 and -1 < self.nu < 0.5):
            raise ValueError(f"need M > 0, p0 > 0 [kPa], v0 > 1, OCR >= 1, -1 < nu < 0.5; got {self}")

    @property
    def pc0(self) -> float:
        """The initial preconsolidation pressure p_c0 = OCR p'_0 [kPa]."""
        return self.OCR * self.p0

    def shear_modulus(self, p, v):
        """G [kPa] of the law at mean effective stress p [kPa] and specific volume v."""
        return 1.5 * (1 - 2 * self.nu) / (1 + self.nu) * v * p / self.kappa

    # -- undrained ------------------------------------------------------------------------------------

    def undrained_pc(self, p):
        """p_c [kPa] on the undrained path at p' = p [kPa] (plastic part): p_c0 (p'_0/p')^a."""
        return self.pc0 * (self.p0 / np.asarray(p, float)) ** (self.kappa / (self.lambda_ - self.kappa))

    def undrained_q(self, p):
        """q [kPa] of the undrained effective stress path at p' = p [kPa] (its plastic part)."""
        p = np.asarray(p, float)
        return self.M * np.sqrt(np.maximum(p * (self.undrained_pc(p) - p), 0.0))

    def undrained_yield(self) -> float:
        """q_y [kPa]: where the undrained path (vertical at p'_0) meets the initial yield surface."""
        return self.M * np.sqrt(self.p0 * (self.pc0 - self.p0))

    def undrained_failure(self) -> tuple[float, float, float]:
        """(p'_f, q_f, u_f) [kPa] at the undrained critical state (u_f the excess pore pressure)."""
        k = self.kappa / self.lambda_
        p_f = (self.pc0 / 2) ** (1 - k) * self.p0**k
        q_f = self.M * p_f
        return p_f, q_f, self.p0 + q_f / 3 - p_f

    def undrained_p(self, q):
        """p' [kPa] of the undrained effective stress path at deviator q [kPa], 0 <= q <= q_f, of a
        sample on the wet side (OCR <= 2; on the dry side q is not monotonic: use `undrained_q`)."""
        if self.OCR > 2:
            raise ValueError(f"the undrained path of OCR = {self.OCR} > 2 is not single-valued in q: use undrained_q(p)")
        p_f, q_f, _ = self.undrained_failure()
        q = np.atleast_1d(np.asarray(q, float))
        if np.any(q < 0) or np.any(q > q_f):
            raise ValueError(f"q must lie in [0, q_f = {q_f}] kPa")
        out = np.full(q.shape, self.p0)
        for i, qi in enumerate(q):
            if qi > self.undrained_yield() and qi < q_f:
                out[i] = brentq(lambda p, qi=qi: self.undrained_q(p) - qi, self.p0, p_f, xtol=1e-13, rtol=1e-14)
            elif qi >= q_f:
                out[i] = p_f
        return out

    def undrained_pore_pressure(self, q):
        """Excess pore pressure u = p'_0 + q/3 - p' [kPa] at deviator q [kPa] (OCR <= 2, `undrained_p`)."""
        return self.p0 + np.asarray(q, float) / 3 - self.undrained_p(q)

    def undrained(self, eps_a):
        """(p', q, u) [kPa] of the undrained test at the axial strains ``eps_a`` [-] (increasing,
        compression positive): the elastic part exact, the plastic part the law's rate equations
        integrated (`solve_ivp`, state (p', q))."""
        eps_a = np.asarray(eps_a, float)
        G0 = self.shear_modulus(self.p0, self.v0)
        q_y = self.undrained_yield()
        eps_y = q_y / (3 * G0)
        p, q = np.full(eps_a.shape, self.p0), 3 * G0 * eps_a
        late = eps_a > eps_y
        if np.any(late):
            sol = solve_ivp(self._undrained_rate, (eps_y, float(eps_a.max())), [self.p0, q_y], method="LSODA",
                            t_eval=eps_a[late], rtol=1e-11, atol=1e-10)
            p[late], q[late] = sol.y
        return p, q, self.p0 + q / 3 - p

    def _undrained_rate(self, _, y):
        """d(p', q)/d eps_a on the undrained yield surface: v constant, d eps_v^p = -kappa dp'/(v p').

        With A = p_c (1 - a) - 2 p' (dq/dp' = M^2 A / (2 q) along the path) and B = 2 p' - p_c
        (d eps_q^p / d eps_v^p = 2 q / (M^2 B)), d eps_a / dq = 1/(3 G) - 4 kappa q^2 / (v p' M^4 A B);
        written as below it has no singular point from the isotropic start to the critical state
        (B = 0, where both rates vanish), on either side of it."""
        p, q = y
        M2 = self.M**2
        pc = self.undrained_pc(p)
        AB = (pc * (1 - self.kappa / (self.lambda_ - self.kappa)) - 2 * p) * (2 * p - pc)
        den = M2**2 * AB / (3 * self.shear_modulus(p, self.v0)) - 4 * self.kappa * q**2 / (self.v0 * p)
        return [2 * q * M2 * (2 * p - pc) / den, M2**2 * AB / den]

    # -- drained --------------------------------------------------------------------------------------

    def drained_failure(self) -> tuple[float, float, float]:
        """(p'_f [kPa], q_f [kPa], eps_v,f [-]) at the drained critical state (eps_v compression
        positive, ln(v0 / v_f))."""
        if self.M >= 3:
            raise ValueError(f"a drained compression path (dq/dp' = 3) reaches no critical state for M = {self.M} >= 3")
        p_f = 3 * self.p0 / (3 - self.M)
        v_f = self.v0 - self.kappa * np.log(p_f / self.p0) - (self.lambda_ - self.kappa) * np.log(2 * p_f / self.pc0)
        return p_f, self.M * p_f, float(np.log(self.v0 / v_f))

    def drained_pc(self, q):
        """p_c [kPa] at deviator q [kPa] of the drained path: that of the yield surface through
        (p'_0 + q/3, q), at least p_c0."""
        q = np.asarray(q, float)
        p = self.p0 + q / 3
        return np.maximum(self.pc0, p + q**2 / (self.M**2 * p))

    def drained_volumetric_strain(self, q):
        """eps_v = ln(v0 / v) [-] at deviator q [kPa] of the drained path, from (1)."""
        q = np.asarray(q, float)
        p = self.p0 + q / 3
        v = self.v0 - self.kappa * np.log(p / self.p0) - (self.lambda_ - self.kappa) * np.log(self.drained_pc(q) / self.pc0)
        return np.log(self.v0 / v)

    def drained(self, eps_a):
        """(p', q [kPa], eps_v [-]) of the drained test at the axial strains ``eps_a`` [-]
        (increasing, compression positive): the law's rate equations integrated (`solve_ivp`, state q)."""
        eps_a = np.asarray(eps_a, float)
        sol = solve_ivp(self._drained_rate, (0.0, float(eps_a.max())), [0.0], method="LSODA", t_eval=eps_a,
                        rtol=1e-11, atol=1e-10)
        q = sol.y[0]
        return self.p0 + q / 3, q, self.drained_volumetric_strain(q)

    def _drained_rate(self, _, y):
        """dq / d eps_a on the drained path: d eps_a = d eps_q + d eps_v / 3."""
        q = y[0]
        p = self.p0 + q / 3
        M2 = self.M**2
        v = self.v0 * np.exp(-self.drained_volumetric_strain(q))
        plastic = p + q**2 / (M2 * p) > self.pc0
        dpc_dq = np.where(plastic, 1 / 3 + 2 * q / (M2 * p) - q**2 / (3 * M2 * p**2), 0.0)
        dev_p = (self.lambda_ - self.kappa) / (v * self.drained_pc(q)) * dpc_dq  # d eps_v^p / dq
        eta = q / p
        dev = self.kappa / (3 * v * p) + dev_p
        deq = 1 / (3 * self.shear_modulus(p, v)) + dev_p * 2 * eta / (M2 - eta**2)
        return [1 / (deq + dev / 3)]


# -- the driver -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TriaxialPath:
    """One element's triaxial test, at the start and after every increment ((n + 1,) arrays).

    eps_a, eps_r, eps_v: axial, radial and volumetric strain [-], compression positive (sums of the
    increments; eps_v = eps_a + 2 eps_r).  sigma: (n + 1, 4) effective stress (xx = r, yy = z axial,
    xy, zz = hoop) [kPa], tension positive.  p, q: p' and q [kPa] (compression positive).
    u: excess pore pressure [kPa] (zero drained).  state: the law's state after the last increment.
    residual: the largest |sigma'_r - sigma_3| [kPa] the drained radial Newton iteration left (zero
    undrained)."""

    eps_a: np.ndarray
    eps_r: np.ndarray
    eps_v: np.ndarray
    sigma: np.ndarray
    p: np.ndarray
    q: np.ndarray
    u: np.ndarray
    state: dict
    residual: float


def isotropic_start(law, params, p0: float, dtype=jnp.float64) -> tuple[dict, jnp.ndarray]:
    """(state, sigma (4,)) of one element at rest under the isotropic effective stress p0 [kPa]:
    the law's ``init_state`` for one particle and its ``at_rest`` where it has one (Cam-Clay: p_c
    from the OCR)."""
    sigma = -p0 * jnp.asarray(ISOTROPIC, dtype)
    state = jax.tree_util.tree_map(lambda a: a[0], law.init_state(params, 1, dtype))
    if hasattr(law, "at_rest"):
        state = law.at_rest(params, state, sigma)
    return state, sigma


def triaxial(law, params, state, sigma, axial_strain, drained: bool = True, newton_iterations: int = 10,
             dt: float = 1.0) -> TriaxialPath:
    """Run a jmpm law (any: `jmpm.laws.base`) through a conventional triaxial compression test of one
    homogeneous axisymmetric element, strain-driven with mixed control.

    Each increment prescribes the axial strain; the law receives the (3, 3) axisymmetric gradient
    diag(d eps_r, d eps_z, d eps_r) (x = r, y = z, the hoop strain u_r/r equal to the radial one in a
    homogeneous sample), tension positive.  Drained: the radial effective stress (the mean of the
    xx and hoop components) is held at its initial value sigma_3, the radial increment found by
    Newton's method on the law's response (forward-mode derivative, ``newton_iterations`` per
    increment, started from the previous increment's strain ratio).  Undrained (incompressible water
    and grains, no drainage): d eps_r = -d eps_a / 2 and the excess pore pressure keeps the total
    radial stress at its initial value, u = sigma'_r - sigma'_r0.  The increments run in one
    compiled `jax.lax.scan`.

    Args:
        law: the law (``update(params, state, sigma, grad_du, dt)``, declaring "axisymmetric").
        params: its parameters (`jmpm.Params` or any object with the attributes the law reads).
        state, sigma: one element's initial state and effective stress (4,) [kPa] (`isotropic_start`).
        axial_strain: (n,) axial strains [-] at the end of the increments, compression positive,
            increasing from 0.
        drained: the drained test (sigma'_r held) or the undrained one (volume held).
        newton_iterations: Newton steps per drained increment.
        dt: the step passed to the law [s] (rate-independent laws ignore it).

    Returns:
        `TriaxialPath`.
    """
    eps = np.asarray(axial_strain, float)
    if eps.ndim != 1 or eps.size == 0 or np.any(np.diff(np.concatenate([[0.0], eps])) <= 0):
        raise ValueError("axial_strain must be a non-empty (n,) array increasing from 0 (compression positive)")
    if "axisymmetric" not in tuple(getattr(law, "geometries", ("plane_strain",))):
        raise ValueError(f"{type(law).__name__} does not declare the axisymmetric geometry (it ignores the hoop strain)")
    d_axial = -jnp.diff(jnp.concatenate([jnp.zeros(1), jnp.asarray(eps, sigma.dtype)]))  # tension positive
    leaves = jax.tree_util.tree_leaves(params)
    if len(leaves) == 1 and leaves[0] is params:  # not a pytree (a SimpleNamespace): a constant of the program
        run = jax.jit(functools.partial(_scan, law, params, drained=drained, iterations=newton_iterations))
    else:  # `jmpm.Params`: traced, so one compiled program serves every value
        run = functools.partial(_compiled, law, params, drained=drained, iterations=newton_iterations)
    final, (sig, d_r, res) = run(state, sigma, d_axial, dt)
    sig = np.concatenate([np.asarray(sigma)[None], np.asarray(sig)])
    eps_a = np.concatenate([[0.0], eps])
    eps_r = np.concatenate([[0.0], -np.cumsum(np.asarray(d_r))])
    mean = (sig[:, 0] + sig[:, 1] + sig[:, 3]) / 3
    dev = sig - mean[:, None] * ISOTROPIC
    q = np.sqrt(1.5 * (dev[:, 0] ** 2 + dev[:, 1] ** 2 + dev[:, 3] ** 2 + 2 * dev[:, 2] ** 2))
    radial = 0.5 * (sig[:, 0] + sig[:, 3])
    u = np.zeros_like(q) if drained else radial - radial[0]
    return TriaxialPath(eps_a=eps_a, eps_r=eps_r, eps_v=eps_a + 2 * eps_r, sigma=sig, p=-mean, q=q, u=u,
                        state=jax.tree_util.tree_map(np.asarray, final[0]), residual=float(np.max(np.abs(res))))


def _gradient(d_r, d_a):
    """The (3, 3) axisymmetric gradient of a homogeneous triaxial increment (tension positive)."""
    return jnp.diag(jnp.stack([d_r, d_a, d_r]))


def _scan(law, params, state, sigma, d_axial, dt, drained, iterations):
    """The increments: carry (state, sigma, previous strain ratio); out (sigma, d eps_r, residual)."""
    sigma_3 = 0.5 * (sigma[0] + sigma[3])

    def radial(st, sg, d_r, d_a):
        return law.update(params, st, sg, _gradient(d_r, d_a), dt)

    def one(carry, d_a):
        st, sg, ratio = carry
        if drained:
            def res(d_r):
                s = radial(st, sg, d_r, d_a)[1]
                return 0.5 * (s[0] + s[3]) - sigma_3

            def newton(_, d_r):
                r, dr = jax.jvp(res, (d_r,), (jnp.ones_like(d_r),))
                return d_r - r / jnp.where(jnp.abs(dr) > 0, dr, 1.0)

            d_r = jax.lax.fori_loop(0, iterations, newton, ratio * d_a)
            r = res(d_r)
        else:
            d_r, r = -0.5 * d_a, jnp.zeros_like(d_a)
        st_new, sg_new = radial(st, sg, d_r, d_a)
        return (st_new, sg_new, d_r / d_a), (sg_new, d_r, r)

    return jax.lax.scan(one, (state, sigma, jnp.asarray(-0.5, sigma.dtype)), d_axial)


_compiled = jax.jit(_scan, static_argnums=0, static_argnames=("drained", "iterations"))
