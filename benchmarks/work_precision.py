"""Work against precision: run time and error of the forward solver over its discretisation knobs.

    python benchmarks/work_precision.py --quick      # minutes
    python benchmarks/work_precision.py              # full sweep (about an hour on 2 cores)

Scenes and error measures:

* ``seed_column`` (the paper's case, 3000 s) against Terzaghi: the largest settlement difference
  over the whole history as a fraction of the final settlement, ``max_t |s - s_th| / s_th(t_end)``,
  and the largest pore-pressure difference at the sensors as a fraction of the load;
* ``strip_footing`` against the stored FEM reference (package data, jmpm/data/strip_footing.h5) over the first
  `--strip-t-end` seconds: the largest gauge difference as a fraction of the largest settlement at
  that time (`jmpm.fem.references.column_differences`, scale "max"), from a tenth of the ramp on.

Swept: cell size, points per cell, dt (as a fraction of `jmpm.stable_dt`, up to the limit),
float32/float64 and the CG tolerance, one knob at a time around the default and as an (h, dt)
grid.  Each row records compile time, wall time after compile, us per step, particle-steps per
second, CG iterations per step and the errors.  The FEM reference's own time and error (a
coarser FEM against Terzaghi / against the stored finer FEM) go on the same axes.

Writes OUT.csv, OUT.json and OUT.png (log-log error against wall time, Pareto front marked).
"""

import argparse
import csv
import json
import os
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
from _timing import compile_and_run

import jmpm
from jmpm.analysis.analytic import Terzaghi
from jmpm.fem import references as refs

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

DATA = Path(__file__).resolve().parents[1] / "src" / "jmpm" / "data"


def run_timed(scene, dtype):
    """Compile and run `scene` once; (outputs, compile_s, wall_s, final state, model)."""
    (final, settle, pp, _), model, t_compile, wall = compile_and_run(scene, dtype)
    return dict(times=scene.frame_times[1:], settlements=np.asarray(settle),
                pore_pressure=np.asarray(pp)), t_compile, wall, final, model


def seed_error(scene, out):
    th = Terzaghi.for_scene(scene)
    t = out["times"]
    s_th = th.settlement(t)
    z = 10.0 - scene.sensor_positions[:, 1]
    ds = float(np.max(np.abs(out["settlements"][:, 0] - s_th)) / abs(s_th[-1]))
    dp = float(np.max(np.abs(out["pore_pressure"] - th.pressure(z, t))) / 50.0)
    return ds, dp


def strip_error(scene, out, ref):
    n = len(out["times"])
    cut = {k: ref[k][:n] for k in ("times", "settlements", "pore_pressure")}
    q, _ = refs.load_scale(scene)
    ds, dp = refs.compare(out, cut, q, refs.first_tenth(scene), scale="max")
    return ds, dp


def measure(name, scene, dtype, ref=None, **labels):
    try:
        out, t_c, wall, final, model = run_timed(scene, dtype)
    except Exception as e:  # a sweep point that fails is recorded, not fatal
        return dict(scene=name, **labels, error=f"{type(e).__name__}: {e}"[:200])
    ds, dp = seed_error(scene, out) if name == "seed_column" else strip_error(scene, out, ref)
    n_p = int(model.x0_p.shape[0])
    steps = int(final.step)
    return dict(scene=name, **labels, solver="mpm", cell_size=scene.grid.cell_size, points_per_cell=scene.points_per_cell,
                dt=scene.time_step, dtype=jnp.dtype(dtype).name, cg_tol=scene.pressure_solver.tol, n_particles=n_p,
                n_cells=model.spec.n_cells, n_steps=steps, compile_s=round(t_c, 3), wall_s=round(wall, 4),
                us_per_step=round(1e6 * wall / steps, 3), particle_steps_per_s=round(n_p * steps / wall),
                cg_iterations_per_step=round(float(final.cg_iterations) / steps, 3),
                max_cg_iterations=int(final.max_cg_iterations), status=int(final.status),
                settlement_error=ds, pressure_error=dp)


