"""The verification report: each reference case run at a CI-affordable size, against its independent
reference, written as a PNG figure and a Markdown table per case into docs/verification/generated/
(the pages docs/verification/*.md include them).

    python benchmarks/verification_report.py [--out docs/verification/generated] [--cases terzaghi,prandtl]

Cases (`CASES`, each a function of the output folder returning its table's rows):

* terzaghi: `seed_column` (0.5 m cells, explicit at its stable dt and implicit at dt = 10 s)
  against the Terzaghi series (`jmpm.analysis.analytic.Terzaghi`);
* large_strain: soft columns to 10-30% strain against `LargeStrainConsolidation`;
* fem: `seed_column`, `strip_footing` (to 200 s) and `bank_load` (to 300 s) against the stored
  Taylor-Hood FEM histories (`jmpm.fem.references`);
* mandel: a specimen squeezed between rigid plates (force control, implicit) against Mandel's
  solution (`Mandel`, here), the pressure at the centre rising before it falls;
* prandtl: a smooth rigid strip on weightless Tresca and c-phi soil against Prandtl's c N_c;
* slope: the strength-reduction factor of safety against Bishop's simplified method;
* granular_collapse: the runout and final height of dry granular columns against Lube et al. (2005).

The scenes and the references of the slope, the strip and the large-strain columns are those of
the tests in tests/verification (imported from there), so the report shows what CI checks.  A new
case is a function registered with ``@case(name, title)`` and a page docs/verification/NAME.md that
includes generated/NAME.txt (and a nav entry in mkdocs.yml).

Every generated file is stamped with the machine, the date and the commit that made it.  Takes
some minutes per case on one core.
"""

import argparse
import functools
import math
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import fem_plastic  # noqa: E402  (benchmarks/fem_plastic.py: the large-deformation FEM push)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from _report import stamp, table  # noqa: E402

import jmpm  # noqa: E402
from jmpm.analysis.analytic import LargeStrainConsolidation, Terzaghi  # noqa: E402
from jmpm.analysis.bearing import collapse_load, footing_curve  # noqa: E402
from jmpm.analysis.compare import mpm_dt  # noqa: E402
from jmpm.fem import footing as fem_footing  # noqa: E402
from jmpm.fem import plastic  # noqa: E402
from jmpm.fem.references import first_tenth, load_reference, load_scale, reference_path  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests", "verification"))  # the tests' scenes and references

import bearing_capacity  # noqa: E402  (benchmarks/bearing_capacity.py: the strip's scene and readings)
import test_granular_collapse  # noqa: E402
import test_large_strain  # noqa: E402
import test_slope  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

CASES = {}


def case(name, title):
    """Register a case: `fn(out)` returns (header, rows, notes) of its table and saves NAME.png in out."""

    def register(fn):
        CASES[name] = (title, fn)
        return fn

    return register


def pct(x, digits=2) -> str:
    return f"{100 * x:.{digits}f}%"


# -- shared runs ---------------------------------------------------------------------------------


@functools.cache
def column_run(integrator):
    """seed_column (0.5 m cells, 2 x 2 points, 3000 s): explicit at the stable dt, implicit at dt = 10 s."""
    base = jmpm.scenes.seed_column()
    scene = base.replace(dt=mpm_dt(base)) if integrator == "explicit" else base.replace(integrator="implicit", dt=10.0)
    return scene, jmpm.simulate(jmpm.Params(), scene)


# -- the cases -----------------------------------------------------------------------------------


