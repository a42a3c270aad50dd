"""Cost of the constitutive laws: ns per particle-step of Mohr-Coulomb and Cam-Clay against linear
elasticity on the same refined scene (the strip footing, dry, with gravity so that Cam-Clay has a
stress state), measured in one process, alternating the laws.

    python benchmarks/laws.py [--cell-size 0.0625] [--steps 200] [--rounds 3]

At the default 0.0625 m cells the scene has about 2e5 material points.  Prints one JSON line per
law with the fastest round and the ratio to linear elasticity.
"""

import argparse
import json

import jax

jax.config.update("jax_enable_x64", True)

import time  # noqa: E402

import numpy as np  # noqa: E402

import jmpm  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

MATERIALS = {
    "linear_elastic": jmpm.Material(E=2.0e4, nu=0.3, rho=1.8),
    "mohr_coulomb": jmpm.MohrCoulomb(E=2.0e4, nu=0.3, rho=1.8, cohesion=20.0, friction_angle=25.0),
    "cam_clay": jmpm.CamClay(E=2.0e4, nu=0.3, rho=1.8, lambda_=0.1, kappa=0.02, M=1.0, OCR=1.5),
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cell-size", type=float, default=0.0625)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    base = jmpm.scenes.strip_footing(cell_size=a.cell_size, water=False, gravity=True)
    dt = base.time_step
    scenes = {name: base.replace(material=m, dt=dt, t_end=a.steps * dt, output_interval=a.steps * dt)
              for name, m in MATERIALS.items()}
    runs = {name: jmpm.compile_run(sc, check_stability=False) for name, sc in scenes.items()}
    best = {}
    for _ in range(a.rounds):  # alternate the laws: the machine's noise hits them alike
        for name, run in runs.items():
            t0 = time.perf_counter()
            run()
            wall = time.perf_counter() - t0
            n_p = int(run.model.x0_p.shape[0])
            best[name] = min(best.get(name, np.inf), 1e9 * wall / (n_p * a.steps))
    for name in MATERIALS:
        print(json.dumps(dict(law=name, n_particles=n_p, steps=a.steps, ns_per_particle_step=round(best[name], 1),
                              ratio_to_linear_elastic=round(best[name] / best["linear_elastic"], 2))))


if __name__ == "__main__":
    main()
