"""CG iterations per step on every built-in scene (dt = "auto", default preconditioner and Jacobi).

    python benchmarks/cg_builtin.py [--steps 400]

Runs the first `--steps` steps of each scene (the load is changing there, the hardest part for the
warm start) and prints mean and largest CG iterations per step as JSON lines.
"""

import argparse
import json

import jax

jax.config.update("jax_enable_x64", True)

import jmpm

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=400)
    a = ap.parse_args()
    for name in ("seed_column", "terzaghi", "strip_footing", "bank_load", "levee"):
        for pre in ("multigrid", "jacobi"):
            base = getattr(jmpm.scenes, name)(dt="auto")
            n = a.steps
            scene = base.replace(dt=base.time_step, t_end=n * base.time_step, output_interval=n * base.time_step,
                                 pressure_solver=jmpm.CG(preconditioner=pre))
            r = jmpm.simulate(jmpm.Params(), scene)
            print(json.dumps(dict(scene=name, preconditioner=pre, n_cells=scene.grid.shape[0] * scene.grid.shape[1],
                                  steps=n, dt=scene.time_step, cg_iterations_per_step=round(r.cg_iterations_per_step, 2),
                                  max_cg_iterations=r.max_cg_iterations)), flush=True)


if __name__ == "__main__":
    main()
