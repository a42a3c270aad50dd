"""Scaling with problem size: CG iterations per step and cost per particle-step on refined strip_footing.

    python benchmarks/scaling.py [--quick] [--steps 200] [--out out/scaling.json]

strip_footing (20 m x 10 m, 2 x 2 points per cell) from 2 m down to `--finest` m cells: 10^2 to 10^5
cells, 10^2 to 10^6 material points.  Each size runs `--steps` steps of the load ramp at dt = "auto"
(the pressure changes every step, so the warm start does not make the solve trivial) with the
multigrid preconditioner and, up to `--jacobi-max-cells`, with Jacobi.  Reported per run: cells,
particles, mean and largest CG iterations per step, microseconds per step, nanoseconds per
particle-step and particle-steps per second (after compile), compile time.
"""

import argparse
import json
import os

import jax

jax.config.update("jax_enable_x64", True)

from _timing import compile_and_run

import jmpm

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def run(h, steps, preconditioner):
    base = jmpm.scenes.strip_footing(cell_size=h, dt="auto")
    scene = base.replace(dt=base.time_step, t_end=steps * base.time_step, output_interval=steps * base.time_step,
                         pressure_solver=jmpm.CG(preconditioner=preconditioner))
    (final, *_), model, t_compile, wall = compile_and_run(scene)
    n_p = int(model.x0_p.shape[0])
    return dict(cell_size=h, preconditioner=preconditioner, n_cells=model.spec.n_cells, n_particles=n_p, steps=steps,
                dt=scene.time_step, status=int(final.status), cg_iterations_per_step=float(final.cg_iterations) / steps,
                max_cg_iterations=int(final.max_cg_iterations), us_per_step=round(1e6 * wall / steps, 1),
                ns_per_particle_step=round(1e9 * wall / (steps * n_p), 1),
                particle_steps_per_s=round(n_p * steps / wall), compile_s=round(t_compile, 2))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--finest", type=float, default=None, help="smallest cell size [m] (default 0.25 quick, 0.0625 full)")
    ap.add_argument("--jacobi-max-cells", type=int, default=15000)
    ap.add_argument("--out", default="out/scaling.json")
    a = ap.parse_args()
    finest = a.finest or (0.25 if a.quick else 0.0625)
    rows = []
    h = 2.0
    while h >= finest - 1e-12:
        for pre in ("multigrid", "jacobi"):
            n_cells = int(20 / h) * (int(10 / h) + 1)
            if pre == "jacobi" and n_cells > a.jacobi_max_cells:
                continue
            rows.append(run(h, a.steps, pre))
            print(json.dumps(rows[-1]), flush=True)
        h /= 2
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
