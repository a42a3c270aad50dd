"""Local damping and a pushed footing: the footing's force with and without `Explicit(damping=...)`.

    python benchmarks/footing_damping.py [--cells 5] [--damping 0.1]

A smooth rigid strip (half model, B = 1 m) pushed at the quasi-static rate into weightless Tresca soil
(c = 10 kPa, E = 300 c) to 0.05 B, dry, B-bar, flip 1 (the soft soil of
tests/verification/test_bearing_convergence.py).  Prints q/c at s/B = 0.01, 0.02, 0.04, 0.05 for each
damping and the change the damping makes: local damping removes kinetic energy, so a quasi-static push
should read the same force with it.
"""

import argparse
import math

import numpy as np

import jmpm
from jmpm.analysis.bearing import footing_curve, quasi_static_velocity

C = 10.0  # [kPa]


def strip(n: int, damping: float, stiffness: float = 300.0, settlement: float = 0.05, frame: float = 0.0025):
    """The half model at h = B / n, pushed to `settlement` [m] with a frame every `frame` [m]."""
    B, h = 1.0, 1.0 / n
    W, D = h * round(2.5 / h), h * round(2.0 / h)
    E, nu, rho = stiffness * C, 0.3, 1.8
    v = quasi_static_velocity(E, nu, rho, C)
    t_end = settlement * B / v
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round(W / h), round(D / h) + math.ceil(0.3 / h))),
                      bodies=(jmpm.Rectangle(0, 0, W, D),), water=False,
                      material=jmpm.MohrCoulomb(E=E, nu=nu, rho=rho, cohesion=C, friction_angle=0.0),
                      walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                      footings=(jmpm.RigidFooting(0.0, B / 2, velocity=v),), anti_locking="bbar",
                      integrator=jmpm.Explicit(flip=1.0, damping=damping), t_end=t_end,
                      output_interval=t_end / round(settlement / frame))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=5, help="cells per footing width B")
    ap.add_argument("--damping", type=float, default=0.1)
    args = ap.parse_args()
    at = np.array([0.01, 0.02, 0.04, 0.05])
    q = {}
    for alpha in (0.0, args.damping):
        scene = strip(args.cells, alpha)
        s, load = footing_curve(jmpm.simulate(jmpm.Params(), scene))
        q[alpha] = np.interp(at, s, load) / C
        print(f"damping {alpha:g}: q/c at s/B = {', '.join(f'{a:g}' for a in at)}: "
              f"{', '.join(f'{v:.4f}' for v in q[alpha])}")
    change = 100 * (q[args.damping] / q[0.0] - 1)
    print(f"change from the damping: {', '.join(f'{c:+.2f}%' for c in change)}")


if __name__ == "__main__":
    main()
