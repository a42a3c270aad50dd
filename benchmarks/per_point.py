"""Cost per particle-step against the number of material points: refined strip_footing (2 x 2 points
per cell), from 1 m to 0.03125 m cells (800 to 819 200 points), the auto dt, enough steps for ~4 million
particle-steps (at least 6, at most 400, in two output frames), the best of two runs after compilation.

    python benchmarks/per_point.py [--cells 1,0.5,0.25,0.125,0.0625,0.03125] [--dtype float64]

Prints one JSON line per size: points, cells, steps, ns per particle-step, CG iterations per step.
"""

import argparse
import json
import time

import jax

import jmpm

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", default="1,0.5,0.25,0.125,0.0625,0.03125")
    ap.add_argument("--dtype", default="float64")
    a = ap.parse_args()
    for h in (float(c) for c in a.cells.split(",")):
        base = jmpm.scenes.strip_footing(cell_size=h, dt="auto")
        model = jmpm.discretisation.discretize(base)
        n_p = int(model.x0_p.shape[0])
        n = max(5, min(400, int(4e6 / n_p)))
        n += n % 2  # two frames: a run of one frame puts the step loop at the program's top level, where
        # XLA spreads small scenes' kernels over both cores and runs them ~1.6x slower
        scene = base.replace(dt=base.time_step, t_end=n * base.time_step, output_interval=n // 2 * base.time_step)
        jmpm.simulate(jmpm.Params(), scene, dtype=a.dtype)  # compile
        walls = []
        for _ in range(2):
            t0 = time.perf_counter()
            r = jmpm.simulate(jmpm.Params(), scene, dtype=a.dtype)
            jax.block_until_ready(r.settlements)
            walls.append(time.perf_counter() - t0)
        print(json.dumps(dict(cell_size=h, points=n_p, cells=int(model.spec.n_cells), steps=n, dtype=a.dtype,
                              ns_per_particle_step=round(1e9 * min(walls) / (n * n_p)),
                              cg_per_step=round(r.cg_iterations_per_step, 1))), flush=True)


if __name__ == "__main__":
    main()