def sweep(quick, strip_t_end):
    rows = []
    f64, f32 = jnp.float64, jnp.float32
    # seed_column, 3000 s: (h, dt) grid plus single-knob changes
    hs = (1.0, 0.5) if quick else (1.0, 0.5, 0.25, 0.125)
    dts = (1.0, 0.25) if quick else (1.0, 0.5, 0.25, 0.1)
    for h in hs:
        for fdt in dts:
            base = jmpm.scenes.seed_column(cell_size=h, dt="auto")
            scene = base.replace(dt=base.time_step * fdt) if fdt != 1.0 else base
            rows.append(measure("seed_column", _divisible(scene), f64, knob="h,dt", dt_fraction=fdt))
            print(json.dumps(rows[-1]), flush=True)
    for h, ppc in ((0.5, 1), (0.5, 3), (1.0, 1), (2.0, 1)) + (() if quick else ((0.5, 4), (0.25, 1))):
        scene = jmpm.scenes.seed_column(cell_size=h, points_per_cell=ppc, dt="auto")
        rows.append(measure("seed_column", scene, f64, knob="ppc"))
        print(json.dumps(rows[-1]), flush=True)
    for dtype in (f32,):
        for h in (1.0, 0.5):
            rows.append(measure("seed_column", jmpm.scenes.seed_column(cell_size=h, dt="auto"), dtype, knob="float32"))
            print(json.dumps(rows[-1]), flush=True)
    for tol in ((1e-3, 1e-8) if quick else (1e-2, 1e-3, 1e-4, 1e-8)):
        rows.append(measure("seed_column", jmpm.scenes.seed_column(dt="auto", pressure_solver=jmpm.CG(tol)), f64, knob="cg_tol"))
        print(json.dumps(rows[-1]), flush=True)
    rows.append(measure("seed_column", jmpm.scenes.seed_column(dt=0.0005), f64, knob="paper dt"))
    print(json.dumps(rows[-1]), flush=True)
    # strip_footing against the stored FEM
    ref = refs.load_reference(DATA / "strip_footing.h5")
    for h in ((1.0, 0.5) if quick else (1.0, 0.5, 0.25)):
        for pre in ("multigrid",) if quick else ("multigrid", "jacobi"):
            scene = jmpm.scenes.strip_footing(cell_size=h, dt="auto", t_end=strip_t_end,
                                              pressure_solver=jmpm.CG(preconditioner=pre))
            rows.append(measure("strip_footing", scene, f64, ref, knob=f"h ({pre})"))
            print(json.dumps(rows[-1]), flush=True)
    for tol in ((1e-3,) if quick else (1e-2, 1e-3, 1e-4, 1e-8)):  # the columns are solved directly: tol matters here
        scene = jmpm.scenes.strip_footing(dt="auto", t_end=strip_t_end, pressure_solver=jmpm.CG(tol))
        rows.append(measure("strip_footing", scene, f64, ref, knob=f"cg_tol {tol:g}"))
        print(json.dumps(rows[-1]), flush=True)
    for ppc in ((1,) if quick else (1, 3)):
        scene = jmpm.scenes.strip_footing(dt="auto", t_end=strip_t_end, points_per_cell=ppc)
        rows.append(measure("strip_footing", scene, f64, ref, knob=f"ppc {ppc}"))
        print(json.dumps(rows[-1]), flush=True)
    scene = jmpm.scenes.strip_footing(dt="auto", t_end=strip_t_end)
    rows.append(measure("strip_footing", scene, f32, ref, knob="float32"))
    print(json.dumps(rows[-1]), flush=True)
    rows += fem_points(strip_t_end, ref)
    return rows


