"""The paper's verification case (seed_column) against Terzaghi: runs, prints, plots.

    python examples/seed_column.py [--dt 0.008] [--out out]

The paper's own dt = 0.0005 s takes 6 million steps; the default here is dt = 0.008 s, inside the
scheme's stability limit (`jmpm.stable_dt`), which gives the same curve.  Computes in float64.
"""

import argparse
import os
import time

import numpy as np

import jmpm
from jmpm.analysis.analytic import Terzaghi
from jmpm.analysis.plotting import plot_isochrones, plot_pressures, plot_settlement

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, default=0.008, help="time step [s]")
    ap.add_argument("--cell-size", type=float, default=0.5, help="cell size [m]")
    ap.add_argument("--out", default="out", help="output folder")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    scene = jmpm.scenes.seed_column(cell_size=a.cell_size, dt=a.dt)
    params = jmpm.Params(E=4350.0, nu=0.45, k=5.52e-5)
    t0 = time.perf_counter()
    result = jmpm.simulate(params, scene)
    result.settlement.block_until_ready()
    wall = time.perf_counter() - t0
    theory = Terzaghi.for_scene(scene)
    t = np.asarray(result.times)
    print(f"seed_column: {scene.n_steps} steps of {scene.time_step} s in {wall:.1f} s (compile included)")
    print(" t [s]   MPM [mm]  Terzaghi [mm]  error")
    for tq in (250, 500, 1000, 2000, 3000):
        i = int(np.argmin(np.abs(t - tq)))
        s, s_th = float(result.settlement[i]), float(theory.settlement(t[i])[0])
        print(f"{t[i]:6.0f}  {1e3 * s:8.3f}  {1e3 * s_th:12.3f}  {100 * (s - s_th) / s_th:+.2f}%")
    p1 = plot_settlement(result, os.path.join(a.out, "seed_column_settlement.png"), theory=theory)
    p2 = plot_isochrones(result, os.path.join(a.out, "seed_column_isochrones.png"), (100, 500, 1000, 1500, 2500),
                         theory=theory)
    p3 = plot_pressures(result, os.path.join(a.out, "seed_column_pressure.png"), theory=theory)
    print("wrote", p1, p2, p3)


if __name__ == "__main__":
    main()
