"""Small-strain elasto-plastic finite elements: the independent reference for collapse loads.

Plane strain, quadratic (P2, six-node) triangles assembled with scikit-fem's basis, three Gauss
points per triangle; an elastic-perfectly plastic Mohr-Coulomb soil (Tresca: friction angle 0)
with the implicit return mapping in principal stresses (return to the main plane, to either edge
or to the apex, chosen as in de Souza Neto, Peric & Owen, *Computational Methods for Plasticity*,
2008, box 8.4) and its consistent tangent; a global Newton method under prescribed displacement
increments (the rigid footing) or load increments (gravity).  Numpy and scipy only: no JAX.

Sign convention: tension positive; stresses [kPa], lengths [m], forces per metre of the plane
[kN/m], unit weights [kN/m^3].  Strain and stress vectors are [xx, yy, zz, xy] with the shear
strain the engineering one (gamma_xy = 2 eps_xy); zz is out of plane (eps_zz = 0 unless the mean
dilatation below puts it there).

Volumetric locking: a perfectly plastic, isochoric (Tresca) or dilatant flow constrains the
volume change at every Gauss point; with three points per P2 triangle that constraint count is
close to the displacement count and the collapse load converges slowly from above.  By default
the volumetric strain is replaced by its mean over the triangle (B-bar, Hughes 1980), i.e. a P2
displacement with a piecewise-constant pressure, an inf-sup stable pair: ``bbar=False`` keeps
the plain P2 strain.

Public entry points: `return_mapping` (one material point), `strip_footing` (a rigid strip footing
pushed into a layer: the load-settlement curve and its collapse load) and
`slope_factor_of_safety` (strength reduction with bisection on the factor).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from skfem import Basis, ElementTriP2, MeshTri

DEBUG = False
SQ2 = math.sqrt(2.0)
_MANDEL = np.array([1.0, 1.0, 1.0, SQ2])  # Voigt (engineering shear) stress -> Mandel


@dataclasses.dataclass(frozen=True)
class MohrCoulombSoil:
    """An elastic-perfectly plastic Mohr-Coulomb soil (Tresca where ``friction_angle = 0``).

    E: Young's modulus [kPa]; nu: Poisson's ratio [-]; cohesion [kPa]; friction_angle and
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
    (k = 1), or of the main plane and the right ("right") or left ("left") edge's second plane."""
    sf, sg = math.sin(math.radians(soil.friction_angle)), math.sin(math.radians(soil.psi))
    nf, ng = [[1 + sf, 0, -(1 - sf)]], [[1 + sg, 0, -(1 - sg)]]
    if edge == "right":
        nf, ng = nf + [[0, 1 + sf, -(1 - sf)]], ng + [[0, 1 + sg, -(1 - sg)]]
    elif edge == "left":
        nf, ng = nf + [[1 + sf, -(1 - sf), 0]], ng + [[1 + sg, -(1 - sg), 0]]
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


