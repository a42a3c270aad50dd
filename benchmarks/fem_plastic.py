"""Convergence of the elasto-plastic FEM reference (`jmpm.fem.footing`, `jmpm.fem.slope`).

    python benchmarks/fem_plastic.py [--refinements 1 2 4] [--cases smooth rough c-phi slope circular-smooth circular-rough]

Footings: the collapse pressure of a rigid strip footing (half-width 1 m, `strip_footing`'s plateau
rule) on weightless Tresca soil (s_u = 10 kPa, E = 3000 s_u, nu = 0.49), smooth and rough, against
Prandtl's (2 + pi) s_u, and on weightless c-phi soil (c = 10 kPa, phi = 20 deg, associated,
E = 3000 c, nu = 0.3) against c N_c.  Circular footings (`circular_footing`, axisymmetric, radius 1 m,
the same meshes in radii and the same Tresca soil), smooth and rough, against Eason and Shield's
(1960) 5.69 s_u and 6.05 s_u.  Slope: the factor of safety by strength reduction of the
slope of tests/verification/test_slope.py (c = 10 kPa, phi = 25 deg, gamma = 19.62 kN/m^3, 1:2,
5 m high; elements of 1 m / k) against that test's Bishop's simplified method.  Prints one row per
case and refinement k (every element halved per doubling): the value, its relative error, the
observed order log2(e_k / e_2k) between successive refinements (footings), the wall time and, from
the third refinement on, the Richardson extrapolation of the last three values (their own order
p = log2((v_k - v_k/2) / (v_2k - v_k)), v + (v_2k - v_k) / (2^p - 1); blank where the differences
do not shrink); then a JSON line.

    python benchmarks/fem_plastic.py --updated [--cells 10 20] [--stiffness 300 3000]
        [--cases smooth rough circular-smooth] [--increment 0.001] [--to 0.1] [--geometry straight]
        [--out out/fem_updated.json]

Large deformation against small strain: the rigid footing of width B = 1 m (half model, half-width
0.5 m) on the MPM benchmark's domain (benchmarks/bearing_capacity.py: 2.5 m wide, 2 m deep, rollers
on the sides, fixed base) meshed with square cells of B / n (four triangles each) in weightless
Tresca soil (c = 10 kPa, nu = 0.3, E = stiffness x c), pushed by increments of `--increment` x B
(halved where Newton fails) to `--to` x B, or until the updated-Lagrangian mesh would turn an
element inside out (the stop is printed); Newton to 1e-3 of the forces; the small-strain push
stops at `strip_footing`'s collapse rule (slope below 1e-3 of the first), flat from there.  For
each path, the pressure F / b and, for the smooth footing (whose edge node slides outward with the
soil it is glued to, widening the loaded width), F / (b + u_x at the edge); its values at
s/B = 0.005 ... 0.1 and its slopes d(q/c)/d(s/B) over 0.01-0.03, 0.02-0.05 and 0.05-0.1 (where
reached), and one JSON object per run into --out.
"""

import argparse
import json
import math
import os
import sys
import time

import numpy as np

from jmpm.fem import footing, plastic, slope, updated

PHI = 20.0
N_Q = math.exp(math.pi * math.tan(math.radians(PHI))) * math.tan(math.radians(45.0 + PHI / 2.0)) ** 2
N_C = (N_Q - 1.0) / math.tan(math.radians(PHI))
S_U = 10.0
FOOTINGS = {
    "smooth": (plastic.MohrCoulombSoil(E=3000 * S_U, nu=0.49, cohesion=S_U), False, (2 + math.pi) * S_U),
    "rough": (plastic.MohrCoulombSoil(E=3000 * S_U, nu=0.49, cohesion=S_U), True, (2 + math.pi) * S_U),
    "c-phi": (plastic.MohrCoulombSoil(E=3000 * S_U, nu=0.3, cohesion=S_U, friction_angle=PHI), False, N_C * S_U),
}
# circular footings on the Tresca soil: Eason & Shield's (1960) N_c, smooth and rough
CIRCULAR = {"circular-smooth": (False, 5.69 * S_U), "circular-rough": (True, 6.05 * S_U)}
CASES = ["smooth", "rough", "c-phi", "slope", "circular-smooth", "circular-rough"]


