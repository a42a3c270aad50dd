"""The axisymmetric checks' numbers (tests/verification/test_axisymmetric.py), printed: the column against
the plane-strain one and Terzaghi, Lame's cylinder, Barron's drain at two spacings and cell sizes, with
the soil laterally confined (Barron's assumption) and free to move radially (the coupled problem), the
drain with a smear zone against Hansbo's solution (tests/verification/test_vertical_drain.py), and the
comparisons with the axisymmetric FEM reference; B-bar against locking as nu approaches 1/2.

    PYTHONPATH=src python benchmarks/axisymmetric.py
"""

import sys
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "verification"))

import test_axisymmetric as t  # noqa: E402  (the tests' scenes and contributions)
import test_vertical_drain as vd  # noqa: E402

import jmpm  # noqa: E402
from jmpm.analysis.analytic import Terzaghi  # noqa: E402


def column():
    for integrator in ("explicit", "implicit"):
        plane = jmpm.simulate(jmpm.Params(), t._column_scene(integrator, 0.0, "plane_strain"))
        th = Terzaghi.for_scene(t._column_scene(integrator, 0.0, "plane_strain"))
        s_p = np.asarray(plane.settlement)[1:]
        s_th = th.settlement(np.asarray(plane.times)[1:])
        print(f"column {integrator}: plane strain vs Terzaghi max {np.max(np.abs(s_p / s_th - 1)):.2e}")
        for x0 in (0.0, 5.0):
            axi = jmpm.simulate(jmpm.Params(), t._column_scene(integrator, x0, "axisymmetric"))
            s_a = np.asarray(axi.settlement)[1:]
            print(f"  x0 = {x0:g} m: axisymmetric vs plane strain max {np.max(np.abs(s_a / s_p - 1)):.2e}, vs Terzaghi "
                  f"{np.max(np.abs(s_a / s_th - 1)):.2e}, pore pressure max |diff| "
                  f"{np.max(np.abs(np.asarray(axi.pore_pressure) - np.asarray(plane.pore_pressure))):.2e} kPa")


def cylinder():
    for integrator in ("implicit", "explicit"):
        scene = t._cylinder(integrator)
        r = jmpm.simulate(jmpm.Params(), scene)
        x = np.asarray(jmpm.discretize(scene).x0_p)
        u, sig = np.asarray(r.final.u_p), np.asarray(r.final.sigma_p)
        u_ex, _, _ = t._lame(x[:, 0])
        h = scene.grid.cell_size
        cell = np.floor((x[:, 0] - t.A_IN) / h).astype(int)
        n_c = int(cell.max()) + 1
        mean = [np.bincount(cell, sig[:, i], n_c) / np.bincount(cell, None, n_c) for i in range(4)]
        _, srr, stt = t._lame(t.A_IN + (np.arange(n_c) + 0.5) * h)
        print(f"Lame {integrator}: u_r max rel {np.max(np.abs(u[:, 0] / u_ex - 1)):.2e}, cell sigma_rr max "
              f"|err|/P {np.max(np.abs(mean[0] - srr)) / t.P_IN:.2e}, sigma_tt max rel {np.max(np.abs(mean[3] / stt - 1)):.2e}")


def locking():
    """Lame's cylinder, implicit, as Poisson's ratio approaches 1/2: the worst point's radial
    displacement error with and without the axisymmetric B-bar."""
    for nu in (0.3, 0.49, 0.4999):
        errs = []
        for anti_locking in ("none", "bbar"):
            scene = t._cylinder("implicit", nu=nu).replace(anti_locking=anti_locking)
            r = jmpm.simulate(jmpm.Params(), scene)
            x = np.asarray(jmpm.discretize(scene).x0_p)
            errs.append(np.max(np.abs(np.asarray(r.final.u_p)[:, 0] / t._lame(x[:, 0], nu=nu)[0] - 1)))
        print(f"cylinder nu = {nu:g}: u_r worst error without B-bar {errs[0]:.2e}, with {errs[1]:.2e}")


