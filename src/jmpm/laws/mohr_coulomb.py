"""The Mohr-Coulomb law of the soil skeleton in one file: the law `MohrCoulombLaw` (behind the
`jmpm.laws.base` interface), its material `MohrCoulomb` (parameters, bounds and rules), registered
as ``"mohr_coulomb"`` in scene files.

`MohrCoulombLaw`: linear elasticity (rate form, as `jmpm.laws.linear_elastic.LinearElastic`) bounded by
the Mohr-Coulomb criterion, perfectly plastic, with a Mohr-Coulomb plastic potential of dilation
angle psi (psi = phi: associated flow; psi < phi: non-associated), an optional tension cutoff
(Rankine planes sigma_i <= t), and friction_angle = 0 giving Tresca.

The return mapping is exact (one step, no iteration): in plane strain the three principal
stresses (the in-plane pair and sigma_zz) are sorted, sigma_1 >= sigma_2 >= sigma_3 (tension
positive).  Every yield surface is then a plane in principal stress space,

    f_13 = (s1 - s3) + (s1 + s3) sin(phi) - 2 c cos(phi)        (the main plane)
    f_23, f_12 (the neighbouring sextant planes: the edges s1 = s2 and s2 = s3)
    s_i - t                                                     (tension cutoff, if any)

and the flow directions are the gradients of the matching potential planes (sin(psi) for
sin(phi)).  With an isotropic elastic stiffness the return keeps the trial stress's principal
directions and, for an active set A of planes, is the linear solve

    sum_{j in A} (a_i . D b_j) dlambda_j = f_i(trial)    (i in A),    sigma = trial - D sum_j b_j dlambda_j.

Every active set of one, two or three planes is solved (main plane, edges, apex, and the cutoff
combinations) and the one satisfying the Kuhn-Tucker conditions (all dlambda >= 0, no plane
violated) is taken: this is the return to the main plane, to an edge or to the apex
(sigma_1 = sigma_2 = sigma_3 = c cot(phi)), decided by the conditions rather than by a
tolerance-dependent region test.  The choice is piecewise constant, so `jax.grad` of a stress
path is the derivative of the branch taken (the consistent tangent).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jmpm.kernels.fusion import parts
from jmpm.laws.kinematics import elastic_increment, lame
from jmpm.laws.linear_elastic import Material
from jmpm.laws.registry import StateVariable, parameter, register
from jmpm.problem.checks import require

# principal-space planes in the sorted frame: (i, j) for f_ij = (s_i - s_j) + (s_i + s_j) sin(phi) - 2 c cos(phi)
_MC_PAIRS = ((0, 2), (1, 2), (0, 1))


def _active_sets(n_planes: int) -> np.ndarray:
    """Every set of 1 to 3 planes as (n_sets, 3) plane indices, padded with -1."""
    sets = []
    for m in (1, 2, 3):
        for comb in itertools.combinations(range(n_planes), m):
            sets.append(list(comb) + [-1] * (3 - m))
    return np.asarray(sets, dtype=np.int32)


def principal(sigma):
    """In-plane principal decomposition of a stored stress (4,) = (xx, yy, xy, zz).

    Returns (s_a, s_b, c2, s2): the in-plane principal values s_a >= s_b and cos, sin of twice the
    angle of s_a's direction from x; safe (and differentiable) where s_a = s_b."""
    sxx, syy, sxy, szz = parts(sigma)
    m = 0.5 * (sxx + syy)
    d = 0.5 * (sxx - syy)
    r2 = d * d + sxy * sxy
    tiny = r2 <= 1e-30 * (1.0 + m * m)
    r = jnp.sqrt(jnp.where(tiny, 1.0, r2))
    c2 = jnp.where(tiny, 1.0, d / r)
    s2 = jnp.where(tiny, 0.0, sxy / r)
    r = jnp.where(tiny, 0.0, r)
    return m + r, m - r, c2, s2, szz


def _from_principal(s_a, s_b, c2, s2, szz):
    """The stored stress (4,) with in-plane principal values s_a, s_b in the directions given by
    (c2, s2) (`principal`), and sigma_zz."""
    m = 0.5 * (s_a + s_b)
    d = 0.5 * (s_a - s_b)
    return jnp.stack([m + d * c2, m - d * c2, d * s2, szz])


