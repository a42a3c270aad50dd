"""Small-strain elasto-plastic finite elements: the independent reference for collapse loads.

Plane strain, quadratic (P2, six-node) triangles assembled with scikit-fem's basis, three Gauss
points per triangle; an elastic-perfectly plastic Mohr-Coulomb soil (Tresca: friction angle 0)
with the implicit return mapping in principal stresses (return to the main plane, to either edge
or to the apex, chosen as in de Souza Neto, Peric & Owen, *Computational Methods for Plasticity*,
2008, box 8.4) and its consistent tangent; a global Newton method under prescribed displacement
increments (the rigid footing) or load increments (gravity).  Numpy and scipy only: no JAX.

Sign convention: tension positive; stresses [kPa], lengths [m], forces per metre of the plane
[kN/m], unit weights [kN/m^3].  Strain and stress vectors are [xx, yy, zz, xy] with the shear
strain the engineering one (gamma_xy = 2 eps_xy); zz is out of plane (eps_zz = 0: plane strain;
sigma_zz follows from the return).

Volumetric locking: a perfectly plastic, isochoric (Tresca) or dilatant flow constrains the
volume change at every Gauss point; with three points per P2 triangle that constraint count is
close to the displacement count, and the mesh can lock (a collapse load too high).  By default
the volumetric strain is replaced by its mean over the triangle (B-bar, Hughes 1980), i.e. a P2
displacement with a piecewise-constant pressure, an inf-sup stable pair: ``bbar=False`` keeps
the plain P2 strain.

Public entry points: `MohrCoulombSoil`, `return_mapping` (many material points at once), `Model`
(the P2 arrays and assembly), `newton` (equilibrium under prescribed displacements and loads) and
`gravity_load` (self-weight by load control); `jmpm.fem.footing` and `jmpm.fem.slope` build the
footing and the slope problems on them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from skfem import Basis, ElementTriP2, MeshTri

DEBUG = False  # print Newton's residuals and yield regions per iteration
SQ2 = math.sqrt(2.0)
_MANDEL = np.array([1.0, 1.0, 1.0, SQ2])  # Voigt (engineering shear) stress -> Mandel


@dataclasses.dataclass(frozen=True)
class MohrCoulombSoil:
    """An elastic-perfectly plastic Mohr-Coulomb soil (Tresca where ``friction_angle = 0``).

    E: Young's modulus [kPa]; nu: Poisson's ratio [-]; cohesion [kPa] (math.inf: a linear
    elastic soil); friction_angle and
    dilation_angle [degrees] (dilation None: associated, equal to the friction angle);
    unit_weight [kN/m^3] (0: weightless).
    """

    E: float
    nu: float
    cohesion: float
    friction_angle: float = 0.0
    dilation_angle: float | None = None
    unit_weight: float = 0.0

    @property
    def lame(self) -> tuple[float, float]:
        """(lambda, mu) [kPa]."""
        mu = self.E / (2.0 * (1.0 + self.nu))
        return self.E * self.nu / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu)), mu

    @property
    def psi(self) -> float:
        """The dilation angle in use [degrees]."""
        return self.friction_angle if self.dilation_angle is None else self.dilation_angle

    def reduced(self, factor: float) -> MohrCoulombSoil:
        """The soil with its strength divided by `factor`: c / F, tan(phi) / F and the dilation
        angle not above the reduced friction angle (strength reduction, Griffiths & Lane 1999)."""
        phi = math.degrees(math.atan(math.tan(math.radians(self.friction_angle)) / factor))
        return dataclasses.replace(self, cohesion=self.cohesion / factor, friction_angle=phi,
                                   dilation_angle=min(self.psi, phi))


def elastic_matrix(soil: MohrCoulombSoil) -> np.ndarray:
    """(4, 4) plane-strain elastic stiffness [kPa] on [xx, yy, zz, gamma_xy]."""
    lam, mu = soil.lame
    D = np.full((4, 4), 0.0)
    D[:3, :3] = lam
    D[[0, 1, 2], [0, 1, 2]] += 2.0 * mu
    D[3, 3] = mu
    return D


def _principal(stress):
    """Principal values (n, 3), unsorted [in-plane major, in-plane minor, zz], and their
    eigenprojections as Mandel vectors (n, 3, 4) of a Voigt stress array (n, 4)."""
    sxx, syy, szz, sxy = stress.T
    m, d = 0.5 * (sxx + syy), 0.5 * (sxx - syy)
    r = np.hypot(d, sxy)
    th = 0.5 * np.arctan2(sxy, d)
    c, s = np.cos(th), np.sin(th)
    vecs = np.zeros((len(stress), 3, 4))
    vecs[:, 0] = np.stack([c * c, s * s, 0 * c, SQ2 * c * s], 1)
    vecs[:, 1] = np.stack([s * s, c * c, 0 * c, -SQ2 * c * s], 1)
    vecs[:, 2, 2] = 1.0
    return np.stack([m + r, m - r, szz], 1), vecs


def _planes(soil, edge):
    """(N_f, N_g): the yield and flow normals (3, k) in sorted principal space of the main plane
    (sigma_1 - sigma_3; k = 1), or of the main plane and the second plane of the edge where
    sigma_2 = sigma_3 ("right": the plane of sigma_1 - sigma_2) or sigma_1 = sigma_2 ("left": the
    plane of sigma_2 - sigma_3), de Souza Neto et al.'s right and left corners."""
    sf, sg = math.sin(math.radians(soil.friction_angle)), math.sin(math.radians(soil.psi))
    nf, ng = [[1 + sf, 0, -(1 - sf)]], [[1 + sg, 0, -(1 - sg)]]
    if edge == "right":
        nf, ng = nf + [[1 + sf, -(1 - sf), 0]], ng + [[1 + sg, -(1 - sg), 0]]
    elif edge == "left":
        nf, ng = nf + [[0, 1 + sf, -(1 - sf)]], ng + [[0, 1 + sg, -(1 - sg)]]
    return np.array(nf).T, np.array(ng).T