def drain():
    for r_e, h in ((0.5, 0.05), (0.5, 0.025), (1.0, 0.05), (1.0, 0.025)):
        for confined in (True, False):
            scene, th, s_final = t._unit_cell(r_e, h)
            if not confined:  # the coupled problem: radial motion free, only the top rigid
                scene = scene.replace(boundary=(t.EqualStrainCell(radial=False),))
            r = jmpm.simulate(jmpm.Params(), scene)
            U, U_b = np.asarray(r.settlement) / s_final, th.degree_of_consolidation(np.asarray(r.times))
            sel = (U_b >= 0.1) & (U_b <= 0.9)
            print(f"Barron n = {r_e / 0.1:g}, h = {h:g} m, {'confined' if confined else 'radially free'}: U max rel "
                  f"{np.max(np.abs(U[sel] / U_b[sel] - 1)):.2e}, max |dU| {np.max(np.abs(U[sel] - U_b[sel])):.2e}")


def smear():
    for r_e in (0.5, 1.0):
        for h in (0.05, 0.025, 0.0125):
            tt, U, th = vd.degree_of_consolidation(r_e, h)
            U_h = th.degree_of_consolidation(tt)
            sel = (U_h >= 0.1) & (U_h <= 0.9)
            print(f"Hansbo n = {r_e / vd.R_W:g}, s = 2, k/k_s = 3 (mu {th.mu:.4f}), h = {h:g} m: "
                  f"U max rel {np.max(np.abs(U[sel] / U_h[sel] - 1)):.2e}, max |dU| {np.max(np.abs(U[sel] - U_h[sel])):.2e}, "
                  f"t50 / theory - 1 {vd.t50(tt, U) / th.time_for(0.5) - 1:+.2e}")
    t_s, U_s, th_s = vd.degree_of_consolidation(0.5, 0.025)
    t_b, U_b, _ = vd.degree_of_consolidation(0.5, 0.025, ratio=1.0)
    expected = th_s.mu / vd.BarronEqualStrain(vd.R_W, 0.5, th_s.k, th_s.M, th_s.gamma_w).mu
    print(f"Hansbo n = 5, h = 0.025 m: t50 smear / t50 Barron {vd.t50(t_s, U_s) / vd.t50(t_b, U_b):.4f}, closed form "
          f"{expected:.4f}")


def fem_reference():
    from jmpm import fem  # (the fem extra: scikit-fem)

    col = [fem.simulate(jmpm.Params(), t._column_scene("implicit", 0.0, g)) for g in ("axisymmetric", "plane_strain")]
    print(f"FEM column: axisymmetric vs plane strain max rel "
          f"{np.max(np.abs(col[0].settlements[1:] / col[1].settlements[1:] - 1)):.2e}")
    exact = 10.0 * 4.0 / 10000.0
    print(f"free cylinder, drained settlement / (q H / E) - 1: FEM "
          f"{float(fem.simulate(jmpm.Params(), t._free_cylinder()).settlement[-1]) / exact - 1:.2e}, MPM "
          f"{float(jmpm.simulate(jmpm.Params(), t._free_cylinder()).settlement[-1]) / exact - 1:.2e}")
    scene = t._circular_load()
    m, f = jmpm.simulate(jmpm.Params(), scene), fem.simulate(jmpm.Params(), scene, refine=2)
    s_m, s_f = np.asarray(m.settlement), np.asarray(f.settlement)
    print(f"circular load: MPM vs FEM settlement max |diff| / max {np.max(np.abs(s_m - s_f)) / np.max(np.abs(s_f)):.2e}, "
          f"final {s_m[-1] / s_f[-1] - 1:+.2e}; pore pressure max |diff| / q "
          f"{np.max(np.abs(np.asarray(m.pore_pressure) - np.asarray(f.pore_pressure))) / 20.0:.2e}")


if __name__ == "__main__":
    column()
    cylinder()
    locking()
    drain()
    smear()
    fem_reference()