def _divisible(scene):
    """Round dt down so that it divides the output interval."""
    n = int(np.ceil(scene.output_interval / scene.time_step - 1e-9))
    return scene.replace(dt=scene.output_interval / n)


def fem_points(strip_t_end, ref):
    from jmpm import fem

    rows = []
    for refine, dt in ((1, 5.0), (2, 1.0)):
        scene = jmpm.scenes.seed_column(dt="auto")
        t0 = time.perf_counter()
        r = fem.simulate(None, scene, refine=refine, dt=dt)
        wall = time.perf_counter() - t0
        out = dict(times=np.asarray(r.times), settlements=np.asarray(r.settlements), pore_pressure=np.asarray(r.pore_pressure))
        ds, dp = seed_error(scene, out)
        rows.append(dict(scene="seed_column", solver="fem", knob=f"FEM refine {refine}, dt {dt}", wall_s=round(wall, 3),
                         settlement_error=ds, pressure_error=dp))
        print(json.dumps(rows[-1]), flush=True)
    scene = jmpm.scenes.strip_footing(dt="auto", t_end=strip_t_end)
    t0 = time.perf_counter()
    r = fem.simulate(None, scene, refine=1, dt=2.0)
    wall = time.perf_counter() - t0
    out = dict(times=np.asarray(r.times), settlements=np.asarray(r.settlements), pore_pressure=np.asarray(r.pore_pressure))
    ds, dp = strip_error(scene, out, ref)
    rows.append(dict(scene="strip_footing", solver="fem", knob="FEM refine 1, dt 2 (vs stored refine 2)",
                     wall_s=round(wall, 3), settlement_error=ds, pressure_error=dp))
    print(json.dumps(rows[-1]), flush=True)
    return rows


def pareto(points):
    """Indices of the points not beaten in both wall time and error."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], np.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for ax, name in zip(axes, ("seed_column", "strip_footing")):
        ok = [r for r in rows if r["scene"] == name and "settlement_error" in r and r.get("status", 0) == 0]
        pts = [(r["wall_s"], max(r["settlement_error"], 1e-7)) for r in ok]
        for r, (w, e) in zip(ok, pts):
            fem_ = r["solver"] == "fem"
            ax.loglog(w, e, "s" if fem_ else "o", color="C3" if fem_ else ("C1" if r.get("dtype") == "float32" else "C0"),
                      ms=6, alpha=0.8)
            label = r["knob"] if fem_ else f"h={r['cell_size']:g} n={r['points_per_cell']} dt={r['dt']:.2g}"
            ax.annotate(label, (w, e), fontsize=6, xytext=(3, 3), textcoords="offset points")
        mpm = [i for i, r in enumerate(ok) if r["solver"] == "mpm"]
        fx = [pts[mpm[i]] for i in pareto([pts[i] for i in mpm])]
        ax.loglog([p[0] for p in fx], [p[1] for p in fx], "k--", lw=1, label="Pareto front (MPM)")
        ax.set_xlabel("wall time after compile [s]")
        ax.set_ylabel("settlement error" + (" vs Terzaghi (of final)" if name == "seed_column" else " vs FEM (of max)"))
        ax.set_title(name + "  (blue: MPM float64, orange: float32, red squares: FEM)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--strip-t-end", type=float, default=None, help="s of strip_footing history (default 200 quick, 1000 full)")
    ap.add_argument("--out", default="out/work_precision")
    a = ap.parse_args()
    t_strip = a.strip_t_end or (200.0 if a.quick else 1000.0)
    rows = sweep(a.quick, t_strip)
    out = Path(a.out)
    os.makedirs(out.parent, exist_ok=True)
    with open(out.with_suffix(".json"), "w") as fh:
        json.dump(rows, fh, indent=1)
    keys = sorted({k for r in rows for k in r})
    with open(out.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    plot(rows, out.with_suffix(".png"))
    print(f"wrote {out}.csv/.json/.png")


if __name__ == "__main__":
    main()
