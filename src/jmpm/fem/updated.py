"""Updated-Lagrangian (large-deformation) elasto-plastic P2 triangles: the moving-mesh twin of
`jmpm.fem.plastic`.

Per displacement increment du from the converged configuration x_n (the P2 nodes' current
positions, a quadratic, possibly curved mesh `skfem.MeshTri2`):

* G = d(du)/dx_n at each Gauss point (with B-bar's volumetric mean over the triangle where
  ``bbar``, and the hoop strain du_r / r in axisymmetry);
* the increment on the mid-step configuration, L = G (I + G/2)^-1 (Hughes and Winget 1980; hoop
  g / (1 + g/2)), as the MPM's step takes it (`jmpm.laws.kinematics.midpoint_gradient`): its
  symmetric part sums to the logarithmic strain over a path, and for a rigid rotation of angle a
  it is 2 tan(a/2) times the unit spin, so that sym(L) = 0;
* the stored elastic strain rotated by the exact rotation of the increment's spin W = skew(L),
  the Cayley rotation Q = (I - W/2)^-1 (I + W/2) (angle 2 atan(w/2), which is a for a rigid
  rotation by a): trial elastic strain Q eps_e Q^T + sym(L), then `plastic.return_mapping`.  With
  isotropic elasticity, rotating the elastic strain is rotating the stress: a hypoelastic-plastic
  law with an objective rate that is the Jaumann rate to first order in the increment;
* equilibrium of the increment written on x_n (the internal forces of the returned stress with
  the strain-displacement operator of x_n), Newton with the exact tangent of that residual
  (non-symmetric: the rotation and the mid-step map depend on du) and `plastic.line_search`;
* after convergence the mesh is rebuilt on the moved nodes: with ``geometry="curved"`` every P2
  node moves by du (an isoparametric, curved-sided mesh that follows the material exactly at its
  nodes); with ``geometry="straight"`` the corners move by du and the mid-side nodes stay at the
  midpoints of their sides (straight-sided triangles: the mesh follows the material to the
  interpolation error of a P2 displacement by a linear one, O(h^2 |grad^2 u|) per element, which
  falls with refinement).  A curved element's map fails (a Jacobian <= 0 at a corner) once the
  quadratic displacement bends a side by about a quarter of its length, which at a rigid
  footing's corner (a displacement singularity) comes at settlements of a few per cent of the
  corner element's size; a straight one only once a corner crosses the opposite side.

Writing the balance on x_n rather than on x_n + du lags the configuration by one increment: an
error of first order in the increment that does not accumulate (the next increment starts from
the residual of the stress on the moved mesh).  The elastic strain at a Gauss point stays with
its material point (Gauss points sit at fixed reference coordinates of the isoparametric map).

Units and signs as in `jmpm.fem.plastic`: tension positive, [kPa], [m], forces per metre [kN/m]
(per radian [kN/rad] in axisymmetry), strain vectors [xx, yy, zz, gamma_xy].

Public entry points: `gradient_operator`, `trial_strain` (many points at once, with its
derivative), `UpdatedLagrangian` (the moving mesh, its state and its increments) and its error
`InvertedElement`.
"""

from __future__ import annotations

import numpy as np
from skfem import MeshTri, MeshTri2

from jmpm.fem.plastic import Model, MohrCoulombSoil, elastic_matrix, line_search, return_mapping, solve_tangent


def gradient_operator(model: Model) -> np.ndarray:
    """(nel, nq, 5, 12) map of an element's dofs to the displacement gradient at its Gauss points,
    [du_x/dx, du_x/dy, du_y/dx, du_y/dy, hoop] [-] (hoop: u_r / r in axisymmetry, zero in plane
    strain), on `model`'s mesh.  With B-bar (as `model.B` was built), the volumetric part, the
    trace (hoop included), is replaced by its mean over the triangle, each normal entry taking its
    share: its symmetric part is then `model.B`."""
    grad = model.grad  # (2, nel, nq, 6)
    nel, nq = model.dx.shape
    op = np.zeros((nel, nq, 5, 12))
    op[:, :, 0, 0::2], op[:, :, 1, 0::2] = grad[0], grad[1]
    op[:, :, 2, 1::2], op[:, :, 3, 1::2] = grad[0], grad[1]
    if model.axisymmetric:
        op[:, :, 4, 0::2] = model.value / model.radius[:, :, None]
    if model.bbar:
        normal = [0, 3, 4] if model.axisymmetric else [0, 3]
        vol = op[:, :, normal].sum(2)
        mean = np.einsum("eqj,eq->ej", vol, model.dx) / model.dx.sum(1)[:, None]
        op[:, :, normal] += (mean[:, None, :] - vol)[:, :, None, :] / float(len(normal))
    return op


