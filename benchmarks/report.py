"""The performance report: speed per step, scaling with the number of points, the gradient's cost and
batch throughput, each as a ratio against a baseline measured in the same process, written to
docs/performance/generated.txt (included by docs/performance/index.md) with a scaling figure.

    python benchmarks/report.py [--out docs/performance] [--quick]

Baseline: `seed_column` (0.5 m cells, 2 x 2 points per cell, 80 points), explicit at its stable
dt, the compiled time loop after compilation.  Every timing is the fastest of `--repeat` runs of a
compiled program (compile time excluded); a shared machine makes single timings noisy, so the
report gives ratios, which move less, beside the absolute times of this machine.

* speed per step: `seed_column` and `strip_footing` (0.5 m cells), explicit (stable dt) and
  implicit (seed_column dt = 10 s, strip_footing dt = 5 s), the wall time per step and per
  simulated second;
* scaling: `strip_footing` from 2 m to 0.25 m cells (explicit, multigrid-preconditioned CG): the
  cost per point-step and the CG iterations per step;
* gradient: `jax.value_and_grad` of a settlement misfit over the same forward run, both jitted,
  explicit and implicit (the implicit function theorem's adjoint), the ratio of their fastest runs;
* batch: `jmpm.simulate_batch` of B parameter sets against B single `jmpm.simulate` calls.

The stamp (machine, date, commit) is `_report.stamp`'s.  About 5 minutes on one
core (`--quick`: about one).
"""

import argparse
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from _report import stamp, table  # noqa: E402
from _timing import compile_and_run  # noqa: E402

import jmpm  # noqa: E402
from jmpm.discretisation import grid_spec  # noqa: E402
from jmpm.solvers.pressure import auto_preconditioner  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def timed(scene, repeat):
    """(wall per step [s], CG or Newton iterations per step, points, cells) of the compiled run."""
    (final, *_), model, _, wall = compile_and_run(scene, repeat=repeat)
    steps = int(final.step)
    return wall / steps, float(final.cg_iterations) / steps, int(model.x0_p.shape[0]), int(model.spec.n_cells)


def short(scene, steps, dt=None):
    """`scene` cut to `steps` steps of `dt` (default its own), one output frame at the end."""
    dt = dt or scene.time_step
    return scene.replace(dt=dt, t_end=steps * dt, output_interval=steps * dt)


