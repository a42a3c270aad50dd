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
"""

import argparse
import json
import math
import os
import sys
import time

from jmpm.fem import footing, plastic, slope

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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--refinements", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--cases", nargs="+", default=CASES, choices=CASES)
    a = ap.parse_args()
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