def _slope():
    """(the slope's soil, ground polyline, Bishop's factor of safety) of tests/verification/test_slope.py."""
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "verification"))
    import test_slope as t  # (the slope test's geometry and its independent Bishop search, not a package)

    soil = plastic.MohrCoulombSoil(E=2e4, nu=0.3, cohesion=t.C, friction_angle=t.PHI, unit_weight=t.RHO * t.G)
    ground = ((0.0, t.Y_CREST), (t.CREST, t.Y_CREST), (t.TOE, t.Y_TOE), (t.X_END, t.Y_TOE))
    return soil, ground, t.critical_circle(t.C, t.PHI, t.RHO * t.G)[0]


def _value(case, k):
    """(value, exact, dofs) of one case on refinement k."""
    if case == "slope":
        soil, ground, F_b = _slope()
        r = slope.slope_factor_of_safety(soil, ground, refinement=k, cell=1.0)
        return r.factor_of_safety, F_b, r.n_dofs
    if case in CIRCULAR:
        rough, exact = CIRCULAR[case]
        r = footing.circular_footing(FOOTINGS["smooth"][0], rough=rough, refinement=k)
    else:
        soil, rough, exact = FOOTINGS[case]
        r = footing.strip_footing(soil, rough=rough, refinement=k)
    if not r.plateau:
        raise RuntimeError(f"{case}, refinement {k}: no plateau")
    return r.collapse_pressure, exact, r.n_dofs


def _richardson(v):
    """The Richardson extrapolation of three values on refinements k, 2k, 4k at their own order
    (nan with fewer values, or where the differences do not shrink with one sign)."""
    if len(v) < 3 or not (v[2] - v[1]) * (v[1] - v[0]) > 0 or abs(v[2] - v[1]) >= abs(v[1] - v[0]):
        return float("nan")
    p = math.log2((v[1] - v[0]) / (v[2] - v[1]))
    return v[2] + (v[2] - v[1]) / (2.0**p - 1.0)


UPDATED_CASES = {"smooth": (False, False), "rough": (True, False), "circular-smooth": (False, True),
                 "circular-rough": (True, True)}
READ_AT = (0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1)
INTERVALS = ((0.01, 0.03), (0.02, 0.05), (0.05, 0.1))


def _push(case, stiffness, n, geometry, increment, to):
    """One push of `updated`'s study (geometry None: small strain): the curve as a dict."""
    rough, axi = UPDATED_CASES[case]
    B, h = 1.0, 1.0 / n
    mesh = footing.tensor_mesh(h * np.arange(round(2.5 / h) + 1), h * np.arange(-round(2.0 / h), 1))
    soil = plastic.MohrCoulombSoil(E=stiffness * S_U, nu=0.3, cohesion=S_U)
    fp = footing.FootingProblem(soil, mesh, 0.5 * B, rough=rough, axisymmetric=axi, updated=geometry)
    # Newton's tolerance: on these uniform meshes the iterations in the plastic flow stall near
    # 1e-5 ... 1e-4 of the forces, Tresca points flipping between the main plane and an edge (a
    # residual that the next increment starts from, so it does not accumulate)
    fp.tol = 1e-3
    edge = 2 * np.flatnonzero(fp.top & np.isclose(fp.model.x[:, 0], 0.5 * B))[0]
    s, q, q_w, ds, stop, t0 = [0.0], [0.0], [0.0], increment * B, "reached", time.perf_counter()
    while s[-1] < to * B * (1 - 1e-9):
        try:
            ok = fp.try_step(min(s[-1] + ds, to * B))
        except updated.InvertedElement:
            stop = "an element would turn inside out"
            break
        if not ok:
            ds *= 0.5
            if ds < 1e-3 * increment * B:
                stop = "Newton fails"
                break
            continue
        width = 0.5 * B + fp.u[edge]  # the loaded width of the half model (the edge node's current x)
        s.append(fp.settlement)
        q.append(fp.pressure / S_U)
        q_w.append(fp.pressure / S_U * (0.5 * B / width) ** (2 if axi else 1))
        ds = min(2 * ds, increment * B)
        k0 = (q[1] - q[0]) / (s[1] - s[0])
        if geometry is None and (q[-1] - q[-2]) / (s[-1] - s[-2]) < 1e-3 * k0:  # small strain: flat from here on
            stop = "collapse (small strain: flat from here)"
            break
    return dict(case=case, stiffness=stiffness, n=n, geometry=geometry or "small strain", increment=increment,
                stop=stop, s_end=s[-1] / B, dofs=int(fp.model.ndof), wall_s=time.perf_counter() - t0,
                edge_slide=float(fp.u[edge]) / B, s=[x / B for x in s], q=q, q_width=q_w)