@case("terzaghi", "Terzaghi consolidation")
def terzaghi(out):
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    rows = []
    th = None
    for integrator, style in (("explicit", "o"), ("implicit", "s")):
        scene, r = column_run(integrator)
        th = Terzaghi.for_scene(scene)
        t = np.asarray(r.times)
        s = np.asarray(r.settlement)
        later = t > first_tenth(scene)
        s_err = np.max(np.abs(s[later] / th.settlement(t[later]) - 1))
        depth = 10.0 - scene.sensor_positions[:, 1]
        p_ref = th.pressure(depth, t)
        q = th.q(t[-1])
        p_err = np.max(np.abs(np.asarray(r.pore_pressure)[later] - p_ref[later])) / q
        rows.append((integrator, f"{scene.time_step:.3g}", scene.n_steps, pct(s_err), pct(p_err)))
        every = max(1, len(t) // 30)
        ax1.plot(t[::every] / 60, 1e3 * s[::every], style, mfc="none", label=f"jmpm, {integrator}")
        if integrator == "explicit":
            for n, T in enumerate((250.0, 1000.0, 2000.0, 3000.0)):
                i = int(np.argmin(np.abs(t - T)))
                ax2.plot(np.asarray(r.pore_pressure)[i], depth, "o", mfc="none", color=f"C{n}", label=f"t = {t[i]:.0f} s")
                zz = np.linspace(0, th.H, 101)
                ax2.plot(th.pressure(zz, t[i])[0], zz, "-", color=f"C{n}", lw=1)
    tt = np.linspace(0, 3000.0, 301)
    ax1.plot(tt / 60, 1e3 * th.settlement(tt), "k-", lw=1, label="Terzaghi")
    ax1.set_xlabel("time [min]")
    ax1.set_ylabel("settlement of the top [mm]")
    ax1.legend()
    ax2.invert_yaxis()
    ax2.set_xlabel("excess pore pressure [kPa]")
    ax2.set_ylabel("depth below the top [m]")
    ax2.legend(loc="upper right", title="circles: jmpm, explicit (sensors)\nlines: Terzaghi", fontsize=8,
               title_fontsize=8)
    fig.suptitle("10 m column, 50 kPa ramped over 1000 s, drained at the top")
    fig.savefig(os.path.join(out, "terzaghi.png"), dpi=90)
    plt.close(fig)
    header = ("integrator", "dt [s]", "steps", "max settlement error", "max pore pressure error / load")
    notes = ("Errors over every output frame after the first tenth of the ramp (100 s); the settlement "
             "error relative to Terzaghi's settlement at that time, the pressure error at the sensors "
             "relative to the 50 kPa load.")
    return header, rows, notes


@case("large_strain", "Large-strain consolidation")
def large_strain(out):
    fig, ax = plt.subplots(figsize=(6.5, 4), constrained_layout=True)
    rows = []
    for n, (strain, ramp, h, ppc) in enumerate(test_large_strain.CI_CASES):
        q, scene = test_large_strain._column(strain, ramp, h, ppc)
        r = jmpm.simulate(jmpm.Params(), scene)
        s_err, back, p_err = test_large_strain._errors(q, ramp, scene, r)
        rows.append((pct(strain, 0), "ramp" if ramp else "step", f"{q:.0f}", h, f"{ppc} x {ppc}", pct(s_err),
                     pct(p_err), pct(back, 3)))
        t = np.asarray(r.times)
        ref = LargeStrainConsolidation.for_scene(scene)
        ax.plot(t, np.asarray(r.settlement) / 10.0, "o", ms=3, mfc="none", color=f"C{n}",
                label=f"jmpm, final strain {strain:.0%} ({'ramp' if ramp else 'step'}, h = {h} m)")
        tt = np.linspace(0, t[-1], 400)
        ax.plot(tt, ref.settlement(tt) / 10.0, "-", color=f"C{n}", lw=1)
        ax.plot(tt, Terzaghi.for_scene(scene).settlement(tt) / 10.0, ":", color=f"C{n}", lw=1)
    ax.plot([], [], "k-", lw=1, label="large-strain reference")
    ax.plot([], [], "k:", lw=1, label="small-strain Terzaghi")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("settlement / initial height [-]")
    ax.legend(fontsize=8)
    ax.set_title("soft 10 m columns (M = 1200 kPa, k = 2e-3 m/s)")
    fig.savefig(os.path.join(out, "large_strain.png"), dpi=90)
    plt.close(fig)
    header = ("final strain", "load", "q [kPa]", "cell [m]", "points per cell", "max settlement error",
              "max pore pressure error / q", "largest backward step")
    notes = ("Settlement error over the frames from the end of the 25 s ramp on, relative to the final "
             "settlement; pore pressure error at the sensors relative to the load; the largest decrease "
             "of the settlement between frames, relative to the final settlement.  The dotted lines "
             "(small-strain theory) show how far the large-strain answer is from Terzaghi's.")
    return header, rows, notes


def _fem_compare(name, scene, r):
    """(times after the first tenth, MPM settlements, FEM settlements, max |dp| / q) of a run."""
    ref = load_reference(reference_path(name))
    t = np.asarray(r.times)
    n = len(t)
    np.testing.assert_allclose(t, ref["times"][:n])
    later = t > first_tenth(getattr(jmpm.scenes, name)())
    q, _ = load_scale(scene)
    dp = np.max(np.abs(np.asarray(r.pore_pressure)[later] - ref["pore_pressure"][:n][later])) / q
    return t, np.asarray(r.settlements), ref["settlements"][:n], later, dp


@case("fem", "MPM against the FEM reference")
def fem(out):
    runs = [("seed_column", "explicit", *column_run("explicit")), ("seed_column", "implicit", *column_run("implicit"))]
    strip = jmpm.scenes.strip_footing(integrator="implicit", dt=5.0, t_end=200.0)
    runs.append(("strip_footing", "implicit", strip, jmpm.simulate(jmpm.Params(), strip)))
    bank = jmpm.scenes.bank_load(integrator="implicit", dt=5.0, t_end=300.0)
    runs.append(("bank_load", "implicit", bank, jmpm.simulate(jmpm.Params(), bank)))
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), constrained_layout=True)
    rows = []
    for name, integrator, scene, r in runs:
        t, s, s_fem, later, dp = _fem_compare(name, scene, r)
        names = [g.name or f"gauge {i}" for i, g in enumerate(scene.gauges)]
        if name == "bank_load":  # the crest moves little: against the loaded gauge's settlement
            errs = np.max(np.abs(s - s_fem)[later] / np.abs(s_fem[later, :1]), axis=0)
        else:
            errs = np.max(np.abs(s[later] / s_fem[later] - 1), axis=0)
        for i, g in enumerate(names):
            if name == "strip_footing" and g not in ("centre", "edge"):
                continue
            rows.append((name, integrator, f"{scene.time_step:.3g}", f"{t[-1]:.0f}", g, pct(errs[i]), pct(dp)))
        ax = axes[("seed_column", "strip_footing", "bank_load").index(name)]
        if name == "seed_column" and integrator == "implicit":
            ax.plot(t[::10], 1e3 * s[::10, 0], "s", mfc="none", ms=4, label="jmpm, implicit")
            continue
        for i, g in enumerate(names):
            ax.plot(t, 1e3 * s_fem[:, i], "-", color=f"C{i}", lw=1, label=f"FEM, {g}")
            every = max(1, len(t) // 25)
            ax.plot(t[::every], 1e3 * s[::every, i], "o", mfc="none", ms=4, color=f"C{i}", label=f"jmpm, {g}")
        ax.set_title(f"{name} ({integrator})" if name != "seed_column" else "seed_column")
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.set_ylabel("settlement [mm]")
        ax.legend(fontsize=7)
    fig.savefig(os.path.join(out, "fem.png"), dpi=90)
    plt.close(fig)
    header = ("scene", "integrator", "dt [s]", "to t [s]", "gauge", "max settlement difference",
              "max pore pressure difference / load")
    notes = ("The FEM reference: Taylor-Hood triangles, BDF2, sparse direct solves, on the same scenes "
             "(`jmpm.fem`, histories stored in the package).  Differences over every frame after the first "
             "tenth of the loading, relative to the FEM settlement (bank_load: to the loaded gauge's, the "
             "crest moves little) and to the load.")
    return header, rows, notes


class Mandel:
    """Mandel's problem in plane strain (Cheng and Detournay 1988, Abousleiman et al. 1996): a
    specimen 2a x 2b between rigid smooth impermeable plates, drained on its free sides x = +-a,
    the plates pushed together by a force 2F [kN/m] applied at t = 0 and held.  Incompressible
    grains (Biot alpha = 1), the pore water of bulk modulus Kf [kPa] filling the porosity n;
    written here from the papers, apart from the solver.

    p(x, t) = 2 F B (1 + nu_u) / (3 a) sum_n sin(a_n) / (a_n - sin a_n cos a_n)
              (cos(a_n x / a) - cos a_n) exp(-a_n^2 c t / a^2)
    settlement of the plate s(t) = F b / (G a) [(1 - nu) / 2 - (1 - nu_u) sum_n sin a_n cos a_n /
              (a_n - sin a_n cos a_n) exp(-a_n^2 c t / a^2)]
    with tan a_n = (1 - nu) / (nu_u - nu) a_n, B and nu_u the undrained Skempton coefficient and
    Poisson's ratio, c = 2 kappa B^2 G (1 - nu) (1 + nu_u)^2 / (9 (1 - nu_u) (nu_u - nu)), kappa = k / gamma_w.
    """

    def __init__(self, E, nu, k, porosity, Kf, gamma_w, a, b, F, n_terms=200):
        from scipy.optimize import brentq  # scipy is a dependency of the fem extra this script needs

        G, K = E / (2 * (1 + nu)), E / (3 * (1 - 2 * nu))
        M_biot = Kf / porosity
        K_u = K + M_biot
        self.B, self.nu_u = M_biot / K_u, (3 * K_u - 2 * G) / (2 * (3 * K_u + G))
        self.c = (2 * (k / gamma_w) * self.B**2 * G * (1 - nu) * (1 + self.nu_u) ** 2
                  / (9 * (1 - self.nu_u) * (self.nu_u - nu)))
        C = (1 - nu) / (self.nu_u - nu)
        g = lambda x: math.sin(x) - C * x * math.cos(x)  # noqa: E731
        eps = 1e-12
        self.alpha = np.array([brentq(g, n * math.pi + (eps if n else 1e-6), n * math.pi + math.pi / 2 - eps)
                               for n in range(n_terms)])
        self.G, self.nu, self.a, self.b, self.F = G, nu, a, b, F
        self.p0 = F * self.B * (1 + self.nu_u) / (3 * a)

    def _decay(self, t):
        t = np.atleast_1d(np.asarray(t, float))[:, None]
        return np.exp(-self.alpha**2 * self.c * np.maximum(t, 0.0) / self.a**2)

    def pressure(self, x, t):
        """(n_t, n_x) excess pore pressure [kPa] at x [m] from the centre, t [s] after the load."""
        al = self.alpha
        w = np.sin(al) / (al - np.sin(al) * np.cos(al))
        shape = np.cos(np.outer(np.atleast_1d(x), al) / self.a) - np.cos(al)  # (n_x, n_terms)
        return 2 * self.F * self.B * (1 + self.nu_u) / (3 * self.a) * (self._decay(t) * w) @ shape.T

    def settlement(self, t):
        """(n_t,) settlement of the plate [m, positive downward], t [s] after the load."""
        al = self.alpha
        w = np.sin(al) * np.cos(al) / (al - np.sin(al) * np.cos(al))
        return self.F * self.b / (self.G * self.a) * ((1 - self.nu) / 2 - (1 - self.nu_u) * (self._decay(t) @ w))

    def ramped(self, fn, t, t_ramp, n=64):
        """`fn` (`pressure` or `settlement` as a function of t alone) for the force ramped linearly
        over t_ramp [s] instead of applied at once: by superposition, the mean of the step response
        over the ramp's start times (midpoint rule with n points)."""
        t = np.atleast_1d(np.asarray(t, float))
        out = 0.0
        for tau in (np.arange(n) + 0.5) / n * t_ramp:
            started = (t > tau).reshape((-1,) + (1,) * (np.ndim(fn(t)) - 1))
            out = out + np.where(started, fn(t - tau), 0.0)
        return out / n


MANDEL = dict(a=1.0, b=1.0, F=10.0, t_ramp=1.0, t_end=60.0)  # m, m, kN/m, s, s
MANDEL_X = (0.05, 0.25, 0.45, 0.65, 0.85, 0.95)  # m: the sensors, at cell centres of both grids


def mandel_scene(h):
    """The quarter specimen a x b (x = 0, y = 0 symmetry planes: rollers, impermeable), its top the
    grid's top wall (impermeable) under a smooth rigid plate in force control, its right face free
    and so drained; the implicit mode at dt = 0.5 s.  The grid reaches 0.4 a beyond the face: the
    points' domains spill into the first cell beyond it, and a face is a drained free surface only
    where an empty cell follows (with one cell of a/5 to the grid's wall it stayed undrained)."""
    a, b = MANDEL["a"], MANDEL["b"]
    return jmpm.Scene(
        grid=jmpm.Grid(cell_size=h, shape=(round(1.4 * a / h), round(b / h))),
        bodies=(jmpm.Rectangle(0.0, 0.0, a, b),), material=jmpm.Material(E=1.0e4, nu=0.3, k=7.3e-6),
        walls=jmpm.Walls(left="roller", right="roller", bottom="roller", top="free"),
        drainage=jmpm.Drainage(left=False, right=False, bottom=False, top=False),
        footings=(jmpm.RigidFooting(0.0, a, force=jmpm.Ramp(MANDEL["F"], MANDEL["t_ramp"]), name="plate"),),
        sensors=tuple((x, 0.5 * b - 0.5 * h) for x in MANDEL_X),
        integrator="implicit", dt=0.5, t_end=MANDEL["t_end"], output_interval=1.0, name="mandel")


@case("mandel", "Mandel's problem")
def mandel(out):
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    rows = []
    for n, h in enumerate((0.2, 0.1)):
        scene = mandel_scene(h)
        m = scene.material
        ref = Mandel(m.E, m.nu, m.k, m.porosity, m.Kf, m.rho_w * scene.g, MANDEL["a"], MANDEL["b"], MANDEL["F"])
        r = jmpm.simulate(jmpm.Params(), scene)
        t = np.asarray(r.times)
        later = t >= 2 * MANDEL["t_ramp"]
        p = np.asarray(r.pore_pressure)
        p_ref = ref.ramped(lambda tt, ref=ref: ref.pressure(MANDEL_X, tt), t, MANDEL["t_ramp"])
        s = np.asarray(r.footing_settlement[:, 0])
        s_ref = ref.ramped(ref.settlement, t, MANDEL["t_ramp"])
        peak, peak_ref = p[:, 0].max() / ref.p0, p_ref[:, 0].max() / ref.p0
        rows.append((f"a/{MANDEL['a'] / h:.0f}", scene.n_steps, f"{peak:.3f}", f"{peak_ref:.3f}",
                     pct(np.max(np.abs(p[later] - p_ref[later])) / ref.p0),
                     pct(np.max(np.abs(s[later] / s_ref[later] - 1)))))
        T = ref.c * t / MANDEL["a"] ** 2
        if h == 0.1:
            for j in (0, 2, 4):
                ax1.plot(T, p[:, j] / ref.p0, "o", ms=3, mfc="none", color=f"C{j}", label=f"jmpm, x = {MANDEL_X[j]:g} a")
                ax1.plot(T, p_ref[:, j] / ref.p0, "-", lw=1, color=f"C{j}")
            ax2.plot(T, 1e3 * s_ref, "k-", lw=1, label="Mandel")
        ax2.plot(T, 1e3 * s, "os"[n], ms=3, mfc="none", color=f"C{n}", label=f"jmpm, h = a/{MANDEL['a'] / h:.0f}")
    ax1.axhline(1.0, color="0.6", lw=0.8, ls=":")
    ax1.plot([], [], "k-", lw=1, label="Mandel")
    ax1.set_xlabel("c t / a² [-]")
    ax1.set_ylabel("excess pore pressure / p0 [-]")
    ax1.legend(fontsize=8)
    ax1.set_title("h = a/10; above 1 at the centre: the Mandel-Cryer effect", fontsize=9)
    ax2.set_xlabel("c t / a² [-]")
    ax2.set_ylabel("settlement of the plate [mm]")
    ax2.legend(fontsize=8)
    fig.savefig(os.path.join(out, "mandel.png"), dpi=90)
    plt.close(fig)
    header = ("cell", "implicit steps", "peak p / p0 at the centre", "Mandel's", "max pore pressure error / p0",
              "max settlement error")
    notes = (f"E = 10 MPa, nu = 0.3, k = 7.3e-6 m/s, n = 0.4, Kf = 2.2 GPa (B = {ref.B:.4f}, nu_u = {ref.nu_u:.4f}); "
             f"a = b = 1 m, F = 10 kN/m on the quarter model, ramped over 1 s (the reference superposes its step "
             f"response over the ramp); c = {ref.c:.4g} m2/s, p0 = F B (1 + nu_u) / (3 a) = {ref.p0:.3f} kPa.  "
             "Errors over the frames from t = 2 s on, at the six sensors from x = 0.05 a to 0.95 a.")
    return header, rows, notes


# the strip runs of the prandtl case: (soil, E / c, B / h, implicit steps per frame, settlement / B); the
# stiff soils are pushed just past their knee (near 0.006 B), the soft one past its own (near 0.06 B)
PRANDTL_RUNS = (("smooth", 3000.0, 5, 0, 0.015), ("smooth", 3000.0, 10, 0, 0.015), ("smooth", 3000.0, 10, 1, 0.015),
                ("smooth", 300.0, 5, 0, 0.1), ("smooth", 300.0, 10, 0, 0.1), ("cphi", 3000.0, 10, 0, 0.03))


def _fem_curve(case, stiffness):
    """The small-strain elasto-plastic FEM (`jmpm.fem.footing.strip_footing`, graded P2 mesh) on the
    MPM's domain and soil: (settlement / B, q / c, q_c / c by its plateau rule)."""
    phi, rough = bearing_capacity.CASES[case]
    width, depth = bearing_capacity.layer(phi)
    soil = plastic.MohrCoulombSoil(E=stiffness * bearing_capacity.C, nu=0.3, cohesion=bearing_capacity.C,
                                   friction_angle=phi)
    r = fem_footing.strip_footing(soil, half_width=0.5, rough=rough, extent=width / 0.5, depth=depth / 0.5)
    return r.settlement, r.pressure / bearing_capacity.C, r.collapse_pressure / bearing_capacity.C


@case("prandtl", "Bearing capacity (Prandtl)")
def prandtl(out):
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    panels = {("smooth", 3000.0): axes[0], ("smooth", 300.0): axes[1], ("cphi", 3000.0): axes[2]}
    rows = []
    for (case, stiff), ax in panels.items():
        ref = bearing_capacity.n_c(bearing_capacity.CASES[case][0])
        s, q, q_c = _fem_curve(case, stiff)
        ax.plot(s, q / ref, "k-", lw=1.2, label="FEM, small strain", zorder=5)  # above the MPM curves it meets
        rows.append((case, f"{stiff:g}", "FEM small strain (P2, graded)", "-", f"{q_c:.3f}", f"{q_c / ref - 1:+.2%}"))
        ax.axhline(1.0, color="k", lw=0.8, ls=":", label="c N_c")
    for n, (case, stiff, cells, implicit, settlement) in enumerate(PRANDTL_RUNS):
        phi, rough = bearing_capacity.CASES[case]
        scene = bearing_capacity.strip(cells, phi, rough, stiff, implicit_steps=implicit, settlement=settlement)
        s, q = footing_curve(jmpm.simulate(jmpm.Params(), scene))
        ref = bearing_capacity.n_c(phi)
        q_c = collapse_load(s, q) / bearing_capacity.C
        how = "MPM implicit" if implicit else "MPM explicit"
        rows.append((case, f"{stiff:g}", how, f"B/{cells}", f"{q_c:.3f}", f"{q_c / ref - 1:+.2%}"))
        panels[case, stiff].plot(s, q / bearing_capacity.C / ref, "s--" if implicit else "o-", ms=3, mfc="none",
                                 color=f"C{n}", label=f"{how}, h = B/{cells}")
    # the large-deformation FEM on the soft soil (uniform cells of B/10): the geometric hardening
    r = fem_plastic._push("smooth", 300.0, 10, "straight", 0.002, 0.1)
    panels["smooth", 300.0].plot(r["s"], np.asarray(r["q"]) / bearing_capacity.n_c(0.0), "k--", lw=1.2,
                                 label="FEM, large deformation (h = B/10)")
    titles = {("smooth", 3000.0): "Tresca, E = 3000 c", ("smooth", 300.0): "Tresca, E = 300 c",
              ("cphi", 3000.0): "phi = 20 deg, E = 3000 c"}
    for key, ax in panels.items():
        ax.set_title(f"smooth strip, {titles[key]}", fontsize=9)
        ax.set_xlabel("settlement / footing width B [-]")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("mean footing pressure / (c N_c) [-]")
    fig.savefig(os.path.join(out, "prandtl.png"), dpi=90)
    plt.close(fig)
    header = ("soil", "E / c", "model", "cell", "collapse q_c / c", "against c N_c")
    notes = ("A smooth rigid strip B = 1 m wide (half model, the edge on a node) on a dry weightless layer 2.5 m "
             "wide and 2 m deep (4 m by 2.5 m for phi = 20 deg), c = 10 kPa, nu = 0.3, associated flow, B-bar; "
             "pushed at the quasi-static rate of each soil with pure FLIP (explicit) or one implicit step per "
             "frame; the curve is each frame's mean pressure over the loaded width at its mean settlement "
             "(`jmpm.analysis.bearing.footing_curve`).  The collapse load of every curve is read by one rule, "
             "whatever the soil's stiffness: the load where the tangent stiffness falls below 5% of the initial "
             "one (`jmpm.analysis.bearing.collapse_load`); the small-strain FEM's by its plateau rule (tangent "
             "below 0.1% of the initial).  N_c = 2 + pi for Tresca, (N_q - 1) cot phi with "
             "N_q = exp(pi tan phi) tan^2(45 + phi/2) otherwise.  Past the knee the large-deformation curves "
             "(MPM and FEM alike) keep rising: the footing sinks into the heaved soil beside it, which a "
             "small-strain analysis leaves out.  `benchmarks/bearing_capacity.py` runs the refinement study "
             "(B/5 ... B/40, rough footings, the observed order).")
    return header, rows, notes


@case("slope", "Slope stability (Bishop)")
def slope(out):
    F_b, (xc, yc, R) = test_slope.critical_circle(test_slope.C, test_slope.PHI, test_slope.RHO * test_slope.G)
    scene = test_slope.slope_scene()
    rows, failing = [], None
    for frac in (0.95, 1.05):
        fails, r = test_slope.fails(scene, frac * F_b)
        s = np.asarray(r.settlements[:, 0])
        rows.append((f"{frac:.2f} F_Bishop = {frac * F_b:.3f}", f"{1e3 * (s[-1] - s[2]):.2f}",
                     "fails" if fails else "at rest"))
        if fails:
            failing = r
    fig, ax = plt.subplots(figsize=(9, 3.4), constrained_layout=True)
    if failing is not None:
        x = np.asarray(failing.fields["x"][-1])
        e = np.asarray(failing.fields["eq_plastic_strain"][-1])
        sc = ax.scatter(x[:, 0], x[:, 1], c=e, s=4, cmap="viridis")
        fig.colorbar(sc, ax=ax, label="equivalent plastic strain [-]", shrink=0.8)
        band = e > 0.2 * e.max()
        d = float(np.median(np.abs(np.hypot(x[band, 0] - xc, x[band, 1] - yc) - R)))
        notes_band = f"; the plastic band's median distance from Bishop's critical circle: {d:.2f} m"
    else:
        notes_band = ""
    a = np.linspace(0, 2 * math.pi, 721)
    cx, cy = xc + R * np.cos(a), yc + R * np.sin(a)
    keep = cy < test_slope.ground(cx)
    ax.plot(np.where(keep, cx, np.nan), np.where(keep, cy, np.nan), "r--", lw=1.5, label="Bishop's critical circle")
    xs = np.linspace(0, test_slope.X_END, 200)
    ax.plot(xs, test_slope.ground(xs), "k-", lw=0.8, label="initial surface")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title(f"strengths divided by {1.05 * F_b:.3f} (1.05 x Bishop's factor of safety {F_b:.3f})")
    fig.savefig(os.path.join(out, "slope.png"), dpi=90)
    plt.close(fig)
    header = ("strength reduction factor", "face movement over the last 6 s [mm]", "outcome")
    notes = (f"A 5 m high 1:2 dry slope, c = {test_slope.C:g} kPa, phi = {test_slope.PHI:g} deg, 0.5 m cells, "
             f"damped gravity loading for 8 s with c / F and tan(phi) / F.  Bishop's simplified method over a "
             f"search of circles (computed in the test, independently of the solver): F = {F_b:.3f}.  The run "
             f"fails when its face keeps moving (more than 2 mm over the last 6 s){notes_band}.")
    return header, rows, notes


@case("granular_collapse", "Granular column collapse")
def granular_collapse(out):
    L0 = test_granular_collapse.L0
    heights = (0.6, 2.1)  # y / L0 shown of the two columns: the panels at one scale
    fig, axes = plt.subplots(2, 1, figsize=(7, 4.2), constrained_layout=True, sharex=True,
                             gridspec_kw={"height_ratios": heights})
    rows = []
    for ax, a, top in zip(axes, (0.5, 2.0), heights):
        spread, height, creep, r = test_granular_collapse.collapse(a)
        lube_runout = 1.2 * a if a < 1.8 else 1.9 * a ** (2 / 3)
        band = f"{1.2 * a:.2f} .. {1.9 * a ** (2 / 3):.2f}" if a >= 1.8 else f"{lube_runout:.2f}"
        h_ref = f"{a:.2f} (top left in place)" if a < 1.15 else f"{a ** (1 / 3) / 1.42:.2f} .. {a ** 0.4:.2f}"
        rows.append((f"{a:g}", f"{spread:.2f}", band, f"{height:.2f}", h_ref, pct(abs(creep) / spread, 2)))
        x0, x = np.asarray(r.fields["x"][0]), np.asarray(r.fields["x"][-1])
        ax.plot(x0[:, 0] / L0, x0[:, 1] / L0, ".", ms=1, color="0.75", label="initial column")
        ax.plot(x[:, 0] / L0, x[:, 1] / L0, ".", ms=1, color="C0", label="deposit at rest")
        ax.axvline(1 + lube_runout, color="r", ls="--", lw=1, label="Lube et al. runout")
        ax.set_ylabel("y / L0 [-]")
        ax.set_xlim(0.0, 4.3)
        ax.set_ylim(0.0, top)
        ax.set_aspect("equal")
        ax.set_title(f"a = H0 / L0 = {a:g}", fontsize=9)
        ax.legend(fontsize=7, loc="upper right", markerscale=6)
    axes[-1].set_xlabel("x / L0 [-]")
    fig.savefig(os.path.join(out, "granular_collapse.png"), dpi=90)
    plt.close(fig)
    header = ("a = H0/L0", "runout (L - L0)/L0", "Lube et al. fit(s)", "final height H/L0",
              "experiments' heights", "creep in the last 0.2 s / runout")
    notes = ("Dry cohesionless Mohr-Coulomb (phi = 30 deg, no dilation), L0 = 0.2 m, 0.02 m cells, rough floor, "
             "smooth back wall.  Lube et al. (2005): runout 1.2 a for a < 1.8, 1.9 a^(2/3) for a > 2.8 (a = 2 lies "
             "between the regimes and the data between the two fits); final height H0 for a < 1.15; for a = 2 "
             "the two-dimensional experiments' final heights span a^(1/3)/1.42 .. a^0.4.  The dashed line at "
             "a = 2 is the 1.9 a^(2/3) fit.")
    return header, rows, notes


def write_case(name, out, info):
    title, fn = CASES[name]
    t0 = time.perf_counter()
    header, rows, notes = fn(out)
    wall = time.perf_counter() - t0
    text = (f"![{title}](generated/{name}.png)\n\n{table(header, rows)}\n\n{notes}\n\n"
            f"<small>Generated by `python benchmarks/verification_report.py --cases {name}` in {wall:.0f} s on "
            f"{info}.</small>\n")
    with open(os.path.join(out, f"{name}.txt"), "w") as fh:
        fh.write(text)
    print(f"{name}: {wall:.0f} s", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "verification", "generated"))
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    info = stamp()
    for name in a.cases.split(","):
        if name not in CASES:
            ap.error(f"unknown case {name!r}: one of {', '.join(CASES)}")
        write_case(name, a.out, info)


if __name__ == "__main__":
    main()