def _sort3(s_a, s_b, szz):
    """(sorted (3,), position of a, b, zz in the sorted vector) for s_a >= s_b."""
    zz_first = szz >= s_a
    zz_last = szz < s_b
    pos_zz = jnp.where(zz_first, 0, jnp.where(zz_last, 2, 1))
    pos_a = jnp.where(zz_first, 1, 0)
    pos_b = jnp.where(zz_last, 1, 2)
    s = jnp.stack([s_a, s_b, szz])
    pos = jnp.stack([pos_a, pos_b, pos_zz])
    sorted_ = jnp.zeros(3, s.dtype).at[pos].set(s)
    return sorted_, pos


def _adjugate3(K):
    """Adjugate and determinant of (n, 3, 3) matrices, written out (elementwise: a batched LAPACK
    call per particle and active set would dominate the step)."""
    a, b, c = K[:, 0, 0], K[:, 0, 1], K[:, 0, 2]
    d, e, f = K[:, 1, 0], K[:, 1, 1], K[:, 1, 2]
    g, h, i = K[:, 2, 0], K[:, 2, 1], K[:, 2, 2]
    A, B, C = e * i - f * h, -(d * i - f * g), d * h - e * g
    adj = jnp.stack([jnp.stack([A, -(b * i - c * h), b * f - c * e], -1),
                     jnp.stack([B, a * i - c * g, -(a * f - c * d)], -1),
                     jnp.stack([C, -(a * h - b * g), a * e - b * d], -1)], -2)
    return adj, a * A + b * B + c * C


