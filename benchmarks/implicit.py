"""The implicit mode against Terzaghi, the FEM reference's wall time and the explicit mode.

    python benchmarks/implicit.py [--dts 50 25 10 5] [--repeat 5] [--strip [--strip-cells 0.5 0.25]] [--explicit]

For `seed_column` (0.5 m cells, 2 x 2 points, 3000 s) in implicit mode at each dt: the wall time of
the compiled run (best of --repeat), Newton iterations per step, and the settlement error against
Terzaghi at 250, 500, 1000, 2000 and 3000 s; beside it, in the same process, the FEM reference
(`jmpm.fem.simulate`, Taylor-Hood, BDF2, sparse direct) with the same number of uniform steps.
--strip adds `strip_footing` to 300 s (--strip-t-end) at dt = 5 s (time per step) at each of
--strip-cells; --explicit the explicit run of the column at dt = 'auto' (about a minute).  One
JSON line per case.  Timings on a shared machine are noisy: compare within one run.
"""

import argparse
import json
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
from _timing import compile_and_run  # noqa: E402

import jmpm  # noqa: E402
from jmpm.analysis.analytic import Terzaghi  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

TIMES = (250.0, 500.0, 1000.0, 2000.0, 3000.0)


def column_errors(scene, settlements):
    th = Terzaghi.for_scene(scene)
    t = np.asarray(scene.frame_times)
    s = np.asarray(settlements)[:, 0]
    if s.shape[0] == len(t) - 1:
        t = t[1:]
    return {f"{T:g}s": round(100 * (s[np.argmin(np.abs(t - T))] / th.settlement(T)[0] - 1), 3) for T in TIMES}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dts", type=float, nargs="+", default=[50.0, 25.0, 10.0, 5.0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--strip", action="store_true")
    ap.add_argument("--strip-cells", type=float, nargs="+", default=[0.5], help="strip_footing's cell sizes [m]")
    ap.add_argument("--strip-t-end", type=float, default=300.0)
    ap.add_argument("--explicit", action="store_true")
    args = ap.parse_args()
    for dt in args.dts:
        scene = jmpm.scenes.seed_column(integrator="implicit", dt=dt, output_interval=50.0)
        out, model, t_compile, wall = compile_and_run(scene, repeat=args.repeat)
        t0 = time.perf_counter()
        fem = jmpm.fem.simulate(None, scene, dt=dt, dt_first=dt, growth=1.0)
        fem_wall = time.perf_counter() - t0
        print(json.dumps(dict(scene="seed_column", mode="implicit", dt=dt, n_steps=scene.n_steps,
                              compile_s=round(t_compile, 2), wall_s=round(wall, 4),
                              newton_per_step=round(float(out[0].cg_iterations) / scene.n_steps, 2),
                              status=int(out[0].status), error_pct_vs_terzaghi=column_errors(scene, out[1]),
                              fem_wall_s=round(fem_wall, 3), fem_over_implicit=round(fem_wall / wall, 1),
                              fem_error_pct_vs_terzaghi=column_errors(scene, fem.settlements))), flush=True)
    for cell in args.strip_cells if args.strip else ():
        scene = jmpm.scenes.strip_footing(integrator="implicit", dt=5.0, t_end=args.strip_t_end, cell_size=cell)
        out, model, t_compile, wall = compile_and_run(scene, repeat=1)
        print(json.dumps(dict(scene="strip_footing", mode="implicit", dt=5.0, cell_size=cell, n_steps=scene.n_steps,
                              unknowns=2 * model.spec.n_nodes + model.spec.n_cells, compile_s=round(t_compile, 2),
                              wall_s=round(wall, 2), ms_per_step=round(1e3 * wall / scene.n_steps, 1),
                              newton_per_step=round(float(out[0].cg_iterations) / scene.n_steps, 2),
                              status=int(out[0].status))), flush=True)
    if args.explicit:
        scene = jmpm.scenes.seed_column()
        out, model, t_compile, wall = compile_and_run(scene, repeat=1)
        print(json.dumps(dict(scene="seed_column", mode="explicit", dt=scene.time_step, n_steps=scene.n_steps,
                              wall_s=round(wall, 2), error_pct_vs_terzaghi=column_errors(scene, out[1]))), flush=True)


if __name__ == "__main__":
    main()