def trial_strain(g, eps_e):
    """The trial elastic strain of one increment at many points and its derivative.

    g: (n, 5) displacement-increment gradients on the last configuration (`gradient_operator`'s
    rows) [-]; eps_e: (n, 4) stored elastic strains [xx, yy, zz, gamma_xy] [-].  Returns the trial
    strain (n, 4), Q eps_e Q^T + sym(L) (module docstring), and d trial / d g (n, 4, 5).
    """
    g = np.atleast_2d(np.asarray(g, float))
    n = len(g)
    G = g[:, :4].reshape(n, 2, 2)
    h = g[:, 4]
    A = np.eye(2) + 0.5 * G
    Ai = np.linalg.inv(A)
    L = G @ Ai
    P = np.eye(2) - 0.5 * L
    dL = np.einsum("nki,njl->nijkl", P, Ai).reshape(n, 4, 2, 2)  # dL / dG_ij = (I - L/2) E_ij A^-1
    w = 0.5 * (L[:, 0, 1] - L[:, 1, 0])
    phi = 2.0 * np.arctan(0.5 * w)
    exx, eyy, ezz, gxy = np.asarray(eps_e, float).T
    m, d, t = 0.5 * (exx + eyy), 0.5 * (exx - eyy), 0.5 * gxy
    c2, s2 = np.cos(2 * phi), np.sin(2 * phi)
    d_r, t_r = d * c2 + t * s2, -d * s2 + t * c2  # the deviator (d, t) turned by 2 phi
    trial = np.stack([m + d_r + L[:, 0, 0], m - d_r + L[:, 1, 1], ezz + h / (1 + 0.5 * h),
                      2 * t_r + L[:, 0, 1] + L[:, 1, 0]], 1)
    drot = np.stack([2 * t_r, -2 * t_r, 0 * t_r, -4 * d_r], 1) / (1 + 0.25 * w * w)[:, None]  # d rot / d w
    J = np.zeros((n, 4, 5))
    J[:, 0, :4], J[:, 1, :4] = dL[:, :, 0, 0], dL[:, :, 1, 1]
    J[:, 3, :4] = dL[:, :, 0, 1] + dL[:, :, 1, 0]
    J[:, :, :4] += drot[:, :, None] * (0.5 * (dL[:, :, 0, 1] - dL[:, :, 1, 0]))[:, None, :]
    J[:, 2, 4] = 1.0 / (1 + 0.5 * h) ** 2
    return trial, J


class InvertedElement(ValueError):
    """An increment would turn an element of the moved mesh inside out."""


