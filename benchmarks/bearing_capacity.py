"""Bearing capacity of a rigid strip on weightless soil under refinement: Prandtl (Tresca, smooth and
rough) and c N_c (phi = 20 degrees, associated, smooth), on soils of stiffness 300 s_u and 3000 s_u;
with ``--geometry axisymmetric`` a rigid circular footing of the same diameter on Tresca soil against
Eason and Shield's (1960) N_c, 5.69 smooth and 6.05 rough (no c-phi case).

    python benchmarks/bearing_capacity.py [--cells 5 10 20] [--stiffness 300 3000]
        [--cases smooth rough cphi] [--velocity V] [--implicit STEPS]
        [--geometry plane_strain|axisymmetric] [--settlement S] [--out out/bearing_capacity.json]

Half model, B = 1 m, h = B / n; the footing pushed at a constant rate to a settlement past the
knee (longer on the softer soil), explicit with pure FLIP (flip = 1: the PIC share of the default
0.99 adds a numerical viscosity that grows with the number of steps) at the quasi-static rate of
each soil (`quasi_static_velocity`; --velocity v for a fixed one, into its own --out file).  The
curve is each frame's mean pressure over the footing's loaded width against the frame's mean
settlement (`jmpm.analysis.bearing.footing_curve`).  The table reads it by two rules: ``max05``
its largest value up to s = 0.05 B (`jmpm.analysis.bearing.load_at_settlement`) and ``tangent``
the load where its tangent falls below 5% of the initial stiffness
(`jmpm.analysis.bearing.collapse_load`); for each, q/c, its error against (2 + pi) or N_c, the
observed order between successive cell sizes and the Richardson extrapolation
(`jmpm.analysis.bearing.observed_order`).  A rule that cannot read a curve gives NaN; ``max05``
reads a soft c-phi soil before its knee, which lies past 0.05 B there.  Each
run's result is appended to the JSON file as it finishes, so a long study can be read while it runs.
"""

import argparse
import json
import math
import os
import time

import numpy as np

import jmpm
from jmpm.analysis.bearing import collapse_load, footing_curve, load_at_settlement, observed_order, quasi_static_velocity

C = 10.0  # cohesion / undrained strength [kPa]
CASES = {"smooth": (0.0, False), "rough": (0.0, True), "cphi": (20.0, False)}


EASON_SHIELD = {False: 5.69, True: 6.05}  # a rigid circular footing on Tresca soil: N_c smooth, rough


def n_c(phi, rough=False, geometry="plane_strain"):
    """(2 + pi) for phi = 0, else (N_q - 1) cot phi with N_q = exp(pi tan phi) tan^2(45 + phi/2);
    a circular footing (axisymmetric) on Tresca soil: Eason and Shield's values."""
    if geometry == "axisymmetric":
        if phi != 0:
            raise ValueError("no reference N_c for a circular footing on c-phi soil here")
        return EASON_SHIELD[rough]
    if phi == 0:
        return 2 + math.pi
    t = math.tan(math.radians(phi))
    return (math.exp(math.pi * t) * math.tan(math.radians(45 + phi / 2)) ** 2 - 1) / t


def layer(phi):
    """The soil layer's width and depth [m] (B = 1 m): wider and deeper on c-phi soil, whose
    mechanism reaches further."""
    return (2.5, 2.0) if phi == 0 else (4.0, 2.5)


def strip(n, phi, rough, stiffness, velocity=None, implicit_steps=0, geometry="plane_strain", settlement=None):
    """The half model at h = B / n on soil of Young's modulus `stiffness` x c, pushed at `velocity`
    (default `quasi_static_velocity`) to past the knee (further on the softer soil), or to
    `settlement` x B with frames as far apart as the default push's; explicit with pure FLIP, or
    quasi-static implicit with `implicit_steps` steps per output frame.  ``geometry =
    "axisymmetric"``: the same section about the axis x = 0, a circular footing of diameter B."""
    B, h = 1.0, 1.0 / n
    velocity = quasi_static_velocity(stiffness * C, 0.3, 1.8, C) if velocity is None else velocity
    default = (0.06 if stiffness >= 1000 else 0.15) * (1.0 if phi == 0 else 1.5)
    frames = 60 if settlement is None else max(4, round(60 * settlement / default))
    settlement = default if settlement is None else settlement
    W, D = layer(phi)
    W, D = h * round(W / h), h * round(D / h)  # the far boundaries on grid lines
    mat = jmpm.MohrCoulomb(E=stiffness * C, nu=0.3, rho=1.8, cohesion=C, friction_angle=phi, dilation_angle=phi)
    t_end = settlement * B / velocity
    integrator = jmpm.Implicit() if implicit_steps else jmpm.Explicit(flip=1.0)
    dt = t_end / frames / implicit_steps if implicit_steps else "auto"
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round(W / h), round(D / h) + math.ceil(0.3 / h))),
                      bodies=(jmpm.Rectangle(0, 0, W, D),), material=mat, water=False,
                      walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                      footings=(jmpm.RigidFooting(0.0, B / 2, velocity=velocity, rough=rough),),
                      anti_locking="bbar", integrator=integrator, dt=dt, t_end=t_end, output_interval=t_end / frames,
                      geometry=geometry)


