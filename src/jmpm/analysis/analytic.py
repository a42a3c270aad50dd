"""Closed-form and series solutions the solver is checked against, computed independently of it:
Terzaghi's one-dimensional consolidation (below), its large-strain form, Mandel's problem and
Barron's radial consolidation to a vertical drain (`BarronEqualStrain`) and its form with a smear zone
(`HansboSmear`).

A layer of thickness H [m], drained at the top, impermeable at the bottom, under a uniform load
q(t) [kPa] on the top (any piecewise-linear history: instantaneous, ramp, table).  The pore water
may be compressible: with the skeleton's compressibility m_v = 1/M and the water's n/Kf,

    (1/M + n/Kf) dp/dt = (k / gamma_w) d2p/dz2 + (1/M) dq/dt,

so c_v = (k / gamma_w) / (1/M + n/Kf) and the undrained pore-pressure ratio is
B = (1/M) / (1/M + n/Kf); Kf = inf gives the classical Terzaghi solution with c_v = k M / gamma_w.
With z the depth below the drained top and M_m = pi (2m + 1) / 2,

    p(z, t) = sum_m (2 / M_m) sin(M_m z / H) I_m(t),
    I_m(t)  = integral_0^t B q'(tau) exp(-M_m^2 c_v (t - tau) / H^2) dtau  (jumps included),
    s(t)    = (H / M) [q(t) - sum_m (2 / M_m^2) I_m(t)]   (settlement, positive downward).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.sparse import diags

from jmpm.laws.kinematics import constrained_modulus
from jmpm.problem.scene import Ramp, Step, Table


@dataclass(frozen=True)
class _Column:
    """A layer of thickness H [m] with constrained modulus M [kPa], permeability k [m/s], water
    unit weight gamma_w [kN/m3], porosity and water bulk modulus Kf [kPa] (inf: incompressible),
    under the load q(t) (a Step, Ramp or Table [kPa]): what both one-dimensional solutions share."""

    H: float
    M: float
    k: float
    load: object
    gamma_w: float = 9.81
    porosity: float = 0.4
    Kf: float = float("inf")

    @classmethod
    def for_scene(cls, scene, params=None, **kw) -> _Column:
        """The theory for a one-dimensional scene (`seed_column`, `terzaghi`): its material, height
        and first load (params: an optional `jmpm.Params` overriding the material)."""
        m = scene.material
        vals = {n: getattr(m, n) for n in ("E", "nu", "k", "rho_w", "porosity", "Kf")}
        if params is not None:
            vals.update({n: float(getattr(params, n)) for n in vals if getattr(params, n, None) is not None})
        E, nu = vals["E"], vals["nu"]
        M = constrained_modulus(E, nu)
        ys = [y for b in scene.bodies for y in (getattr(b, "y0", None), getattr(b, "y1", None)) if y is not None]
        H = max(ys) - min(ys)
        return cls(H=H, M=M, k=vals["k"], gamma_w=vals["rho_w"] * scene.g, load=scene.loads[0].q,
                   porosity=vals["porosity"], Kf=vals["Kf"], **kw)

    def _table(self):
        q = self.load
        if isinstance(q, (Step, Ramp)):
            q = q.table()
        if not isinstance(q, Table):
            raise TypeError("load must be a Step, Ramp or Table")
        return np.asarray(q.times, float), np.asarray(q.values, float)

    def q(self, t):
        """Load q(t) [kPa]."""
        ts, vs = self._table()
        return np.interp(t, ts, vs)


@dataclass(frozen=True)
class Terzaghi(_Column):
    """One-dimensional consolidation of a layer (units: m, s, kPa).

    Args:
        H: layer thickness [m] (drainage path length).
        M: constrained modulus of the skeleton [kPa].
        k: permeability [m/s].
        gamma_w: unit weight of water [kN/m3].
        load: q(t) as a Step, Ramp or Table [kPa].
        porosity, Kf: water storage n / Kf [1/kPa]; Kf = inf for incompressible water.
        n_terms: terms of the series.
    """

    n_terms: int = 4000

    @property
    def storage(self) -> float:
        """1/M + n/Kf [1/kPa]."""
        return 1.0 / self.M + self.porosity / self.Kf

    @property
    def cv(self) -> float:
        """Coefficient of consolidation [m2/s]."""
        return self.k / self.gamma_w / self.storage

    @property
    def B(self) -> float:
        """Undrained pore-pressure ratio [-]."""
        return (1.0 / self.M) / self.storage

    def _I(self, t):
        """I_m(t) for all terms: (n_t, n_terms) [kPa]."""
        t = np.atleast_1d(np.asarray(t, float))[:, None]
        Mm = np.pi * (2 * np.arange(self.n_terms) + 1) / 2
        lam = (Mm**2 * self.cv / self.H**2)[None, :]
        ts, vs = self._table()
        out = self.B * vs[0] * np.exp(-lam * t)  # the value at t = 0 acts as a jump at 0
        for t0, t1, v0, v1 in zip(ts[:-1], ts[1:], vs[:-1], vs[1:]):
            slope = (v1 - v0) / (t1 - t0)
            hi = np.minimum(t, t1)
            seg = np.where(
                t > t0, (np.exp(-lam * (t - hi)) - np.exp(-lam * (t - t0))) / lam, 0.0
            )
            out = out + self.B * slope * seg
        return out, Mm

    def pressure(self, z, t):
        """Excess pore pressure [kPa] at depths z [m] below the top and times t [s]: (n_t, n_z)."""
        I, Mm = self._I(t)
        z = np.atleast_1d(np.asarray(z, float))
        modes = (2 / Mm)[:, None] * np.sin(np.outer(Mm, z) / self.H)
        return I @ modes

    def settlement(self, t):
        """Settlement of the top [m, positive downward] at times t [s]."""
        I, Mm = self._I(t)
        return self.H / self.M * (self.q(np.atleast_1d(t)) - I @ (2 / Mm**2))

    def degree_of_consolidation(self, t):
        """Settlement over its final value, s(t) / (H q(t) / M)."""
        return self.settlement(t) / (self.H / self.M * self.q(np.atleast_1d(t)))


@dataclass(frozen=True)
class LargeStrainConsolidation(_Column):
    """One-dimensional consolidation at large strain (Gibson-type, written in the Lagrangian
    coordinate), for the skeleton law jmpm uses: the Jaumann rate of the Cauchy effective stress
    linear in the rate of deformation, whose one-dimensional (oedometric) limit is

        sigma'(Z, t) = M ln(lambda),   lambda = dz/dZ the stretch (< 1 in compression),

    with M the constrained modulus.  Z is the depth below the drained top in the undeformed layer
    (0 <= Z <= H0), z the current depth; no gravity (the load q(t) is the only action).  With
    tension-positive effective stress, equilibrium gives sigma' = p - q, so
    lambda = exp(-(q - p) / M).  The solid grains are incompressible, so the porosity follows the
    stretch, n = 1 - (1 - n0) / lambda; the water has bulk modulus Kf; the permeability k is
    constant, Darcy's law holds in the current configuration, q_w = -(k / gamma_w) dp/dz.  Mass of
    water per unit reference length, linearised in the water's density change:

        (n lambda / Kf + lambda / M) dp/dt = d/dZ [ (k / gamma_w) (1 / lambda) dp/dZ ] + (lambda / M) dq/dt,

    p = 0 at the drained top Z = 0, dp/dZ = 0 at the impermeable bottom Z = H0.  As q / M -> 0
    (lambda -> 1, n -> n0) this is Terzaghi's equation with storage 1/M + n0/Kf (`Terzaghi`).

    Solved by the method of lines: second-order finite volumes in Z (n_cells and 2 n_cells cells,
    Richardson-extrapolated; `error_estimate` is the size of that correction), each segment of the
    load table integrated with SciPy's stiff BDF integrator (rtol 1e-10); a jump of the load (a
    `Step`, or a zero-length segment of a `Table`) is undrained: every cell follows
    dp/dq = (lambda / M) / (n lambda / Kf + lambda / M) through the jump.

    Args: as `Terzaghi` (H is the initial thickness H0 [m]); n_cells: finite volumes of the
    coarser of the two solutions.
    """

    n_cells: int = 400

    # --- the semi-discrete system -------------------------------------------------------------
    def _stretch(self, p, q):
        return np.exp(-(q - p) / self.M)

    def _capacity(self, lam):
        """n lambda / Kf + lambda / M [1/kPa] per unit reference length."""
        n_lam = lam - (1.0 - self.porosity)  # n lambda
        return n_lam / self.Kf + lam / self.M

    def _rhs(self, n, q_of_t, dq):
        """d p / dt of the finite-volume cells (centres at (i + 1/2) H / n) while dq/dt = dq."""
        dZ = self.H / n
        kw = self.k / self.gamma_w

        def f(t, p):
            q = q_of_t(t)
            lam = self._stretch(p, q)
            # Darcy flux toward larger Z through each face, k / (gamma_w lambda) dp/dZ, lambda on a
            # face the mean of its two sides; the top face sees p = 0 half a cell away
            flux = np.empty(n + 1)
            flux[0] = kw / (0.5 * (lam[0] + self._stretch(0.0, q))) * p[0] / (0.5 * dZ)
            flux[1:-1] = kw / (0.5 * (lam[1:] + lam[:-1])) * (p[1:] - p[:-1]) / dZ
            flux[-1] = 0.0
            return ((flux[1:] - flux[:-1]) / dZ + lam / self.M * dq) / self._capacity(lam)

        return f

    def _jump(self, p, q0, q1):
        """Undrained response of every cell to a jump of the load from q0 to q1."""
        if q1 == q0:
            return p
        rate = lambda q, pp: (self._stretch(pp, q) / self.M) / self._capacity(self._stretch(pp, q))
        return solve_ivp(rate, (q0, q1), p, method="RK45", rtol=1e-11, atol=1e-12 * max(1.0, abs(q1))).y[:, -1]

    def _solve(self, n, times):
        """Cell pressures (len(times), n) at `times` (>= 0), integrating the load table segment by segment."""
        ts, vs = self._table()
        times = np.asarray(times, float)
        out = np.empty((len(times), n))
        sparsity = diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(n, n))
        # the load is 0 before t = 0 and vs[0] at t = 0 (a jump, undrained); then piecewise linear,
        # zero-length segments being jumps, held after the last time
        p = self._jump(np.zeros(n), 0.0, float(vs[0]))
        out[times <= 0.0] = p
        t_last = float(times.max(initial=0.0))
        knots = list(zip(ts.tolist(), vs.tolist()))
        if knots[-1][0] < t_last:
            knots.append((t_last, knots[-1][1]))
        for (t0, v0), (t1, v1) in zip(knots[:-1], knots[1:]):
            if t0 >= t_last:
                break
            if t1 <= t0:
                p = self._jump(p, v0, v1)
                continue
            slope = (v1 - v0) / (t1 - t0)
            sol = solve_ivp(self._rhs(n, lambda t, v0=v0, t0=t0, slope=slope: v0 + slope * (t - t0), slope),
                            (t0, t1), p, method="BDF", rtol=1e-10, atol=1e-10 * max(1.0, abs(v0), abs(v1)),
                            jac_sparsity=sparsity, dense_output=True)
            if not sol.success:
                raise RuntimeError(f"the large-strain reference did not integrate: {sol.message}")
            inside = (times > t0) & (times <= t1)
            if inside.any():
                out[inside] = sol.sol(times[inside]).T
            p = sol.y[:, -1]
        return out

    def _fields(self, times):
        """Pressures at the cell centres for n and 2n cells, the load, at `times`."""
        times = tuple(float(t) for t in np.atleast_1d(np.asarray(times, float)))
        return _cached_fields(self, times)

    # --- results ------------------------------------------------------------------------------
    def _settlements(self, t):
        (p1, p2), q = self._fields(t)
        s = []
        for p in (p1, p2):
            lam = self._stretch(p, q[:, None])
            s.append(np.sum(1.0 - lam, axis=1) * self.H / p.shape[1])
        return s

    def settlement(self, t):
        """Settlement of the top [m, positive downward] at times t [s]: H0 - current thickness."""
        s1, s2 = self._settlements(t)
        return s2 + (s2 - s1) / 3.0

    def error_estimate(self, t):
        """Size of the Richardson correction of `settlement` [m] (an upper estimate of its error)."""
        s1, s2 = self._settlements(t)
        return np.abs(s2 - s1) / 3.0

    def pressure(self, Z, t):
        """Excess pore pressure [kPa] at reference depths Z [m] below the top (material points: a
        point starting at depth Z stays at Z) and times t [s]: (n_t, n_Z)."""
        (p1, p2), _ = self._fields(t)
        Z = np.atleast_1d(np.asarray(Z, float))

        def interp(p):
            n = p.shape[1]
            zc = (np.arange(n) + 0.5) * self.H / n
            # the top value is 0 (drained); beyond the last centre the field is flat (impermeable)
            zz = np.concatenate([[0.0], zc, [self.H]])
            return np.stack([np.interp(Z, zz, np.concatenate([[0.0], row, [row[-1]]])) for row in p])

        a, b = interp(p1), interp(p2)
        return b + (b - a) / 3.0

    def final_settlement(self, q=None):
        """Drained settlement under the load q [kPa] (default: the last load): H0 (1 - exp(-q / M))."""
        q = self._table()[1][-1] if q is None else q
        return self.H * (1.0 - np.exp(-q / self.M))


@functools.lru_cache(maxsize=16)
def _cached_fields(ref: LargeStrainConsolidation, times: tuple):
    p1 = ref._solve(ref.n_cells, times)
    p2 = ref._solve(2 * ref.n_cells, times)
    return (p1, p2), ref.q(np.asarray(times))


@dataclass(frozen=True)
class Mandel:
    """Mandel's problem (Abousleiman et al. 1996, Cheng & Detournay's notation): a plane-strain
    poroelastic specimen 2a wide (-a <= x <= a), squeezed between two smooth rigid impermeable
    plates by the force 2 F(t) [kN per metre out of plane], its sides x = +-a free and drained.
    Incompressible grains (Biot's alpha = 1), water of bulk modulus Kf and porosity n, so that the
    Biot modulus is Kf / n, the undrained bulk modulus K_u = K + Kf / n, Skempton's
    B = (Kf / n) / K_u and nu_u = (3 K_u - 2 G) / (2 (3 K_u + G)).  With the roots
    0 < alpha_1 < alpha_2 < ... of tan(alpha) = (1 - nu) / (nu_u - nu) alpha, the consolidation
    coefficient c = 2 kappa B^2 G (1 - nu)(1 + nu_u)^2 / (9 (1 - nu_u)(nu_u - nu)), kappa = k / gamma_w,
    lambda_n = alpha_n^2 c / a^2 and, for a force F(t) per half (any piecewise-linear history,
    by superposition: jumps included),

        I_n(t) = integral_0^t F'(tau) exp(-lambda_n (t - tau)) dtau,
        p(x, t) = 2 B (1 + nu_u) / (3 a) sum_n sin(alpha_n) / (alpha_n - sin alpha_n cos alpha_n)
                  (cos(alpha_n x / a) - cos alpha_n) I_n(t),
        u_y(y, t) = -y [F(t) (1 - nu) / (2 G a)
                  - (1 - nu_u) / (G a) sum_n sin alpha_n cos alpha_n / (alpha_n - sin alpha_n cos alpha_n) I_n(t)]

    (excess pore pressure compression positive [kPa]; u_y the vertical displacement [m] at height y
    above the fixed centre plane).  Just after a jump F0 the pressure is uniform,
    p0 = F0 B (1 + nu_u) / (3 a); at the centre it first rises above p0 (the Mandel-Cryer effect)
    before it falls.

    Args:
        a: half-width [m].
        E, nu: drained Young's modulus [kPa] and Poisson's ratio of the skeleton.
        k: permeability [m/s]; gamma_w: unit weight of water [kN/m3].
        force: F(t), the force on one half [kN/m] (a Step, Ramp or Table, or a number: a step).
        porosity, Kf: the water's storage n / Kf [1/kPa] (Kf = inf: incompressible).
        n_terms: terms of the series.
    """

    a: float
    E: float
    nu: float
    k: float
    force: object
    gamma_w: float = 9.81
    porosity: float = 0.4
    Kf: float = float("inf")
    n_terms: int = 400

    @property
    def G(self) -> float:
        """Shear modulus [kPa]."""
        return self.E / (2 * (1 + self.nu))

    @property
    def K_u(self) -> float:
        """Undrained bulk modulus [kPa]."""
        return self.E / (3 * (1 - 2 * self.nu)) + self.Kf / self.porosity

    @property
    def B(self) -> float:
        """Skempton's pore-pressure coefficient [-]."""
        return 1.0 if np.isinf(self.Kf) else (self.Kf / self.porosity) / self.K_u

    @property
    def nu_u(self) -> float:
        """Undrained Poisson's ratio [-]."""
        if np.isinf(self.Kf):
            return 0.5
        return (3 * self.K_u - 2 * self.G) / (2 * (3 * self.K_u + self.G))

    @property
    def c(self) -> float:
        """Consolidation coefficient [m2/s]."""
        nu, nu_u = self.nu, self.nu_u
        return (2 * self.k / self.gamma_w * self.B**2 * self.G * (1 - nu) * (1 + nu_u) ** 2
                / (9 * (1 - nu_u) * (nu_u - nu)))

    @property
    def roots(self) -> np.ndarray:
        """alpha_n, n = 1 ... n_terms: alpha_n in ((n - 1) pi, (n - 1/2) pi)."""
        return _mandel_roots((1 - self.nu) / (self.nu_u - self.nu), self.n_terms)

    def initial_pressure(self, F0: float | None = None) -> float:
        """p0 = F0 B (1 + nu_u) / (3 a) [kPa], the uniform pressure just after a jump F0 [kN/m]
        (default: the force's final value)."""
        F0 = self._table()[1][-1] if F0 is None else F0
        return F0 * self.B * (1 + self.nu_u) / (3 * self.a)

    def _table(self):
        f = self.force
        if isinstance(f, (int, float)):
            f = Step(float(f))
        if isinstance(f, (Step, Ramp)):
            f = f.table()
        if not isinstance(f, Table):
            raise TypeError("force must be a number, a Step, Ramp or Table")
        return np.asarray(f.times, float), np.asarray(f.values, float)

    def F(self, t):
        """The force on one half F(t) [kN/m]."""
        ts, vs = self._table()
        return np.interp(t, ts, vs)

    def _I(self, t):
        """I_n(t): (n_t, n_terms) [kN/m]."""
        t = np.atleast_1d(np.asarray(t, float))[:, None]
        lam = (self.roots**2 * self.c / self.a**2)[None, :]
        ts, vs = self._table()
        out = vs[0] * np.exp(-lam * t)
        for t0, t1, v0, v1 in zip(ts[:-1], ts[1:], vs[:-1], vs[1:]):
            if t1 <= t0:  # a jump
                out = out + (v1 - v0) * np.where(t >= t0, np.exp(-lam * (t - t0)), 0.0)
                continue
            hi = np.minimum(t, t1)
            seg = np.where(t > t0, (np.exp(-lam * (t - hi)) - np.exp(-lam * (t - t0))) / lam, 0.0)
            out = out + (v1 - v0) / (t1 - t0) * seg
        return out

    def pressure(self, x, t):
        """Excess pore pressure [kPa] at x [m] (|x| <= a) and times t [s]: (n_t, n_x)."""
        al = self.roots
        x = np.atleast_1d(np.asarray(x, float))
        modes = (np.sin(al) / (al - np.sin(al) * np.cos(al)))[:, None] * (
            np.cos(np.outer(al, x) / self.a) - np.cos(al)[:, None])
        return 2 * self.B * (1 + self.nu_u) / (3 * self.a) * (self._I(t) @ modes)

    def settlement(self, t, height: float):
        """Settlement [m, positive downward] of the plate at `height` [m] above the fixed plane."""
        al = self.roots
        s, co = np.sin(al), np.cos(al)
        t = np.atleast_1d(np.asarray(t, float))
        return height * (self.F(t) * (1 - self.nu) / (2 * self.G * self.a)
                         - (1 - self.nu_u) / (self.G * self.a) * (self._I(t) @ (s * co / (al - s * co))))


@functools.lru_cache(maxsize=16)
def _mandel_roots(C: float, n: int) -> np.ndarray:
    """The first n positive roots of sin(a) - C a cos(a) = 0 (tan a = C a, C > 1), one in each
    ((m - 1) pi, (m - 1/2) pi)."""
    from scipy.optimize import brentq  # only Mandel's series needs a scalar root finder

    def g(a):
        return np.sin(a) - C * a * np.cos(a)

    tiny = 1e-9
    return np.array([brentq(g, (m - 1) * np.pi + tiny, (m - 0.5) * np.pi - tiny, xtol=1e-14)
                     for m in range(1, n + 1)])


class EqualStrainDrain:
    """What the equal-strain unit cells around a vertical drain share (`BarronEqualStrain`,
    `HansboSmear`): a cell r_w <= r <= r_e [m] of permeability k [m/s] and constrained modulus M
    [kPa] whose average degree of consolidation under a load applied at t = 0 is
    U_h = 1 - exp(-8 T_h / mu), T_h = c_h t / d_e^2, d_e = 2 r_e; a subclass gives its drain
    factor ``mu``."""

    @property
    def n(self) -> float:
        """Spacing ratio r_e / r_w [-]."""
        return self.r_e / self.r_w

    @property
    def ch(self) -> float:
        """Horizontal coefficient of consolidation (of the undisturbed soil) k M / gamma_w [m2/s]."""
        return self.k * self.M / self.gamma_w

    def time_factor(self, t):
        """T_h = c_h t / d_e^2 [-] at times t [s]."""
        return self.ch * np.asarray(t, float) / (2 * self.r_e) ** 2

    def degree_of_consolidation(self, t):
        """Average degree of consolidation U_h [-] at times t [s]."""
        return 1.0 - np.exp(-8.0 * self.time_factor(t) / self.mu)

    def time_for(self, U):
        """The time [s] at which U_h reaches U (0 <= U < 1)."""
        return -self.mu * np.log(1.0 - np.asarray(U, float)) / 8.0 * (2 * self.r_e) ** 2 / self.ch


@dataclass(frozen=True)
class BarronEqualStrain(EqualStrainDrain):
    """Radial consolidation of a cylinder of soil around a vertical drain under the equal-strain
    hypothesis (Barron 1948, "Consolidation of fine-grained soils by drain wells", Trans. ASCE 113,
    718-742; no smear zone, no well resistance).

    A unit cell r_w <= r <= r_e [m], drained at the drain's face r = r_w (excess pressure 0),
    impermeable at r = r_e, deforming vertically only and equally at every r (a rigid loading plate),
    the flow radial (Darcy, k [m/s]), the skeleton of constrained modulus M [kPa], the water
    incompressible.  With c_h = k M / gamma_w [m2/s], d_e = 2 r_e, n = r_e / r_w and
    T_h = c_h t / d_e^2, the average degree of consolidation under a load applied at t = 0 is

        U_h = 1 - exp(-8 T_h / mu),    mu = n^2 / (n^2 - 1) ln(n) - (3 n^2 - 1) / (4 n^2),

    (the settlement over its final value, and 1 minus the mean excess pore pressure over its initial
    value: the two coincide under equal strain).

    Args:
        r_w: drain radius [m].  r_e: radius of the cell (the drain spacing's equivalent) [m], > r_w.
        k: horizontal permeability [m/s].  M: constrained modulus [kPa].
        gamma_w: unit weight of water [kN/m3].
    """

    r_w: float
    r_e: float
    k: float
    M: float
    gamma_w: float = 9.81

    def __post_init__(self):
        if not (0 < self.r_w < self.r_e):
            raise ValueError(f"BarronEqualStrain needs 0 < r_w < r_e, got r_w = {self.r_w}, r_e = {self.r_e}")
        if not (self.k > 0 and self.M > 0 and self.gamma_w > 0):
            raise ValueError("BarronEqualStrain needs k, M and gamma_w > 0")

    @property
    def mu(self) -> float:
        """Barron's drain factor F(n) [-]."""
        n2 = self.n**2
        return n2 / (n2 - 1) * np.log(self.n) - (3 * n2 - 1) / (4 * n2)

    def pressure(self, r, t, q: float = 1.0):
        """Excess pore pressure [kPa] at radii r [m] and times t [s] under the load q [kPa]: (n_t, n_r),
        u = (gamma_w / (2 k)) (d eps / dt) [r_e^2 ln(r / r_w) - (r^2 - r_w^2) / 2] (Barron's profile),
        its mean over the annulus (1 - U_h) q."""
        r = np.atleast_1d(np.asarray(r, float))[None, :]
        t = np.atleast_1d(np.asarray(t, float))[:, None]
        re, rw = self.r_e, self.r_w
        shape = re**2 * np.log(r / rw) - (r**2 - rw**2) / 2
        mean_shape = self._mean_shape()
        u_mean = (1.0 - self.degree_of_consolidation(t)) * q
        return u_mean * shape / mean_shape

    def _mean_shape(self) -> float:
        """The area mean of r_e^2 ln(r / r_w) - (r^2 - r_w^2) / 2 over r_w <= r <= r_e [m2]."""
        re, rw = self.r_e, self.r_w
        r = np.linspace(rw, re, 20001)
        f = (re**2 * np.log(r / rw) - (r**2 - rw**2) / 2) * r
        return float(np.trapezoid(f, r) / ((re**2 - rw**2) / 2))


@dataclass(frozen=True)
class HansboSmear(EqualStrainDrain):
    """Radial consolidation to a vertical drain with a smear zone, under the equal-strain hypothesis
    (Hansbo 1981, "Consolidation of fine-grained soils by prefabricated drains", Proc. 10th ICSMFE,
    Stockholm, 3, 677-682; no well resistance): Barron's unit cell (`BarronEqualStrain`) whose soil
    next to the drain, r_w <= r <= r_s, was remoulded by the installation to a permeability k_s
    lower than the undisturbed soil's k (horizontal) out to r_e, the skeleton's constrained modulus M
    the same in both.

    Darcy's radial flow of an equal vertical strain rate eps' (the same at every r), no flow at r_e
    and u = 0 at the drain's face give, with K = k / k_s,

        u(r) = (gamma_w eps' / (2 k)) f(r),
        f(r) = K [r_e^2 ln(r / r_w) - (r^2 - r_w^2) / 2]                         (r_w <= r <= r_s),
        f(r) = K [r_e^2 ln(s) - (r_s^2 - r_w^2) / 2] + r_e^2 ln(r / r_s) - (r^2 - r_s^2) / 2   (r_s <= r),

    and the area mean u_bar = (gamma_w eps' / (2 k)) mu r_e^2 with eps' = -du_bar/dt / M, so that
    U_h = 1 - u_bar / q = 1 - exp(-8 T_h / mu), T_h = c_h t / d_e^2, c_h = k M / gamma_w [m2/s]
    (the undisturbed soil's), d_e = 2 r_e, n = r_e / r_w, s = r_s / r_w.  The exact equal-strain
    drain factor (the area mean of f over the annulus r_w..r_e, over r_e^2) is

        mu = 2 / (n^2 (n^2 - 1)) [ K (n^2 (s^2 ln(s) / 2 - (s^2 - 1) / 4) - (s^2 - 1)^2 / 8)
                                   + K (n^2 ln(s) - (s^2 - 1) / 2) (n^2 - s^2) / 2
                                   + n^4 ln(n / s) / 2 - n^2 (n^2 - s^2) / 4 - (n^2 - s^2)^2 / 8 ],

    Barron's F(n) for s = 1 or K = 1, and ln(n / s) + K ln(s) - 3/4 (Hansbo's form, `mu_hansbo`) for
    n >> s.

    Args:
        r_w: drain radius [m].  r_s: outer radius of the smear zone [m], r_w <= r_s <= r_e.
        r_e: radius of the cell (the drain spacing's equivalent) [m], > r_w.
        k: horizontal permeability of the undisturbed soil [m/s].  k_s: of the smear zone [m/s].
        M: constrained modulus [kPa].  gamma_w: unit weight of water [kN/m3].
    """

    r_w: float
    r_s: float
    r_e: float
    k: float
    k_s: float
    M: float
    gamma_w: float = 9.81

    def __post_init__(self):
        if not (0 < self.r_w <= self.r_s <= self.r_e and self.r_w < self.r_e):
            raise ValueError(f"HansboSmear needs 0 < r_w <= r_s <= r_e and r_w < r_e, got r_w = {self.r_w}, "
                             f"r_s = {self.r_s}, r_e = {self.r_e}")
        if not (self.k > 0 and self.k_s > 0 and self.M > 0 and self.gamma_w > 0):
            raise ValueError("HansboSmear needs k, k_s, M and gamma_w > 0")

    @property
    def s(self) -> float:
        """Smear ratio r_s / r_w [-]."""
        return self.r_s / self.r_w

    @property
    def mu(self) -> float:
        """The exact equal-strain drain factor [-] (the class docstring)."""
        n2, s2, K, ln_s = self.n**2, self.s**2, self.k / self.k_s, np.log(self.s)
        smear = K * (n2 * (s2 * ln_s / 2 - (s2 - 1) / 4) - (s2 - 1) ** 2 / 8)
        outer = (K * (n2 * ln_s - (s2 - 1) / 2) * (n2 - s2) / 2 + n2**2 * np.log(self.n / self.s) / 2
                 - n2 * (n2 - s2) / 4 - (n2 - s2) ** 2 / 8)
        return 2.0 * (smear + outer) / (n2 * (n2 - 1))

    @property
    def mu_hansbo(self) -> float:
        """Hansbo's simplified drain factor ln(n / s) + (k / k_s) ln(s) - 3/4 [-] (n >> s)."""
        return np.log(self.n / self.s) + self.k / self.k_s * np.log(self.s) - 0.75

    def pressure(self, r, t, q: float = 1.0):
        """Excess pore pressure [kPa] at radii r [m] (r_w..r_e) and times t [s] under the load q [kPa]
        applied at t = 0: (n_t, n_r), u = u_bar f(r) / (mu r_e^2) with u_bar = (1 - U_h) q (the
        class docstring's profile f)."""
        r = np.atleast_1d(np.asarray(r, float))[None, :]
        t = np.atleast_1d(np.asarray(t, float))[:, None]
        rw, rs, re, K = self.r_w, self.r_s, self.r_e, self.k / self.k_s
        inner = K * (re**2 * np.log(np.minimum(r, rs) / rw) - (np.minimum(r, rs) ** 2 - rw**2) / 2)
        rr = np.maximum(r, rs)
        f = inner + re**2 * np.log(rr / rs) - (rr**2 - rs**2) / 2
        return (1.0 - self.degree_of_consolidation(t)) * q * f / (self.mu * re**2)