def _plane_return(s, soil, Dp, edge):
    """Return of sorted trial principal stresses s (n, 3) onto the main plane or an edge (a
    closest-point projection in the elastic metric; linear since the soil is perfectly plastic):
    the stresses (n, 3), the multipliers (n, k) and the constant tangent d sigma / d eps (3, 3)."""
    Nf, Ng = _planes(soil, edge)
    k = 2.0 * soil.cohesion * math.cos(math.radians(soil.friction_angle))
    DNg = Dp @ Ng
    Ainv = np.linalg.inv(Nf.T @ DNg)
    dgam = (s @ Nf - k) @ Ainv.T
    return s - dgam @ DNg.T, dgam, Dp - DNg @ Ainv @ Nf.T @ Dp


def _principal_return(s, soil):
    """Return mapping of sorted (descending) trial principal stresses s (n, 3) [kPa]: the returned
    stresses (n, 3), the tangent d sigma_i / d eps_j (n, 3, 3) in principal space and the region
    (n,) (0 elastic, 1 main plane, 2 right edge, 3 left edge, 4 apex)."""
    lam, mu = soil.lame
    Dp = lam * np.ones((3, 3)) + 2.0 * mu * np.eye(3)
    phi = math.radians(soil.friction_angle)
    sg = math.sin(math.radians(soil.psi))
    tol = 1e-12 * (np.abs(s).max(1) + soil.cohesion + soil.E * 1e-6)
    Nf, _ = _planes(soil, None)
    f = s @ Nf[:, 0] - 2.0 * soil.cohesion * math.cos(phi)
    sig, C = s.copy(), np.broadcast_to(Dp, (len(s), 3, 3)).copy()
    region = np.where(f > tol, 4, 0)

    def ordered(x):
        return (x[:, 0] >= x[:, 1] - tol) & (x[:, 1] >= x[:, 2] - tol)

    x, _, Cm = _plane_return(s, soil, Dp, None)
    hit = (region == 4) & ordered(x)
    sig[hit], C[hit], region[hit] = x[hit], Cm, 1
    right = (1 - sg) * s[:, 0] - 2 * s[:, 1] + (1 + sg) * s[:, 2] > 0
    for edge, side, code in (("right", right, 2), ("left", ~right, 3)):
        x, dgam, Ce = _plane_return(s, soil, Dp, edge)
        hit = (region == 4) & side & ordered(x) & np.all(dgam >= -tol[:, None] / mu, 1)
        if phi == 0.0:  # Tresca has no apex: an edge return is the answer
            hit = (region == 4) & side
        sig[hit], C[hit], region[hit] = x[hit], Ce, code
    apex = region == 4
    sig[apex], C[apex] = soil.cohesion / math.tan(phi) if phi > 0 else 0.0, 0.0
    return sig, C, region