class UpdatedLagrangian:
    """A body of `soil` on `mesh` (P2, every node at its current position) followed through
    displacement increments.

    geometry: "curved" or "straight" (module docstring).

    Attributes: x (N, 2) the P2 nodes' current positions [m]; u (2N,) the sum of the increments
    [m] (2 * node + component, scikit-fem's P2 numbering; x - x0 at the corners, and at every node
    of a curved mesh); eps_e, stress (nel, nq, 4) the
    Gauss points' elastic strain [-] and stress [kPa]; model the `plastic.Model` of the current
    configuration, gradient its `gradient_operator`; reaction (2N,) the internal forces that
    balanced the last increment [kN/m; kN/rad] (on the configuration it was solved on);
    iterations Newton's count of the last increment.
    """

    def __init__(self, soil: MohrCoulombSoil, mesh: MeshTri, bbar: bool = True, axisymmetric: bool = False,
                 geometry: str = "curved"):
        if geometry not in ("curved", "straight"):
            raise ValueError(f"geometry must be 'curved' or 'straight', got {geometry!r}")
        self.soil, self.bbar, self.axisymmetric, self.geometry = soil, bbar, axisymmetric, geometry
        self.t, self._sides = np.asarray(mesh.t), np.asarray(mesh.facets)
        model = Model(mesh, bbar, axisymmetric)
        self.x = model.x.copy()
        self.u = np.zeros(model.ndof)
        shape = model.dx.shape + (4,)
        self.eps_e, self.stress = np.zeros(shape), np.zeros(shape)
        self.C = np.broadcast_to(elastic_matrix(soil), shape + (4,)).copy()
        self._configure()
        self.reaction, self.iterations = self.model.internal(self.stress), 0
        # (scikit-fem's sorted connectivity orients the triangles either way: a sign per element)
        self._orientation = np.sign(self._jacobians(self.x)[:, 3:4])

    @staticmethod
    def _corners_and_gauss():
        return np.array([[0.0, 1.0, 0.0, 1 / 3, 2 / 3, 1 / 6, 1 / 6], [0.0, 0.0, 1.0, 1 / 3, 1 / 6, 2 / 3, 1 / 6]])

    def _jacobians(self, x):
        """(nel, 7) Jacobians of the isoparametric map of the P2 nodes x (N, 2) at each triangle's
        corners, centre and three interior points."""
        return MeshTri2(np.ascontiguousarray(x.T), self.t).mapping().detDF(self._corners_and_gauss())

    def _configure(self):
        mesh = MeshTri2(np.ascontiguousarray(self.x.T), self.t)
        self.model = Model(mesh, self.bbar, self.axisymmetric)
        self.gradient = gradient_operator(self.model)

    def prestress(self, stress):
        """Set the Gauss points' stress (nel, nq, 4) [kPa] (elastic strain D^-1 stress)."""
        self.stress = np.broadcast_to(stress, self.stress.shape).copy()
        self.eps_e = np.linalg.solve(elastic_matrix(self.soil), self.stress.reshape(-1, 4).T).T.reshape(self.stress.shape)

    def evaluate(self, du):
        """(stress, d stress / d gradient (nel, nq, 4, 5), the material tangent (nel, nq, 4, 4), the
        region (nel, nq)) of the increment du (2N,) [m] from the current configuration."""
        shape = self.stress.shape
        g = np.einsum("eqkj,ej->eqk", self.gradient, du[self.model.gdofs]).reshape(-1, 5)
        trial, J = trial_strain(g, self.eps_e.reshape(-1, 4))
        stress, C, region = return_mapping(trial, self.soil)
        return stress.reshape(shape), np.matmul(C, J).reshape(shape + (5,)), C.reshape(shape + (4,)), \
            region.reshape(shape[:2])

    def step(self, fixed, du_fixed, f_ext, tol=1e-9, maxit=40):
        """One increment: the prescribed increments du_fixed on the dofs `fixed` (bool mask) [m],
        the external forces f_ext (2N,) [kN/m] (on the configuration at the increment's end as at
        its start).  Newton as in `plastic.newton`; on convergence the state and the nodes
        advance (True), else nothing changes (False).  `InvertedElement` where the moved mesh would
        turn an element inside out (a Jacobian <= 0 at a Gauss point or a corner)."""
        model, free = self.model, ~fixed
        K_el = model.stiffness(np.broadcast_to(elastic_matrix(self.soil), self.C.shape))[free][:, free]
        du_fixed = np.where(fixed, du_fixed, 0.0)
        K = model.stiffness(self.C)  # the predictor: the last material tangent on the symmetric gradient
        fint0 = model.internal(self.stress)
        r = (fint0 - f_ext + K @ du_fixed)[free]
        du = du_fixed.copy()
        ref = max(np.linalg.norm(f_ext), np.linalg.norm(fint0[fixed] + (K @ du_fixed)[fixed]), 1e-30)
        for it in range(1, maxit + 1):
            d = solve_tangent(K[free][:, free], -r, K_el)

            def evaluate(a, du=du, d=d):
                trial = du.copy()
                trial[free] += a * d
                stress, D, C, _ = self.evaluate(trial)
                f_int = model.internal(stress)
                return float((f_int - f_ext)[free] @ d), trial, stress, D, C, f_int

            _, (_, du, stress, D, C, f_int) = line_search(evaluate, d, float(r @ d))
            r = (f_int - f_ext)[free]
            norm = np.linalg.norm(r)
            if norm <= tol * ref:
                self._advance(du, stress, C, f_int, it)
                return True
            if not (np.isfinite(norm) and norm < 1e6 * ref):
                break
            K = model.stiffness(D, self.gradient)
        self.iterations = it
        return False

    def _advance(self, du, stress, C, f_int, iterations):
        x = self.x + du.reshape(-1, 2)
        if self.geometry == "straight":  # the mid-side nodes (numbered after the corners) at their sides' midpoints
            nv = len(x) - self._sides.shape[1]
            x[nv:] = 0.5 * (x[self._sides[0]] + x[self._sides[1]])
        if np.any(self._jacobians(x) * self._orientation <= 0):
            raise InvertedElement("the increment turns an element of the moved mesh inside out")
        self.x, self.u = x, self.u + du
        self.stress, self.C, self.reaction, self.iterations = stress, C, f_int, iterations
        self.eps_e = np.linalg.solve(elastic_matrix(self.soil), stress.reshape(-1, 4).T).T.reshape(stress.shape)
        self._configure()