@dataclass(frozen=True)
class MohrCoulombLaw:
    """Elastic-perfectly plastic Mohr-Coulomb (see the module docstring).

    Parameters (from `jmpm.Params`): E [kPa], nu [-], cohesion c [kPa], friction_angle phi
    [degrees], dilation_angle psi [degrees] (0 <= psi <= phi), tension_cutoff t [kPa] (only read
    when ``cutoff`` is True: a static choice, since it adds planes to the return).

    State per particle: ``plastic_strain`` (4,) = (xx, yy, xy, zz), the accumulated plastic
    strain (tensor components, tension positive) [-], and ``eq_plastic_strain``, the accumulated
    equivalent plastic strain sum of sqrt(2/3 d eps_p : d eps_p) [-].

    ``opening`` (static; `MohrCoulomb` sets it for a cohesionless material with an
    ``opening_strain``): the opening state of a cohesionless point that loses contact, read where
    the particle's cohesion is 0 (a cohesive point keeps the plain return).  Two more state
    variables, not saved with the fields: ``opening`` [-], the point's loosening, and ``open``
    (1 or 0).  The loosening is the volumetric strain the point has taken stress-free: the
    plastic dilation of each return to the stress-free apex, added up over the whole run (the
    compression of a stressed point is elastic and does not densify it), and, while the point is
    open, each volumetric increment tr(grad du); it is thus about ln(V / V0) less the elastic
    strain.  Beyond the parameter opening_strain [-] the point is open: it carries no stress, and
    it regains stress only when compressed back to that loosest state (loosening <=
    opening_strain), from zero stress by the part of that step's increment beyond re-contact.  No
    point carries stress at a volume beyond about exp(opening_strain) times its initial one.
    Without it a point at a flow's free surface or thrown off its front swells stress-free at each
    step that pulls it and is stiff again at each that pushes it, so its volume ratchets up, and
    it carries stress with the mass of its initial volume spread over the swollen one: a stiffer
    point than the stable step allows.
    """

    cutoff: bool = False
    opening: bool = False
    geometries = ("plane_strain", "axisymmetric")  # reads the hoop strain grad_du[2, 2] (`jmpm.laws.base`)
    state_variables = (
        StateVariable("plastic_strain", "-", (4,), description="accumulated plastic strain (xx, yy, xy, zz)"),
        StateVariable("eq_plastic_strain", "-", description="accumulated equivalent plastic strain"),
    )

    @property
    def param_names(self):
        base = ("E", "nu", "cohesion", "friction_angle", "dilation_angle")
        return base + (("tension_cutoff",) if self.cutoff else ()) + (("opening_strain",) if self.opening else ())

    def k0(self, params):
        """K0 of the geostatic start: Jaky's 1 - sin(phi') (normally consolidated soil; 1 for Tresca)."""
        return 1.0 - jnp.sin(jnp.deg2rad(params.friction_angle))

    def init_state(self, params, n_p: int, dtype) -> dict:
        state = {"plastic_strain": jnp.zeros((n_p, 4), dtype), "eq_plastic_strain": jnp.zeros((n_p,), dtype)}
        if self.opening:
            state.update(opening=jnp.zeros((n_p,), dtype), open=jnp.zeros((n_p,), dtype))
        return state

    def planes(self, params):
        """(a (m, 3), b (m, 3), r (m,)): the yield planes a . s <= r in the sorted principal frame
        and their flow directions b."""
        phi = jnp.deg2rad(params.friction_angle)
        psi = jnp.deg2rad(params.dilation_angle)
        sp, cp, sq = jnp.sin(phi), jnp.cos(phi), jnp.sin(psi)
        a, b, r = [], [], []
        for i, j in _MC_PAIRS:
            ei, ej = np.eye(3)[i], np.eye(3)[j]
            a.append((1 + sp) * ei - (1 - sp) * ej)
            b.append((1 + sq) * ei - (1 - sq) * ej)
            r.append(2 * params.cohesion * cp)
        if self.cutoff:
            for i in range(3):
                a.append(jnp.asarray(np.eye(3)[i]) * jnp.ones_like(sp))
                b.append(jnp.asarray(np.eye(3)[i]) * jnp.ones_like(sp))
                r.append(params.tension_cutoff * jnp.ones_like(sp))
        return jnp.stack(a), jnp.stack(b), jnp.stack(r)

    def return_map(self, params, trial):
        """The stress (4,) and the plastic strain increment (4,) of a trial stress (4,)."""
        lam, mu = lame(params.E, params.nu)
        s_a, s_b, c2, s2, szz = principal(trial)
        s, pos = _sort3(s_a, s_b, szz)
        a, b, r = self.planes(params)
        f_trial = a @ s - r
        D = lam * jnp.ones((3, 3), s.dtype) + 2 * mu * jnp.eye(3, dtype=s.dtype)
        Db = b @ D  # (m, 3): D b_j (D symmetric)
        sets = _active_sets(a.shape[0])  # (n_sets, 3), static
        used = jnp.asarray(sets >= 0)
        idx = np.maximum(sets, 0)
        A, DB, F = a[idx], Db[idx], f_trial[idx]  # (n_sets, 3, 3), (n_sets, 3, 3), (n_sets, 3)
        K = jnp.einsum("nik,njk->nij", A, DB) / params.E  # dimensionless
        pair = used[:, :, None] & used[:, None, :]
        K = jnp.where(pair, K, jnp.eye(3, dtype=s.dtype)[None])
        adj, det = _adjugate3(K)
        singular = jnp.abs(det) < 1e-9
        det = jnp.where(singular, 1.0, det)
        dlam = jnp.einsum("nij,nj->ni", adj, jnp.where(used, F, 0.0)) / det[:, None] / params.E  # (n_sets, 3)
        dlam = jnp.where(used, dlam, 0.0)
        s_new = s[None, :] - jnp.einsum("nj,njk->nk", dlam, DB)  # (n_sets, 3)
        f_new = s_new @ a.T - r[None, :]  # (n_sets, m)
        # the return keeps the order of the principal stresses (isotropy): a set whose stress leaves
        # the trial's sextant is not the solution
        unsorted = jnp.maximum(s_new[:, 1] - s_new[:, 0], s_new[:, 2] - s_new[:, 1])
        scale = params.cohesion + jnp.max(jnp.abs(s)) + 1e-12 * params.E
        score = jnp.maximum(jnp.maximum(jnp.max(f_new, axis=1), jnp.max(-dlam * params.E, axis=1)), unsorted) / scale
        score = jnp.where(singular, jnp.inf, score)
        flow = jnp.einsum("nj,njk->nk", dlam, b[idx])  # (n_sets, 3) plastic strain increments
        # the apex c cot(phi) (phi > 0) where no set satisfies the conditions: with non-associated flow
        # the regions of the plane and edge returns leave a gap beyond the apex (psi = 0: no plastic
        # volume change at all, the apex cannot be reached by the flow rule); the plastic strain
        # takes what the elastic one cannot (Clausen et al. 2007)
        apex = jnp.full((3,), params.cohesion / jnp.tan(jnp.deg2rad(jnp.maximum(params.friction_angle, 1e-6))), s.dtype)
        apex_flow = (s - apex - lam / (3 * lam + 2 * mu) * jnp.sum(s - apex)) / (2 * mu)  # D^-1 (s - apex)
        apex_ok = params.friction_angle > 0
        s_new = jnp.concatenate([s_new, apex[None]])
        flow = jnp.concatenate([flow, apex_flow[None]])
        score = jnp.concatenate([score, jnp.where(apex_ok, 1e-8, jnp.inf)[None]])
        best = jnp.argmin(score)
        plastic = jnp.max(f_trial) > 0
        s_out = jnp.where(plastic, s_new[best], s)
        deps = jnp.where(plastic, flow[best], 0.0)
        # back to (xx, yy, xy, zz): the sorted slots of a, b and zz
        # (an elastic trial is returned as it is: its principal round trip has no tangent in the
        # deviatoric directions at an isotropic stress, where the directions are undefined)
        sigma = jnp.where(plastic, _from_principal(s_out[pos[0]], s_out[pos[1]], c2, s2, s_out[pos[2]]), trial)
        e_a, e_b, e_zz = deps[pos[0]], deps[pos[1]], deps[pos[2]]
        m, d = 0.5 * (e_a + e_b), 0.5 * (e_a - e_b)
        deps4 = jnp.stack([m + d * c2, m - d * c2, d * s2, e_zz])
        return sigma, deps4

    def update(self, params, state, sigma, grad_du, dt):
        if self.opening:
            return self._update_opening(params, state, sigma, grad_du)
        trial = sigma + elastic_increment(params.E, params.nu, grad_du)
        sigma_new, deps = self.return_map(params, trial)
        return {**state, **_plastic_state(state, deps)}, sigma_new

    def _update_opening(self, params, state, sigma, grad_du):
        """`update` with the opening state (class docstring)."""
        dv = grad_du[0, 0] + grad_du[1, 1]
        if grad_du.shape[-1] == 3:  # axisymmetry: the hoop strain is volume too
            dv = dv + grad_du[2, 2]
        cohesionless = params.cohesion <= 0
        limit = params.opening_strain
        was_open = cohesionless & (state["open"] > 0)
        gap = state["opening"] + dv - limit  # an open point's volumetric strain beyond the loosest state
        stays_open = was_open & (gap > 0)
        # re-contact within the step: the fraction -gap / -dv of the increment acts from zero stress
        beyond = jnp.clip(-gap / jnp.where(dv < 0, -dv, 1.0), 0.0, 1.0)
        start = jnp.where(was_open, 0.0, sigma)
        trial = start + elastic_increment(params.E, params.nu, jnp.where(was_open, beyond, 1.0) * grad_du)
        sigma_new, deps = self.return_map(params, trial)
        # plastic dilation at the stress-free apex loosens the point; a stressed point does not densify
        # (its compression is elastic): the loosening only grows until the point opens
        dilation = deps[0] + deps[1] + deps[3]
        freed = cohesionless & (jnp.max(jnp.abs(sigma_new)) <= 1e-9 * jnp.max(jnp.abs(trial))) & (dilation > 0)
        closed_at = jnp.where(was_open, limit, state["opening"])  # re-contact: at the loosest state
        loose = jnp.where(cohesionless, closed_at + jnp.where(freed, dilation, 0.0), 0.0)
        opens = loose > limit
        opening = jnp.where(stays_open, state["opening"] + dv, loose)
        deps = jnp.where(stays_open, 0.0, deps)
        sigma_new = jnp.where(stays_open, 0.0, sigma_new)
        new = {"opening": opening, "open": (stays_open | opens).astype(opening.dtype)}
        return {**state, **_plastic_state(state, deps), **new}, sigma_new