def _summary(r, key):
    s, q = np.array(r["s"]), np.array(r[key])
    if r["stop"].startswith("collapse"):
        s, q = np.append(s, r["s_end"] + 1.0), np.append(q, q[-1])
    at = " ".join(f"{np.interp(x, s, q):6.3f}" if x <= s[-1] + 1e-12 else "     -" for x in READ_AT)
    slopes = " ".join(f"{(np.interp(b, s, q) - np.interp(a, s, q)) / (b - a):6.2f}" if b <= s[-1] + 1e-12
                      else "     -" for a, b in INTERVALS)
    return f"{r['case']:15s} {r['stiffness']:5g} B/{r['n']:<3d} {r['geometry']:12s} {key:7s} {at}  {slopes}"


def updated_study(a):
    """The large-deformation study (module docstring): prints the table, appends to a.out."""
    rows = json.load(open(a.out)) if os.path.exists(a.out) else []
    print(f"{'case':15s} {'E/c':>5s} {'h':5s} {'path':12s} {'q':7s} "
          + " ".join(f"{x:6g}" for x in READ_AT) + "  " + " ".join(f"{a_}-{b_}" for a_, b_ in INTERVALS))
    for case in a.cases:
        for stiff in a.stiffness:
            for n in a.cells:
                for geometry in (None, a.geometry):
                    r = _push(case, stiff, n, geometry, a.increment, a.to)
                    rows.append(r)
                    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
                    with open(a.out, "w") as f:
                        json.dump(rows, f)
                    for key in ("q", "q_width") if not UPDATED_CASES[case][0] else ("q",):
                        print(_summary(r, key), flush=True)
                    print(f"    stop at s/B = {r['s_end']:.4f} ({r['stop']}), edge slide {r['edge_slide']:.4f} B, "
                          f"{r['dofs']} dofs, {r['wall_s']:.0f} s", flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--refinements", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--cases", nargs="+", default=None)
    ap.add_argument("--updated", action="store_true", help="the large-deformation study (module docstring)")
    ap.add_argument("--cells", type=int, nargs="+", default=[10, 20], help="--updated: B / h")
    ap.add_argument("--stiffness", type=float, nargs="+", default=[300.0, 3000.0], help="--updated: E / c")
    ap.add_argument("--increment", type=float, default=0.001, help="--updated: settlement increment / B")
    ap.add_argument("--to", type=float, default=0.1, help="--updated: final settlement / B")
    ap.add_argument("--geometry", default="straight", choices=["straight", "curved"], help="--updated: the mesh's")
    ap.add_argument("--out", default="out/fem_updated.json", help="--updated: the JSON file")
    a = ap.parse_args()
    if a.updated:
        a.cases = a.cases or ["smooth"]
        if not set(a.cases) <= set(UPDATED_CASES):
            ap.error(f"--updated: cases among {list(UPDATED_CASES)}")
        return updated_study(a)
    a.cases = a.cases or CASES
    if not set(a.cases) <= set(CASES):
        ap.error(f"cases among {CASES}")
    rows = []
    print(f"{'case':15s} {'k':>3s} {'dofs':>7s} {'value':>10s} {'exact':>10s} {'error':>8s} {'order':>6s} {'wall':>7s} "
          f"{'Richardson':>10s}")
    for case in a.cases:
        prev, values = None, []
        for k in a.refinements:
            t0 = time.perf_counter()
            v, exact, n = _value(case, k)
            wall = time.perf_counter() - t0
            e = v / exact - 1
            # (Bishop's simplified method is itself approximate: no order for the slope)
            order = math.log2(abs(prev) / abs(e)) if prev not in (None, 0.0) and e != 0 and case != "slope" \
                else float("nan")
            values.append(v)
            rich = _richardson(values[-3:]) if case != "slope" else float("nan")
            print(f"{case:15s} {k:3d} {n:7d} {v:10.4f} {exact:10.4f} {100 * e:+7.2f}% {order:6.2f} {wall:6.0f}s "
                  f"{rich:10.4f}", flush=True)
            rows.append(dict(case=case, refinement=k, dofs=int(n), value=float(v), exact=float(exact), error=float(e),
                             order=order, wall_s=wall, richardson=rich))
            prev = e
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