def speed(a, base_step):
    """The speed table and the baseline [s per step]: the fastest of its measurement before and
    of the same run here (the first case), so that its own row reads 1."""
    rows = []
    seed, strip = jmpm.scenes.seed_column(), jmpm.scenes.strip_footing()
    cases = [("seed_column", "explicit", short(seed, a.steps)),
             ("seed_column", "implicit", short(seed.replace(integrator="implicit"), a.implicit_steps, 10.0)),
             ("strip_footing", "explicit", short(strip, a.steps // 4)),
             ("strip_footing", "implicit", short(strip.replace(integrator="implicit"), a.implicit_steps // 2, 5.0))]
    per_sim_second = {}
    for name, integ, scene in cases:
        w, its, n_p, _ = timed(scene, a.repeat)
        if (name, integ) == ("seed_column", "explicit"):  # the baseline's run
            w = base_step = min(w, base_step)
        per_sim_second[(name, integ)] = w / scene.time_step
        rows.append([name, integ, n_p, f"{scene.time_step:.3g}", f"{its:.1f}", f"{1e6 * w:.0f}", w, None])
        print(name, integ, f"{1e6 * w:.0f} us/step", flush=True)
    for r in rows:
        r[-2] = f"{r[-2] / base_step:.2f}"
        r[-1] = f"{per_sim_second[(r[0], 'explicit')] / per_sim_second[(r[0], r[1])]:.3g}"
    header = ("scene", "integrator", "points", "dt [s]", "solver iterations per step", "wall per step [us]",
              "per step / baseline", "simulated time per wall second / explicit's")
    notes = ("Solver iterations: CG iterations of the pressure solve (explicit) or Newton iterations (implicit) "
             "per step.  The last column is the speed-up in simulated time of the same scene: the implicit step "
             "costs more, and its dt is orders of magnitude longer.")
    return header, rows, notes, base_step


def scaling(a, out):
    rows, pts = [], []
    sizes = (2.0, 1.0, 0.5) if a.quick else (2.0, 1.0, 0.5, 0.25)
    for h in sizes:
        base = jmpm.scenes.strip_footing(cell_size=h, dt="auto")
        w, its, n_p, n_c = timed(short(base, a.scaling_steps), a.repeat)
        pts.append((n_p, w / n_p, its))
        print("scaling", h, f"{1e6 * w:.0f} us/step", flush=True)
        pre = auto_preconditioner(grid_spec(base))
        rows.append((h, n_c, n_p, "multigrid" if isinstance(pre, jmpm.Multigrid) else pre, f"{its:.1f}",
                     f"{1e9 * w / n_p:.0f}", f"{(w / n_p) / pts[0][1]:.2f}"))
    fig, ax1 = plt.subplots(figsize=(6, 3.6), constrained_layout=True)
    n, cost, its = (np.array(v) for v in zip(*pts))
    ax1.loglog(n, cost / cost[0], "o-", label="wall per point-step / coarsest's")
    ax1.set_xlabel("material points [-]")
    ax1.set_ylabel("cost per point-step, relative [-]")
    ax2 = ax1.twinx()
    ax2.semilogx(n, its, "s--", color="C1", label="CG iterations per step")
    ax2.set_ylabel("CG iterations per step [-]")
    ax2.set_ylim(0, max(its) * 1.3 + 1)
    h1, l1 = ax1.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax1.legend(h1 + h2, l1 + l2, fontsize=8, loc="upper left")
    ax1.set_title("strip_footing, explicit, CG with the automatic preconditioner", fontsize=10)
    fig.savefig(os.path.join(out, "scaling.png"), dpi=90)
    plt.close(fig)
    header = ("cell [m]", "cells", "points", "preconditioner", "CG iterations per step", "wall per point-step [ns]",
              "per point-step / coarsest's")
    notes = (f"{a.scaling_steps} steps of the load ramp at the stable dt of each grid (the pressure changes "
             "every step, so the warm start does not make the solve trivial).  A constant last column is "
             "linear scaling.  The preconditioner is the one `CG(preconditioner=\"auto\")` picks "
             "(`jmpm.solvers.pressure.auto_preconditioner`): Jacobi, whose iterations grow with the cells "
             "along the grid, on small grids where it is the cheaper, and the multigrid W-cycle, whose "
             "iterations do not grow under refinement, from a few thousand cells on.")
    return header, rows, notes


def gradient(a):
    rows = []
    seed = jmpm.scenes.seed_column()
    for integ, scene in (("explicit", short(seed, a.grad_steps).replace(output_interval=seed.time_step * a.grad_steps / 10)),
                         ("implicit", seed.replace(integrator="implicit", dt=25.0, t_end=500.0, output_interval=50.0))):
        def loss(x, scene=scene):
            r = jmpm.simulate(jmpm.Params(k=jnp.exp(x[0]), E=jnp.exp(x[1])), scene)
            return jnp.sum(r.settlement**2) + 1e-4 * jnp.sum(r.pore_pressure**2)

        f, g = jax.jit(loss), jax.jit(jax.value_and_grad(loss))
        x = jnp.log(jnp.array([scene.material.k, scene.material.E]))
        jax.block_until_ready(f(x))
        jax.block_until_ready(g(x))
        walls = {"f": [], "g": []}
        for _ in range(a.repeat):
            for key, fn in (("f", f), ("g", g)):
                t0 = time.perf_counter()
                jax.block_until_ready(fn(x))
                walls[key].append(time.perf_counter() - t0)
        ratio = min(walls["g"]) / min(walls["f"])
        print("gradient", integ, f"{ratio:.2f}", flush=True)
        rows.append((integ, scene.n_steps, f"{1e3 * min(walls['f']):.0f}", f"{1e3 * min(walls['g']):.0f}",
                     f"{ratio:.2f}"))
    header = ("integrator", "steps", "forward [ms]", "value and gradient [ms]", "gradient / forward")
    notes = ("seed_column, the gradient of a misfit of the settlement and the sensor pressures in (log k, log E); "
             "explicit: reverse mode through the time loop, each step's intermediates rebuilt from its state "
             "(`jmpm.run.engine`); implicit (dt = 25 s, 500 s): the adjoint of each step's Newton solution "
             "by the implicit function theorem.  Forward and gradient alternate, the fastest of each.")
    return header, rows, notes


def batch(a):
    scene = jmpm.scenes.seed_column(t_end=a.batch_t_end, output_interval=a.batch_t_end / 10)
    rows = []

    def members(n):
        s = np.linspace(0.0, 1.0, n)
        return jmpm.Params(k=5.52e-5 * 2.0 ** (2 * s - 1), E=4350.0 * 0.8 ** s[::-1])

    single = jax.jit(lambda k, E: jmpm.simulate(jmpm.Params(k=k, E=E), scene, throw=False).settlements)
    p1 = members(4)
    jax.block_until_ready(single(p1.k[0], p1.E[0]))
    t_single = []
    for i in range(4):
        t0 = time.perf_counter()
        jax.block_until_ready(single(p1.k[i], p1.E[i]))
        t_single.append(time.perf_counter() - t0)
    t1 = min(t_single)
    for n in a.batch_sizes:
        params = members(n)
        jmpm.simulate_batch(params, scene)  # compile
        walls = []
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            jax.block_until_ready(jmpm.simulate_batch(params, scene).settlements)
            walls.append(time.perf_counter() - t0)
        w = min(walls)
        print("batch", n, f"{n * t1 / w:.2f}", flush=True)
        rows.append((n, f"{1e3 * w:.0f}", f"{1e3 * n * t1:.0f}", f"{n * t1 / w:.2f}"))
    header = ("members B", "batch [ms]", "B single runs [ms]", "throughput / single runs'")
    notes = (f"seed_column to t = {a.batch_t_end:g} s ({scene.n_steps} steps) with k from 0.5 to 2 and E from "
             f"0.8 to 1 times the paper's; {len(jax.devices())} device(s).  A single run is one jitted call (the "
             "fastest of 4); the batch is one `jmpm.simulate_batch` call (a vmap of the time loop).")
    return header, rows, notes


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "performance"))
    ap.add_argument("--quick", action="store_true", help="fewer steps and sizes (a check of the script)")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    a.steps, a.implicit_steps, a.scaling_steps = (1000, 20, 20) if a.quick else (4000, 60, 100)
    a.grad_steps, a.batch_t_end = (500, 4.0) if a.quick else (2500, 20.0)
    a.batch_sizes = (1, 4) if a.quick else (1, 4, 16)
    os.makedirs(a.out, exist_ok=True)
    t_start = time.perf_counter()
    base, _, n_base, _ = timed(short(jmpm.scenes.seed_column(), a.steps), a.repeat)
    print("baseline", f"{1e6 * base:.0f} us/step", flush=True)
    *speed_table, base = speed(a, base)
    parts = [("Speed per step", speed_table), ("Scaling with the number of points", scaling(a, a.out)),
             ("Gradient cost", gradient(a)), ("Batch throughput", batch(a))]
    text = [f"Baseline: seed_column, explicit, {n_base} points, {1e6 * base:.0f} us per step on this machine.\n"]
    for title, (header, rows, notes) in parts:
        text.append(f"### {title}\n\n{table(header, rows)}\n\n{notes}\n")
        if title.startswith("Scaling"):
            text.append("![cost per point-step and CG iterations against the number of points](scaling.png)\n")
    wall = time.perf_counter() - t_start
    text.append(f"<small>Generated by `python benchmarks/report.py{' --quick' if a.quick else ''}` in {wall:.0f} s "
                f"on {stamp()}.</small>\n")
    with open(os.path.join(a.out, "generated.txt"), "w") as fh:
        fh.write("\n".join(text))
    print(f"wrote {os.path.join(a.out, 'generated.txt')} ({wall:.0f} s)")


if __name__ == "__main__":
    main()
