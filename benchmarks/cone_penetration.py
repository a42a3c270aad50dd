"""A smooth (or rough) 60-degree cone with its shaft pushed at a steady rate into weightless Tresca
soil (axisymmetric, `jmpm.RigidBody`): the tip resistance q_c / s_u against the depth of the tip,
beside the range of Teh and Houlsby (1991) for the soil's rigidity index I_r = G / s_u.

    python benchmarks/cone_penetration.py [--cells 4] [--rigidity 100] [--depth 4] [--rough]
        [--out out/cone_penetration.json]

The cone's radius R = 1 m (weightless soil: only ratios matter), its apex at the surface at the
start, the soil 6 R in radius and 4 R deeper than the tip's final depth (rollers on the axis and the far side, fixed base),
h = R / cells, E = 2 (1 + nu) I_r s_u with nu = 0.3; the push at the quasi-static rate
(`jmpm.analysis.bearing.quasi_static_velocity`), explicit with pure FLIP and B-bar.  q_c = F / (R^2 / 2),
F the vertical reaction per radian (a rough cone's includes its shaft's friction).  Teh and
Houlsby's cone factor: N_c = (1 + ln I_r)(1.67 + I_r / 1500) + 2.4 alpha (alpha = 0 smooth, 1 rough,
the shaft's friction left out).  Writes the curve to the JSON file and a plot beside it (.png).
"""

import argparse
import json
import math
import os
import time

import numpy as np

import jmpm
from jmpm.analysis.bearing import quasi_static_velocity

R, C, NU = 1.0, 10.0, 0.3  # cone radius [m], undrained strength [kPa], Poisson's ratio


def teh_houlsby(I_r, rough=False):
    """Teh and Houlsby's (1991) cone factor q_c / s_u (isotropic stress, no shaft friction)."""
    return (1 + math.log(I_r)) * (1.67 + I_r / 1500) + (2.4 if rough else 0.0)


def cone_scene(cells=4, I_r=100.0, depth=4.0, rough=False):
    """(scene, push [m/s]): the cone pushed to a tip depth `depth` x R."""
    h = R / cells
    E = 2 * (1 + NU) * I_r * C
    v = quasi_static_velocity(E, NU, 1.8, C)
    W, D = 6.0 * R, (depth + 4.0) * R  # 4 R of soil below the tip's final depth
    mat = jmpm.MohrCoulomb(E=E, nu=NU, rho=1.8, cohesion=C, friction_angle=0.0, dilation_angle=0.0)
    top = R / math.tan(math.radians(30))  # the cone's height (apex angle 60 degrees)
    # the outline mirrored past the axis (an edge on the axis would be a surface of the body)
    cone = jmpm.Polygon(((-R, D + top), (0.0, D), (R, D + top), (R, D + 20 * R), (-R, D + 20 * R)))
    t_end = depth * R / v
    body = jmpm.RigidBody(cone, velocity=(0.0, -v), rough=rough, name="cone")
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round(W / h), round((D + R) / h))),
                      bodies=(jmpm.Rectangle(0, 0, W, D),), material=mat, water=False,
                      walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                      boundary=(body,), anti_locking="bbar", integrator=jmpm.Explicit(flip=1.0),
                      t_end=t_end, output_interval=t_end / 80, geometry="axisymmetric"), v


def run(cells, I_r, depth, rough):
    sc, v = cone_scene(cells, I_r, depth, rough)
    t0 = time.perf_counter()
    r = jmpm.simulate(jmpm.Params(), sc)
    d = -np.asarray(r.boundary["cone"]["displacement"][:, 1])
    d = np.concatenate([d[:1], 0.5 * (d[1:] + d[:-1])])  # the frames' mean depth
    qc = np.asarray(r.boundary["cone"]["force"][:, 1]) / (R**2 / 2) / C
    return dict(cells=cells, I_r=I_r, rough=rough, push=v, wall=time.perf_counter() - t0,
                teh_houlsby=teh_houlsby(I_r, rough), depth_over_R=d.tolist(), qc_over_su=qc.tolist())


def plot(res, path):
    import matplotlib  # (plotting only here)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # (plotting only here)

    fig, ax = plt.subplots(figsize=(4.5, 5))
    ax.plot(res["qc_over_su"], res["depth_over_R"], "k-", label=f"jmpm, h = R/{res['cells']}")
    ax.axvline(res["teh_houlsby"], color="C1", ls="--", label=f"Teh & Houlsby, I_r = {res['I_r']:g}")
    ax.axvspan(9, 13, color="C0", alpha=0.1, label="N_kt 9-13")
    ax.invert_yaxis()
    ax.set_xlabel("q_c / s_u")
    ax.set_ylabel("tip depth / R")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=4, help="R / h")
    ap.add_argument("--rigidity", type=float, default=100.0, help="I_r = G / s_u")
    ap.add_argument("--depth", type=float, default=4.0, help="the tip's final depth / R")
    ap.add_argument("--rough", action="store_true")
    ap.add_argument("--out", default="out/cone_penetration.json")
    a = ap.parse_args()
    res = run(a.cells, a.rigidity, a.depth, a.rough)
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(res, f)
    plot(res, os.path.splitext(a.out)[0] + ".png")
    d, q = np.array(res["depth_over_R"]), np.array(res["qc_over_su"])
    print(f"h = R/{a.cells}, I_r = {a.rigidity:g}, {'rough' if a.rough else 'smooth'}: wall {res['wall']:.0f} s; "
          f"Teh & Houlsby {res['teh_houlsby']:.2f}")
    for z in (0.5, 1.0, 1.73, 2.0, 2.5, 3.0, 3.5, a.depth):
        print(f"  tip depth {z:4.2f} R: q_c / s_u = {np.interp(z, d, q):.2f}")


if __name__ == "__main__":
    main()