def return_mapping(strain_e, soil: MohrCoulombSoil):
    """Implicit Mohr-Coulomb return mapping of trial elastic strains at many points.

    strain_e: (n, 4) trial elastic strains [xx, yy, zz, gamma_xy] [-].  Returns the stress (n, 4)
    [kPa] on or inside the yield surface, the consistent tangent d stress / d strain (n, 4, 4)
    [kPa] and the region (n,) (0 elastic, 1 main plane, 2 and 3 the edges, 4 the apex).

    The return acts on the principal values of the elastic trial stress (isotropic elasticity keeps
    the eigenvectors); the tangent is that of the principal return composed with the derivative of
    the eigenprojections (de Souza Neto et al. 2008, eq. A.46): the in-plane pair rotates with the
    factor (sigma_a - sigma_b) / (eps_a - eps_b), its limit C_aa - C_ab where they coincide.
    """
    strain_e = np.atleast_2d(np.asarray(strain_e, float))
    n = len(strain_e)
    if math.isinf(soil.cohesion):  # no yield surface: a linear elastic soil
        De = elastic_matrix(soil)
        return strain_e @ De.T, np.broadcast_to(De, (n, 4, 4)).copy(), np.zeros(n, int)
    _, mu = soil.lame
    vals, vecs = _principal(strain_e @ elastic_matrix(soil).T)
    order = np.argsort(-vals, axis=1, kind="stable")
    sig_s, C_s, region = _principal_return(np.take_along_axis(vals, order, 1), soil)
    inv = np.argsort(order, axis=1)
    sig = np.take_along_axis(sig_s, inv, 1)
    C = C_s[np.arange(n)[:, None, None], inv[:, :, None], inv[:, None, :]]
    D = np.matmul(vecs.transpose(0, 2, 1), np.matmul(C, vecs))
    gap = vals[:, 0] - vals[:, 1]
    close = np.abs(gap) <= 1e-9 * (np.abs(vals).max(1) + soil.E * 1e-9)
    spin = np.where(close, C[:, 0, 0] - C[:, 0, 1], 2.0 * mu * (sig[:, 0] - sig[:, 1]) / np.where(close, 1.0, gap))
    P = np.diag([1.0, 1.0, 0.0, 1.0]) - np.einsum("nk,nl->nkl", vecs[:, 0], vecs[:, 0]) \
        - np.einsum("nk,nl->nkl", vecs[:, 1], vecs[:, 1])
    D += spin[:, None, None] * P
    stress = np.einsum("ni,nik->nk", sig, vecs) / _MANDEL
    return stress, D / _MANDEL[:, None] / _MANDEL[None, :], region


