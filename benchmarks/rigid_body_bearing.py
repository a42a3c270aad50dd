"""The bearing-capacity benchmark's footing (`bearing_capacity.strip`: a strip on weightless Tresca
soil, half model, B = 1 m; ``--geometry axisymmetric`` a circular punch) as a `jmpm.RigidBody` of
its width beside the `jmpm.RigidFooting`: both load-settlement curves, read by the tangent rule
(`jmpm.analysis.bearing.collapse_load`) and as the largest load up to 0.05 B.

    python benchmarks/rigid_body_bearing.py [--cells 5 10] [--stiffness 3000] [--rough]
        [--geometry plane_strain|axisymmetric] [--out out/rigid_body_bearing.json]

The body's outline is the rectangle over 0 <= x <= B/2 (from x = -h, past the symmetry plane or
the axis) and 0.5 m high, pushed at the footing's rate.  Its pressure is read over two areas: the
true width B/2 (or the disc of radius B/2) and the footing's `jmpm.analysis.bearing.loaded_area`
(its driven nodes' tributary strips, half a cell past an edge on a node column).
"""

import argparse
import json
import os
import sys
import time

import numpy as np

import jmpm
from jmpm.analysis.bearing import collapse_load, footing_curve, load_at_settlement, loaded_area

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bearing_capacity import C, n_c, strip  # noqa: E402  (the benchmark beside this one)


def readings(s, q):
    """q/c by the tangent rule and as the largest load up to s = 0.05 B (None where unreadable)."""
    out = {}
    for name, rule in (("tangent", collapse_load), ("max05", lambda s, q: load_at_settlement(s, q, 0.05))):
        try:
            out[name] = rule(s, q) / C
        except ValueError:
            out[name] = None
    return out


def body_scene(sc, n):
    """The scene `sc` with its footing replaced by a RigidBody of the same width and push."""
    v = float(sc.footings[0].program.table().values[0])
    D, h = sc.bodies[0].y1, 1.0 / n
    outline = jmpm.Polygon(((-h, D), (0.5, D), (0.5, D + 0.5), (-h, D + 0.5)))
    return sc.replace(footings=(), boundary=(jmpm.RigidBody(outline, velocity=(0.0, -v), rough=sc.footings[0].rough,
                                                            name="body"),))


def run(n, stiffness, rough, geometry):
    sc = strip(n, 0.0, rough, stiffness, geometry=geometry)
    true_area = 0.5 if geometry == "plane_strain" else 0.5 * 0.5**2
    tributary = loaded_area(sc)
    t0 = time.perf_counter()
    rf = jmpm.simulate(jmpm.Params(), sc)
    rb = jmpm.simulate(jmpm.Params(), body_scene(sc, n))
    wall = time.perf_counter() - t0
    s_f, q_f = footing_curve(rf)
    s = -np.asarray(rb.boundary["body"]["displacement"][:, 1])
    s = np.concatenate([s[:1], 0.5 * (s[1:] + s[:-1])])
    F = np.asarray(rb.boundary["body"]["force"][:, 1])
    return dict(n=n, stiffness=stiffness, rough=rough, geometry=geometry, ref=n_c(0.0, rough, geometry), wall=wall,
                true_area=true_area, tributary_area=tributary,
                footing=dict(**readings(s_f, q_f), curve=[[float(a), float(b) / C] for a, b in zip(s_f, q_f)]),
                body_true=dict(**readings(s, F / true_area), curve=[[float(a), float(b) / true_area / C]
                                                                    for a, b in zip(s, F)]),
                body_tributary=dict(**readings(s, F / tributary)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[5, 10], help="B / h values")
    ap.add_argument("--stiffness", type=float, default=3000.0, help="E / c")
    ap.add_argument("--rough", action="store_true")
    ap.add_argument("--geometry", default="plane_strain", choices=["plane_strain", "axisymmetric"])
    ap.add_argument("--out", default="out/rigid_body_bearing.json")
    a = ap.parse_args()
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    for n in a.cells:
        res = run(n, a.stiffness, a.rough, a.geometry)
        with open(a.out, "a") as f:
            f.write(json.dumps(res) + "\n")
        ref = res["ref"]
        print(f"B/{n} {a.geometry} {'rough' if a.rough else 'smooth'} (reference {ref:.3f}), wall {res['wall']:.0f} s")
        for key in ("footing", "body_true", "body_tributary"):
            t, m = res[key]["tangent"], res[key]["max05"]
            print(f"  {key:15s} tangent {t if t is None else f'{t:.3f} ({t / ref - 1:+.1%})'}  max05 {m:.3f}")
        c = np.array(res["body_true"]["curve"])
        print("  body over the true area, q/c at s/B = " + ", ".join(
            f"{sb:g}: {np.interp(sb, c[:, 0], c[:, 1]):.3f}" for sb in (0.005, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06)))


if __name__ == "__main__":
    main()
