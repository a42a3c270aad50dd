"""Terzaghi's one-dimensional consolidation, computed independently of the solver (series).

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

from dataclasses import dataclass

import numpy as np

from .scene import Ramp, Step, Table


@dataclass(frozen=True)
class Terzaghi:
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

    H: float
    M: float
    k: float
    load: object
    gamma_w: float = 9.81
    porosity: float = 0.4
    Kf: float = float("inf")
    n_terms: int = 4000

    @classmethod
    def for_scene(cls, scene, params=None, **kw) -> Terzaghi:
        """The theory for a one-dimensional scene (`seed_column`, `terzaghi`): its material, height
        and first load (params: an optional `jmpm.Params` overriding the material)."""
        m = scene.material
        vals = {n: getattr(m, n) for n in ("E", "nu", "k", "rho_w", "porosity", "Kf")}
        if params is not None:
            vals.update({n: float(getattr(params, n)) for n in vals if getattr(params, n, None) is not None})
        E, nu = vals["E"], vals["nu"]
        from .material import constrained_modulus

        M = constrained_modulus(E, nu)
        ys = [y for b in scene.bodies for y in (getattr(b, "y0", None), getattr(b, "y1", None)) if y is not None]
        H = max(ys) - min(ys)
        return cls(H=H, M=M, k=vals["k"], gamma_w=vals["rho_w"] * scene.g, load=scene.loads[0].q,
                   porosity=vals["porosity"], Kf=vals["Kf"], **kw)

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

    def _table(self):
        q = self.load
        if isinstance(q, (Step, Ramp)):
            q = q.table()
        if not isinstance(q, Table):
            raise TypeError("load must be a Step, Ramp or Table")
        return np.asarray(q.times, float), np.asarray(q.values, float)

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

    def q(self, t):
        """Load q(t) [kPa]."""
        ts, vs = self._table()
        return np.interp(t, ts, vs)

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