class Model:
    """P2 triangles on `mesh`: strain-displacement arrays, assembly and the material state.

    Dofs are numbered 2 * node + component over scikit-fem's P2 nodes (`x`: (N, 2) [m]).

    axisymmetric: x is the radius r >= 0 and y the axis's direction; every form is per radian (the
    measure `dx` is r dA [m3/rad], forces [kN/rad]) and the strain's zz entry is the hoop strain
    u_r / r (zero in plane strain).  Gauss points are interior, so r > 0 at each; a node on the axis
    must have u_r = 0 (the caller's support).  B-bar's volumetric mean is then the r-weighted mean
    over the triangle of the whole volumetric strain, hoop strain included.
    """

    def __init__(self, mesh: MeshTri, bbar: bool = True, axisymmetric: bool = False):
        basis = Basis(mesh, ElementTriP2(), intorder=2)
        grad = np.stack([basis.basis[i][0].grad for i in range(6)], -1)  # (2, nel, nq, 6)
        self.value = np.stack([np.asarray(basis.basis[i][0]) for i in range(6)], -1)  # (nel, nq, 6)
        nel, nq = basis.dx.shape
        B = np.zeros((nel, nq, 4, 12))
        B[:, :, 0, 0::2], B[:, :, 1, 1::2] = grad[0], grad[1]
        B[:, :, 3, 0::2], B[:, :, 3, 1::2] = grad[1], grad[0]
        dx = basis.dx
        if axisymmetric:
            r = basis.mapping.F(basis.X)[0]  # (nel, nq) the Gauss points' radii [m]
            if np.any(r <= 0):
                raise ValueError("an axisymmetric mesh must lie in r = x >= 0 (a Gauss point is at r <= 0)")
            B[:, :, 2, 0::2] = self.value / r[:, :, None]
            dx = dx * r
        if bbar:  # the volumetric strain replaced by its mean over the triangle: the in-plane one (eps_zz = 0),
            # or with the hoop strain in it (axisymmetric), each normal strain taking its share
            n = 3 if axisymmetric else 2
            vol = B[:, :, 0] + B[:, :, 1]
            if axisymmetric:
                vol = vol + B[:, :, 2]
            mean = np.einsum("eqj,eq->ej", vol, dx) / dx.sum(1)[:, None]
            B[:, :, :n] += (mean[:, None, :] - vol)[:, :, None, :] / float(n)
        self.B, self.dx, self.mesh, self.axisymmetric = B, dx, mesh, axisymmetric
        self.bbar = bbar
        self.grad = grad  # (2, nel, nq, 6) the basis gradients [1/m] (`jmpm.fem.updated`'s displacement gradient)
        self.radius = r if axisymmetric else None  # (nel, nq) the Gauss points' radii [m]
        self.x = basis.doflocs.T
        self.ndof = 2 * basis.N
        self.gdofs = (2 * basis.element_dofs.T[:, :, None] + np.arange(2)).reshape(nel, 12)
        rows = np.repeat(self.gdofs, 12, axis=1).ravel()
        cols = np.tile(self.gdofs, (1, 12)).ravel()
        lin, self._scatter = np.unique(rows.astype(np.int64) * self.ndof + cols, return_inverse=True)
        self._rc = (lin // self.ndof, lin % self.ndof)

    def strain(self, u):
        """(nel, nq, 4) strains of the displacement u (ndof,) [m]."""
        return np.einsum("eqkj,ej->eqk", self.B, u[self.gdofs])

    def internal(self, stress):
        """(ndof,) internal nodal forces [kN/m; kN/rad in axisymmetry] of the stress (nel, nq, 4)
        [kPa]: B^T stress integrated, the transpose of `strain` (so `stiffness` is its derivative)."""
        fe = np.einsum("eqkj,eqk,eq->ej", self.B, stress, self.dx)
        return np.bincount(self.gdofs.ravel(), fe.ravel(), self.ndof)

    def stiffness(self, D, right=None):
        """Sparse (ndof, ndof) tangent [kN/m (kN/rad) per m] of the material tangents D (nel, nq, 4, 4):
        the integral of B^T D B; with `right` (nel, nq, m, 12), a map of the dofs to m kinematic
        quantities, that of B^T D right for tangents D (nel, nq, 4, m) (`jmpm.fem.updated`)."""
        DB = np.matmul(D, (self.B if right is None else right) * self.dx[:, :, None, None])
        Ke = np.matmul(self.B.transpose(0, 1, 3, 2), DB).sum(1)
        data = np.bincount(self._scatter, Ke.ravel(), len(self._rc[0]))
        return sp.csr_matrix((data, self._rc), shape=(self.ndof, self.ndof))

    def weight(self, unit_weight):
        """(ndof,) nodal forces [kN/m; kN/rad in axisymmetry] of the body's own weight
        (unit_weight [kN/m^3], down)."""
        fe = np.einsum("eqi,eq->ei", self.value, self.dx) * -unit_weight
        return np.bincount(self.gdofs[:, 1::2].ravel(), fe.ravel(), self.ndof)

    def state(self, u, eps_p, soil):
        """Stress, tangent and region at every Gauss point for the displacement u, given the
        plastic strain eps_p (nel, nq, 4) of the last converged state."""
        shape = eps_p.shape
        stress, D, region = return_mapping((self.strain(u) - eps_p).reshape(-1, 4), soil)
        return stress.reshape(shape), D.reshape(shape + (4,)), region.reshape(shape[:2])


@dataclasses.dataclass
class State:
    """A converged state: displacement (ndof,) [m], plastic strain and stress (nel, nq, 4)."""

    u: np.ndarray
    eps_p: np.ndarray
    stress: np.ndarray
    D: np.ndarray


def initial_state(model, soil):
    nel, nq = model.dx.shape
    D = np.broadcast_to(elastic_matrix(soil), (nel, nq, 4, 4)).copy()
    return State(np.zeros(model.ndof), np.zeros((nel, nq, 4)), np.zeros((nel, nq, 4)), D)


def solve_tangent(K, rhs, K_el):
    """K^-1 rhs on the free dofs.  The tangent of a fully plastic mechanism is singular: 1e-10 of
    the elastic stiffness's diagonal is added, so that the step is finite (its length is the line
    search's) and the LU in symmetric mode (ordering of K + K^T, no pivoting: the fill is 4x lower
    than with partial pivoting) meets no zero pivot; SuperLU's partial pivoting where the symmetric
    solve still fails or leaves a residual above 1e-8 (a strongly non-associated tangent)."""
    K = (K + sp.diags(1e-10 * K_el.diagonal())).tocsc()
    try:
        du = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True)).solve(rhs)
        if np.all(np.isfinite(du)) and np.linalg.norm(K @ du - rhs) <= 1e-8 * np.linalg.norm(rhs):
            return du
    except RuntimeError:  # a zero pivot
        pass
    return spla.splu(K, permc_spec="COLAMD").solve(rhs)