class _Model:
    """P2 triangles on `mesh`: strain-displacement arrays, assembly and the material state.

    Dofs are numbered 2 * node + component over scikit-fem's P2 nodes (`x`: (N, 2) [m]).
    """

    def __init__(self, mesh: MeshTri, bbar: bool = True):
        basis = Basis(mesh, ElementTriP2(), intorder=2)
        grad = np.stack([basis.basis[i][0].grad for i in range(6)], -1)  # (2, nel, nq, 6)
        self.value = np.stack([basis.basis[i][0].value for i in range(6)], -1)  # (nel, nq, 6)
        nel, nq = basis.dx.shape
        B = np.zeros((nel, nq, 4, 12))
        B[:, :, 0, 0::2], B[:, :, 1, 1::2] = grad[0], grad[1]
        B[:, :, 3, 0::2], B[:, :, 3, 1::2] = grad[1], grad[0]
        if bbar:  # the in-plane volumetric strain replaced by its mean over the triangle; eps_zz = 0
            vol = B[:, :, 0] + B[:, :, 1]
            mean = np.einsum("eqj,eq->ej", vol, basis.dx) / basis.dx.sum(1)[:, None]
            B[:, :, :2] += (mean[:, None, :] - vol)[:, :, None, :] / 2.0
        self.B, self.dx, self.mesh = B, basis.dx, mesh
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
        """(ndof,) internal nodal forces [kN/m] of the stress (nel, nq, 4) [kPa]."""
        fe = np.einsum("eqkj,eqk,eq->ej", self.B, stress, self.dx)
        return np.bincount(self.gdofs.ravel(), fe.ravel(), self.ndof)

    def stiffness(self, D):
        """Sparse (ndof, ndof) tangent [kN/m per m] of the material tangents D (nel, nq, 4, 4)."""
        DB = np.matmul(D, self.B * self.dx[:, :, None, None])
        Ke = np.matmul(self.B.transpose(0, 1, 3, 2), DB).sum(1)
        data = np.bincount(self._scatter, Ke.ravel(), len(self._rc[0]))
        return sp.csr_matrix((data, self._rc), shape=(self.ndof, self.ndof))

    def weight(self, unit_weight):
        """(ndof,) nodal forces [kN/m] of the body's own weight (unit_weight [kN/m^3], down)."""
        fe = np.einsum("eqi,eq->ei", self.value, self.dx) * -unit_weight
        return np.bincount(self.gdofs[:, 1::2].ravel(), fe.ravel(), self.ndof)

    def state(self, u, eps_p, soil):
        """Stress, tangent and region at every Gauss point for the displacement u, given the
        plastic strain eps_p (nel, nq, 4) of the last converged state."""
        shape = eps_p.shape
        stress, D, region = return_mapping((self.strain(u) - eps_p).reshape(-1, 4), soil)
        return stress.reshape(shape), D.reshape(shape + (4,)), region.reshape(shape[:2])


@dataclasses.dataclass
class _State:
    """A converged state: displacement (ndof,) [m], plastic strain and stress (nel, nq, 4)."""

    u: np.ndarray
    eps_p: np.ndarray
    stress: np.ndarray
    D: np.ndarray


def _initial_state(model, soil):
    nel, nq = model.dx.shape
    D = np.broadcast_to(elastic_matrix(soil), (nel, nq, 4, 4)).copy()
    return _State(np.zeros(model.ndof), np.zeros((nel, nq, 4)), np.zeros((nel, nq, 4)), D)


def _newton(model, soil, state, fixed, u_fixed, f_ext, tol=1e-9, maxit=40):
    """Newton iterations from the converged `state` to equilibrium with the prescribed values
    u_fixed on the dofs `fixed` (bool mask) and the external forces f_ext [kN/m].  The first
    iteration carries the prescribed increment through the converged tangent; a step that raises
    the residual is halved up to six times (the tangent of a perfectly plastic zone is soft in the
    flow direction, and a full step there can jump across yield regions).  Converged where the
    free dofs' residual is below `tol` times the larger of the external and reaction forces.
    Returns (the new state, or None where it does not converge; the number of iterations)."""
    free = ~fixed
    du_fixed = np.where(fixed, u_fixed - state.u, 0.0)
    K = model.stiffness(state.D)
    fint0 = model.internal(state.stress)
    r = fint0 - f_ext + K @ du_fixed
    u = np.where(fixed, u_fixed, state.u)
    ref = max(np.linalg.norm(f_ext), np.linalg.norm(fint0[fixed] + (K @ du_fixed)[fixed]), 1e-30)
    norm = np.linalg.norm(r[free])
    for it in range(1, maxit + 1):
        try:
            du = spla.splu(K[free][:, free].tocsc(), permc_spec="MMD_AT_PLUS_A").solve(-r[free])
        except RuntimeError:  # a singular tangent: a mechanism under load control
            return None, it
        if not np.all(np.isfinite(du)):
            return None, it
        for _ in range(7):
            trial = u.copy()
            trial[free] += du
            stress, D, _ = model.state(trial, state.eps_p, soil)
            fint = model.internal(stress)
            r_new = fint - f_ext
            if np.linalg.norm(r_new[free]) < norm or norm <= tol * ref:
                break
            du *= 0.5
        u, r, norm = trial, r_new, np.linalg.norm(r_new[free])
        if DEBUG:
            print(it, f"{norm / ref:.1e}", np.bincount(_.ravel(), minlength=5))
        if norm <= tol * ref:
            eps_e = np.linalg.solve(elastic_matrix(soil), stress.reshape(-1, 4).T).T.reshape(stress.shape)
            return _State(u, model.strain(u) - eps_e, stress, D), it
        if not norm < 1e6 * ref:
            return None, it
        K = model.stiffness(D)
    return None, maxit


