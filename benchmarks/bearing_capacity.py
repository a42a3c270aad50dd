"""Bearing capacity of a rigid strip on weightless soil under refinement: Prandtl (Tresca, smooth and
rough) and c N_c (phi = 20 degrees, associated, smooth), on soils of stiffness 300 s_u and 3000 s_u.

    python benchmarks/bearing_capacity.py [--cells 5 10 20] [--stiffness 300 3000]
        [--cases smooth rough cphi] [--out out/bearing_capacity.json]

Half model, B = 1 m, h = B / n; the footing pushed at a constant rate to a settlement past the
knee (longer on the softer soil).  The collapse pressure is read from the mean pressure over the
footing's loaded width (`jmpm.analysis.bearing.footing_pressure`) by the tangent rule
(`jmpm.analysis.bearing.collapse_load`); the table gives q/c, its error against (2 + pi) or N_c,
the observed order between successive cell sizes and the Richardson extrapolation
(`jmpm.analysis.bearing.observed_order`).  Each run's result is appended to the JSON file as it
finishes, so a long study can be read while it runs.
"""

import argparse
import json
import math
import os
import time

import numpy as np

import jmpm
from jmpm.analysis.bearing import collapse_load, footing_pressure, observed_order

C = 10.0  # cohesion / undrained strength [kPa]
CASES = {"smooth": (0.0, False), "rough": (0.0, True), "cphi": (20.0, False)}


def n_c(phi):
    """(2 + pi) for phi = 0, else (N_q - 1) cot phi with N_q = exp(pi tan phi) tan^2(45 + phi/2)."""
    if phi == 0:
        return 2 + math.pi
    t = math.tan(math.radians(phi))
    return (math.exp(math.pi * t) * math.tan(math.radians(45 + phi / 2)) ** 2 - 1) / t


def strip(n, phi, rough, stiffness, velocity=0.05):
    """The half model at h = B / n on soil of Young's modulus `stiffness` x c."""
    B, h = 1.0, 1.0 / n
    settlement = (0.04 if stiffness >= 1000 else 0.12) * (1.0 if phi == 0 else 1.5)
    W, D = (2.5, 2.0) if phi == 0 else (4.0, 2.5)
    W, D = h * round(W / h), h * round(D / h)  # the far boundaries on grid lines
    mat = jmpm.MohrCoulomb(E=stiffness * C, nu=0.3, rho=1.8, cohesion=C, friction_angle=phi, dilation_angle=phi)
    t_end = settlement * B / velocity
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round(W / h), round(D / h) + math.ceil(0.3 / h))),
                      bodies=(jmpm.Rectangle(0, 0, W, D),), material=mat, water=False,
                      walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                      footings=(jmpm.RigidFooting(0.0, B / 2, velocity=velocity, rough=rough),),
                      anti_locking="bbar", t_end=t_end, output_interval=t_end / 48)


def run(n, case, stiffness):
    phi, rough = CASES[case]
    sc = strip(n, phi, rough, stiffness)
    t0 = time.perf_counter()
    r = jmpm.simulate(jmpm.Params(), sc)
    wall = time.perf_counter() - t0
    s = np.asarray(r.footing_settlement[:, 0])
    q = footing_pressure(r)
    try:
        qc = collapse_load(s, q)
    except ValueError:
        qc = float("nan")
    return dict(n=n, case=case, stiffness=stiffness, q=qc / C, ref=n_c(phi), wall=wall,
                q_width=float(np.max(np.asarray(r.footing_force[:, 0]))) / 0.5 / C,
                curve=[[float(a), float(b) / C] for a, b in zip(s, q)])


def table(rows):
    lines = [f"{'case':7s} {'E/c':>5s} {'h':>6s} {'q/c':>7s} {'error':>8s} {'order':>6s} {'Richardson':>10s} "
             f"{'error':>8s} {'wall s':>7s}"]
    for case in CASES:
        for stiff in sorted({r['stiffness'] for r in rows}):
            rs = sorted([r for r in rows if r["case"] == case and r["stiffness"] == stiff], key=lambda r: r["n"])
            if not rs:
                continue
            ref = rs[0]["ref"]
            h = np.array([1.0 / r["n"] for r in rs])
            v = np.array([r["q"] for r in rs])
            conv = observed_order(h, v, exact=ref) if len(rs) > 1 else None
            for k, r in enumerate(rs):
                order = f"{conv['order'][k - 1]:6.2f}" if conv is not None and k > 0 else " " * 6
                rich = conv["richardson"][k - 1] if conv is not None and k > 0 else float("nan")
                rich_s = f"{rich:10.3f} {rich / ref - 1:+8.2%}" if k > 0 else " " * 19
                lines.append(f"{case:7s} {stiff:5g} B/{r['n']:<4d} {r['q']:7.3f} {r['q'] / ref - 1:+8.2%} {order} "
                             f"{rich_s} {r['wall']:7.0f}")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[5, 10, 20], help="B / h values")
    ap.add_argument("--stiffness", type=float, nargs="+", default=[300.0, 3000.0], help="E / c values")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--out", default="out/bearing_capacity.json")
    a = ap.parse_args()
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    rows = json.load(open(a.out)) if os.path.exists(a.out) else []
    for n in a.cells:
        for case in a.cases:
            for stiff in a.stiffness:
                if any(r["n"] == n and r["case"] == case and r["stiffness"] == stiff for r in rows):
                    continue
                rows.append(run(n, case, stiff))
                with open(a.out, "w") as f:
                    json.dump(rows, f)
                print(table(rows), flush=True)


if __name__ == "__main__":
    main()