def readings(s, q):
    """q/c by two rules (None where a rule cannot read the curve): ``max05`` the largest load up to
    s = 0.05 B (`load_at_settlement`, the table's value), ``tangent`` the load where the tangent
    falls below 5% of the initial stiffness (`collapse_load`)."""
    out = {}
    for name, rule in (("max05", lambda s, q: load_at_settlement(s, q, 0.05)), ("tangent", collapse_load)):
        try:
            out[name] = rule(s, q) / C
        except ValueError:
            out[name] = None
    return out


def run(n, case, stiffness, velocity=None, implicit_steps=0, geometry="plane_strain", settlement=None):
    phi, rough = CASES[case]
    sc = strip(n, phi, rough, stiffness, velocity, implicit_steps, geometry, settlement)
    t0 = time.perf_counter()
    r = jmpm.simulate(jmpm.Params(), sc)
    wall = time.perf_counter() - t0
    s, q = footing_curve(r)
    return dict(n=n, case=case, stiffness=stiffness, velocity=velocity, ref=n_c(phi, rough, geometry), wall=wall,
                geometry=geometry,
                push=float(sc.footings[0].program.table().values[0]), **readings(s, q),
                curve=[[float(a), float(b) / C] for a, b in zip(s, q)])


RULES = ("max05", "tangent")


def convergence(rs, rule, ref):
    """Per row (coarse to fine): (q/c, error, order, Richardson value) of `rule`: the order of the
    errors against `ref` between the row and the one before, the Richardson extrapolation of that
    pair at the order observed from the values alone (three successive rows; 1 with two)."""
    h = np.array([1.0 / r["n"] for r in rs])
    v = np.array([np.nan if r[rule] is None else r[rule] for r in rs])
    orders = observed_order(h, v, exact=ref)["order"] if len(rs) > 1 else []
    rich = observed_order(h, v)["richardson"] if len(rs) > 1 else []
    return [(v[k], v[k] / ref - 1, orders[k - 1] if k else np.nan, rich[k - 1] if k else np.nan)
            for k in range(len(rs))]


def table(rows):
    head = " ".join(f"{rule + ' q/c':>11s} {'error':>8s} {'order':>6s} {'Richardson':>10s} {'error':>8s}"
                    for rule in RULES)
    lines = [f"{'case':7s} {'E/c':>5s} {'h':>6s} {head} {'v m/s':>7s} {'wall s':>7s}"]
    for case in CASES:
        for stiff, vel in sorted({(r["stiffness"], r["velocity"] or 0.0) for r in rows}):
            rs = sorted([r for r in rows if r["case"] == case and r["stiffness"] == stiff
                         and (r["velocity"] or 0.0) == vel], key=lambda r: r["n"])
            if not rs:
                continue
            ref = rs[0]["ref"]
            cols = [convergence(rs, rule, ref) for rule in RULES]
            for k, r in enumerate(rs):
                cells = " ".join(f"{q:11.3f} {e:+8.2%} {o:6.2f} {ri:10.3f} {ri / ref - 1:+8.2%}" for q, e, o, ri in
                                 (c[k] for c in cols))
                lines.append(f"{case:7s} {stiff:5g} B/{r['n']:<4d} {cells} {r['push']:7.4f} {r['wall']:7.0f}")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[5, 10, 20], help="B / h values")
    ap.add_argument("--stiffness", type=float, nargs="+", default=[300.0, 3000.0], help="E / c values")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--velocity", type=float, default=None,
                    help="push [m/s] (default: quasi_static_velocity of each soil)")
    ap.add_argument("--implicit", type=int, default=0, metavar="STEPS",
                    help="quasi-static implicit with STEPS steps per frame (into its own --out file)")
    ap.add_argument("--geometry", default="plane_strain", choices=["plane_strain", "axisymmetric"],
                    help="a strip (plane strain) or a circular footing (axisymmetric; into its own --out file)")
    ap.add_argument("--settlement", type=float, default=None, metavar="S",
                    help="push to S x B (frames as far apart as the default push's; into its own --out file)")
    ap.add_argument("--out", default=None, help="default out/bearing_capacity.json (out/bearing_capacity_axi.json)")
    a = ap.parse_args()
    if a.out is None:
        a.out = "out/bearing_capacity" + ("_axi" if a.geometry == "axisymmetric" else "") + ".json"
    if a.geometry == "axisymmetric" and "cphi" in a.cases:
        ap.error("--geometry axisymmetric: Tresca cases only (--cases smooth rough): no c-phi reference")
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    rows = json.load(open(a.out)) if os.path.exists(a.out) else []
    for n in a.cells:
        for case in a.cases:
            for stiff in a.stiffness:
                if any(r["n"] == n and r["case"] == case and r["stiffness"] == stiff and r["velocity"] == a.velocity
                       for r in rows):
                    continue
                rows.append(run(n, case, stiff, a.velocity, a.implicit, a.geometry, a.settlement))
                with open(a.out, "w") as f:
                    json.dump(rows, f)
                print(table(rows), flush=True)


if __name__ == "__main__":
    main()
