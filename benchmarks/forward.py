"""Forward-solver timing: compile time and microseconds per step (float64, after compilation).

    python benchmarks/forward.py [--scene seed_column] [--dt 0.008] [--t-end 3000] [--repeat 3]

Prints one JSON line: compile time [s], wall time of the run after compilation [s], us per step,
particle-steps per second, and the settlement error against Terzaghi where it applies.  Timings
on a shared machine are noisy: compare ratios measured in the same process.
"""

import argparse
import json

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
from _timing import compile_and_run  # noqa: E402

import jmpm  # noqa: E402
from jmpm.analysis.analytic import Terzaghi  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def measure(scene, repeat=3):
    out, model, t_compile, wall = compile_and_run(scene, repeat=repeat)
    n_p = model.x0_p.shape[0]
    res = dict(
        scene=scene.name, cell_size=scene.grid.cell_size, points_per_cell=scene.points_per_cell, dt=scene.time_step,
        n_steps=scene.n_steps, n_particles=int(n_p), n_cells=model.spec.n_cells, compile_s=round(t_compile, 3),
        wall_s=round(wall, 3), us_per_step=round(1e6 * wall / scene.n_steps, 2),
        particle_steps_per_s=round(n_p * scene.n_steps / wall, 0), status=int(out[0].status),
    )
    if scene.name in ("seed_column", "terzaghi"):
        th = Terzaghi.for_scene(scene)
        t = scene.frame_times[1:]
        s = np.asarray(out[1])[:, 0]
        m = t >= 0.1 * scene.t_end
        res["max_settlement_error_vs_terzaghi"] = float(np.max(np.abs(s[m] / th.settlement(t[m]) - 1)))
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="seed_column")
    ap.add_argument("--cell-size", type=float, default=0.5)
    ap.add_argument("--dt", type=float, default=0.008)
    ap.add_argument("--t-end", type=float, default=3000.0)
    ap.add_argument("--output-interval", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    scene = getattr(jmpm.scenes, a.scene)(cell_size=a.cell_size, dt=a.dt, t_end=a.t_end,
                                          output_interval=a.output_interval)
    print(json.dumps(measure(scene, a.repeat)))


if __name__ == "__main__":
    main()