def line_search(evaluate, du, g0, tries=8):
    """Step length a along du where the residual's component along du, g(a) = r(u + a du) . du,
    has fallen to half of g(0) = g0 < 0 in size (Crisfield's line search; for associated flow g is
    the derivative of the convex incremental energy, so the root is bracketed by [0, 1] whenever
    g(1) > 0): a = 1 if that already holds, else regula falsi (Illinois) on [0, 1].  Returns
    (a, the evaluated state at a)."""
    a_lo, g_lo, a_hi = 0.0, g0, 1.0
    out = evaluate(1.0)
    g_hi = out[0]
    if g_hi <= 0.0 or abs(g_hi) <= 0.5 * abs(g0):
        return 1.0, out
    side, a = 0, 1.0
    for _ in range(tries):
        if not g_hi > g_lo:  # no bracket left to shrink (equal values)
            break
        a = a_hi - g_hi * (a_hi - a_lo) / (g_hi - g_lo)
        out = evaluate(a)
        g = out[0]
        if abs(g) <= 0.5 * abs(g0):
            break
        if g > 0:
            a_hi, g_hi = a, g
            g_lo = 0.5 * g_lo if side == 1 else g_lo
            side = 1
        else:
            a_lo, g_lo = a, g
            g_hi = 0.5 * g_hi if side == -1 else g_hi
            side = -1
    return a, out


def newton(model, soil, state, fixed, u_fixed, f_ext, tol=1e-9, maxit=40):
    """Newton iterations from the converged `state` to equilibrium with the prescribed values
    u_fixed on the dofs `fixed` (bool mask) and the external forces f_ext [kN/m].  The first
    iteration carries the prescribed increment through the converged tangent; every Newton step
    goes through `line_search` (near collapse the consistent tangent of a perfectly plastic zone
    is singular in the mechanism's direction, and a full step would jump across yield regions).
    Converged where the free dofs' residual is below `tol` times the larger of the external and
    reaction forces.  Returns (the new state, or None where it does not converge; iterations)."""
    free = ~fixed
    K_el = model.stiffness(np.broadcast_to(elastic_matrix(soil), state.D.shape))[free][:, free]
    du_fixed = np.where(fixed, u_fixed - state.u, 0.0)
    K = model.stiffness(state.D)
    fint0 = model.internal(state.stress)
    r = (fint0 - f_ext + K @ du_fixed)[free]
    u = np.where(fixed, u_fixed, state.u)
    ref = max(np.linalg.norm(f_ext), np.linalg.norm(fint0[fixed] + (K @ du_fixed)[fixed]), 1e-30)
    for it in range(1, maxit + 1):
        du = solve_tangent(K[free][:, free], -r, K_el)

        def evaluate(a, u=u, du=du):
            trial = u.copy()
            trial[free] += a * du
            stress, D, region = model.state(trial, state.eps_p, soil)
            r_a = (model.internal(stress) - f_ext)[free]
            return float(r_a @ du), trial, stress, D, r_a, region

        _, (_, u, stress, D, r, region) = line_search(evaluate, du, float(r @ du))
        norm = np.linalg.norm(r)
        if DEBUG:
            print(it, f"{norm / ref:.1e}", np.bincount(region.ravel(), minlength=5))
        if norm <= tol * ref:
            eps_e = np.linalg.solve(elastic_matrix(soil), stress.reshape(-1, 4).T).T.reshape(stress.shape)
            return State(u, model.strain(u) - eps_e, stress, D), it
        if not (np.isfinite(norm) and norm < 1e6 * ref):
            return None, it
        K = model.stiffness(D)
    return None, maxit


def gravity_load(model, soil, state, fixed, f_weight, steps=(0.25, 0.5, 0.75, 1.0), min_step=1e-3):
    """Load control: the weight f_weight [kN/m] applied by the factors `steps`, each increment
    halved where Newton fails, down to `min_step`.  Returns the state at the full weight, or None
    where the body cannot carry it (its collapse load factor is below 1)."""
    lam, k = 0.0, 0
    dlam = steps[0]
    while lam < 1.0 - 1e-12:
        target = min(1.0, lam + dlam)
        new, its = newton(model, soil, state, fixed, state.u, target * f_weight)
        if new is None:
            dlam *= 0.5
            if dlam < min_step:
                return None
            continue
        state, lam = new, target
        k += 1
        if k < len(steps):
            dlam = max(dlam, steps[k] - lam)
        elif its <= 6:
            dlam *= 1.5
    return state