def graded(length: float, n: int, grading: float) -> np.ndarray:
    """(n + 1,) coordinates [m] from 0 to `length`, finest at 0: the fixed smooth map
    x(t) = length (e^{g t} - 1) / (e^g - 1) sampled at t = j / n (g = `grading`; 0: uniform), so
    that doubling n halves every element of the same mesh family."""
    t = np.linspace(0.0, 1.0, n + 1)
    return length * t if grading == 0 else length * np.expm1(grading * t) / math.expm1(grading)


def tensor_mesh(x, y, height=None) -> MeshTri:
    """Triangles on the tensor grid x (nx + 1,) by y (ny + 1,) [m], four per cell about its centre
    (the crossed pattern, free of a preferred diagonal).  height: optional callable of x scaling y
    column by column (y * height(x), the grid's y taken from 0 to 1)."""
    X, Y = np.meshgrid(x, y, indexing="ij")
    Xc, Yc = np.meshgrid(0.5 * (x[1:] + x[:-1]), 0.5 * (y[1:] + y[:-1]), indexing="ij")
    nx, ny = len(x) - 1, len(y) - 1
    p = np.concatenate([np.stack([X.ravel(), Y.ravel()]), np.stack([Xc.ravel(), Yc.ravel()])], 1)
    v = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    c = (nx + 1) * (ny + 1) + np.arange(nx * ny).reshape(nx, ny)
    a, b, d, e = v[:-1, :-1], v[1:, :-1], v[1:, 1:], v[:-1, 1:]  # counter-clockwise corners
    t = np.concatenate([np.stack([a, b, c]), np.stack([b, d, c]), np.stack([d, e, c]), np.stack([e, a, c])], 1)
    if height is not None:
        p[1] = p[1] * height(p[0])
    return MeshTri(p, t.reshape(3, -1))


@dataclasses.dataclass
class FootingResult:
    """A rigid strip footing's load-settlement curve.

    settlement: (n,) [m, down positive], from 0; pressure: (n,) mean footing pressure q [kPa];
    collapse_pressure: the collapse load q_c [kPa] read by the plateau rule of `strip_footing`;
    plateau: whether the rule was met (False: q_c is the last converged point); n_dofs; mesh.
    """

    settlement: np.ndarray
    pressure: np.ndarray
    collapse_pressure: float
    plateau: bool
    n_dofs: int
    mesh: MeshTri


def footing_mesh(half_width=1.0, refinement=1, extent=10.0, depth=6.0) -> MeshTri:
    """The graded mesh of the half model: x from 0 (the axis) to `extent` half-widths, y from
    -`depth` half-widths to 0 (the surface) [m].  Elements are finest at the footing's edge
    (x = half_width, y = 0) and grow geometrically away from it; `refinement` k multiplies every
    count of intervals (4k under the footing, 12k beyond it, 10k in depth), so that the meshes of
    k = 1, 2, 4, ... form one family with every element halved at each doubling."""
    b, k = half_width, refinement
    x = np.concatenate([b - graded(b, 4 * k, 2.0)[::-1], b + graded((extent - 1.0) * b, 12 * k, 4.1)[1:]])
    y = -graded(depth * b, 10 * k, 3.5)[::-1]
    return tensor_mesh(x, y)