def _plastic_state(state, deps):
    """The plastic strain (4,) and equivalent plastic strain after the increment deps (4,) [-]."""
    norm2 = deps[0] ** 2 + deps[1] ** 2 + 2 * deps[2] ** 2 + deps[3] ** 2
    eq = jnp.sqrt(jnp.where(norm2 > 0, 2.0 / 3.0 * norm2, 1.0)) * (norm2 > 0)
    return {"plastic_strain": state["plastic_strain"] + deps, "eq_plastic_strain": state["eq_plastic_strain"] + eq}


@register("mohr_coulomb", law=MohrCoulombLaw)
@dataclass(frozen=True)
class MohrCoulomb(Material):
    """Elastic-perfectly plastic Mohr-Coulomb soil skeleton (plane strain), saturated with water.

    The elastic part and the two-phase values are those of `jmpm.Material`; the strength is in
    effective stress.

    Args:
        E [kPa], nu [-], rho [Mg/m3], k [m/s], porosity [-], Kf [kPa], rho_w [Mg/m3]: as `jmpm.Material`.
        cohesion: c' [kPa], >= 0.
        friction_angle: phi' [degrees], 0 <= phi' < 90; 0 is Tresca (undrained strength s_u = c).
        dilation_angle: psi [degrees], 0 <= psi <= phi' (psi = phi': associated flow).
        tension_cutoff: None (the default: the Mohr-Coulomb apex c cot(phi) is the only limit in
            tension, none for Tresca) or the largest principal effective stress t [kPa], >= 0
            (tension positive).
        opening_strain: the loosening [-], >= 0, beyond which a point of a cohesionless material
            (c' = 0) opens (`MohrCoulombLaw`, the opening state): the volumetric strain it has
            taken stress-free, about ln(V / V0); open, it carries no stress until compressed
            back to that loosest state.  The default, 2 (a volume about e^2 = 7.4 times the
            initial one), is far looser than a granular packing: a flow whose points stay in
            contact does not reach it, while a point thrown clear of it does.  None (or inf, as
            scene files write it): no opening state, the plain law.  A cohesive material
            (c' > 0) has the plain law whatever the value.
    """

    cohesion: float = parameter(10.0, "kPa", "cohesion c'", lower=0.0)
    friction_angle: float = parameter(30.0, "degrees", "friction angle phi'", lower=0.0, upper=90.0)
    dilation_angle: float = parameter(0.0, "degrees", "dilation angle psi", lower=0.0)
    tension_cutoff: float | None = parameter(None, "kPa", "largest principal effective stress (tension positive)",
                                             lower=0.0, optional=True)

    opening_strain: float | None = parameter(2.0, "-", "loosening at the stress-free apex beyond which a "
                                             "cohesionless point opens", lower=0.0, optional=True, infinite=True)

    @classmethod
    def check_rules(cls, values: dict, prefix: str = "") -> None:
        """psi <= phi', and some strength (c' > 0 or phi' > 0)."""
        phi, psi = values["friction_angle"], values["dilation_angle"]
        require(psi <= phi, f"{prefix}dilation_angle must be in [0, friction_angle = {phi}] degrees, got {psi}")
        require(values["cohesion"] > 0 or phi > 0, f"{prefix}cohesion and friction_angle are both 0: the soil has no strength")

    @property
    def law(self):
        """`MohrCoulombLaw` (with the tension cutoff planes when ``tension_cutoff`` is given, and the
        opening state for a cohesionless material, c' = 0, with an ``opening_strain``)."""
        opening = self.cohesion == 0 and self.opening_strain is not None
        return MohrCoulombLaw(cutoff=self.tension_cutoff is not None, opening=opening)


__all__ = ["MohrCoulomb", "MohrCoulombLaw", "principal"]