def strip_footing(soil: MohrCoulombSoil, half_width=1.0, rough=False, refinement=1, extent=10.0, depth=6.0,
                  plateau=1e-3, max_settlement=None, bbar=True) -> FootingResult:
    """Push a rigid strip footing of half-width `half_width` [m] into a layer of `soil` (half model).

    Displacement control: every node under the footing (0 <= x <= half_width at the surface) moves
    down by the same prescribed settlement; smooth (free to slide) or `rough` (no horizontal
    movement).  The axis x = 0 and the far side are rollers, the base is fixed.  A weighty soil
    (unit_weight > 0) first takes its own weight with the footing's nodes free, and the push then
    starts from there (its settlement and pressure counted from the push).

    The settlement increment starts at 1/20 of the elastic settlement scale s_ref = q_ref b / E
    (q_ref = c (2 + pi)) and grows by 1.25 per step (halved where Newton does not converge).
    Collapse rule, independent of the soil's stiffness: q_c is the pressure at the first step
    whose secant stiffness dq/ds falls below `plateau` times that of the first (elastic) step; the
    curve of a perfectly plastic small-strain model is then flat to that fraction.  The push stops
    there or at `max_settlement` [m] (default 200 s_ref).  Returns a `FootingResult`.
    """
    mesh = footing_mesh(half_width, refinement, extent, depth)
    model = _Model(mesh, bbar)
    x, y = model.x[:, 0], model.x[:, 1]
    tol = 1e-9 * half_width
    under = (np.abs(y) < tol) & (x <= half_width + tol)
    fixed = np.zeros(model.ndof, bool)
    fixed[0::2] = (x < tol) | (x > x.max() - tol) | (y < y.min() + tol) | (under & rough)
    fixed[1::2] = y < y.min() + tol
    state = _initial_state(model, soil)
    if soil.unit_weight > 0:
        state = _gravity(model, soil, state, fixed, model.weight(soil.unit_weight))
        if state is None:
            raise RuntimeError("the layer does not carry its own weight")
    push = fixed.copy()
    push[1::2] |= under
    ydofs = 2 * np.flatnonzero(under) + 1
    s_ref = soil.cohesion * (2 + math.pi) * half_width / soil.E
    smax = 200 * s_ref if max_settlement is None else max_settlement
    f_ext = model.weight(soil.unit_weight)
    q0 = -model.internal(state.stress)[ydofs].sum() / half_width
    u0 = state.u.copy()
    s, q, ds, k0 = [0.0], [0.0], s_ref / 20, None
    while s[-1] < smax:
        target = np.where(push, state.u, 0.0)
        target[ydofs] = u0[ydofs] - (s[-1] + ds)
        new, _ = _newton(model, soil, state, push, target, f_ext)
        if new is None:
            ds *= 0.5
            if ds < 1e-6 * s_ref:
                break
            continue
        state = new
        s.append(s[-1] + ds)
        q.append(-model.internal(state.stress)[ydofs].sum() / half_width - q0)
        slope = (q[-1] - q[-2]) / ds
        k0 = slope if k0 is None else k0
        if slope < plateau * k0:
            return FootingResult(np.array(s), np.array(q), q[-1], True, model.ndof, mesh)
        ds = min(1.25 * ds, 2 * s_ref)
    return FootingResult(np.array(s), np.array(q), q[-1], False, model.ndof, mesh)


def _gravity(model, soil, state, fixed, f_weight, steps=(0.25, 0.5, 0.75, 1.0), min_step=1e-3):
    """Load control: the weight f_weight [kN/m] applied by the factors `steps`, each increment
    halved where Newton fails, down to `min_step`.  Returns the state at the full weight, or None
    where the body cannot carry it (its collapse load factor is below 1)."""
    lam, k = 0.0, 0
    dlam = steps[0]
    while lam < 1.0 - 1e-12:
        target = min(1.0, lam + dlam)
        new, its = _newton(model, soil, state, fixed, state.u, target * f_weight)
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
