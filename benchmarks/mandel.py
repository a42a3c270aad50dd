"""Mandel's problem: time-step and cell-size convergence of the plate settlement and the centre pressure.

    python benchmarks/mandel.py [--cells 8] [--steps 200 400 800 1600] [--shape-functions gimp linear]
                                [--h-cells 2 4 8 16] [--h-steps 25] [--pressure-jump 0.1] [--curves mandel.png]

A plane-strain saturated specimen 2a = 2 m wide, b = 1 m high (half model: x = 0 a roller symmetry
plane, the bottom a roller, the right side free and drained), squeezed by a smooth rigid impermeable plate
over its whole top under a force ramped over 1% of the consolidation time a^2 / c and held
(`jmpm.analysis.analytic.Mandel` the reference).  Errors: the plate settlement at the end, relative; the
centre pressure (sensor at x = 0, y = b / 2), the largest error over the frames after the ramp over the
initial pressure p0, and its error at the end.  The dt study divides the step at `--cells` cells per
half-width; the h study refines the cells at fixed dt / h^2 (`--h-steps` steps at the first of
`--h-cells`).  One JSON line per run, then per study a table of the errors and the observed orders
log2(e_k / e_{k+1}) (per halving of dt, per halving of h).  `--curves` draws the centre pressure and the
settlement of the finest runs against the series.
"""

import argparse
import json
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jmpm  # noqa: E402
from jmpm.analysis.analytic import Mandel  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

A, B_HEIGHT, Q = 1.0, 1.0, 10.0  # half-width, height [m], mean plate stress [kPa]
MATERIAL = dict(E=1.0e4, nu=0.2, k=1.0e-4, rho=2.0)
T_END = 9.0  # about the consolidation time a^2 / c (8.85 s)
RAMP = T_END / 100
FRAMES = 40
METRICS = ("settlement", "p_centre_max", "p_centre_end")


def reference():
    m = jmpm.Material(**MATERIAL)
    return Mandel(a=A, E=m.E, nu=m.nu, k=m.k, gamma_w=m.rho_w * 9.81, porosity=m.porosity, Kf=m.Kf,
                  force=jmpm.Ramp(Q * A, RAMP))


def scene(cells, n_steps, integrator, shape_functions):
    h = A / cells
    return jmpm.Scene(
        grid=jmpm.Grid(cell_size=h, shape=(cells + 2, round(B_HEIGHT / h))), bodies=(jmpm.Rectangle(0, 0, A, B_HEIGHT),),
        material=jmpm.Material(**MATERIAL), walls=jmpm.Walls(left="roller", right="free", bottom="roller", top="free"),
        drainage=jmpm.Drainage(left=False, right=False, bottom=False, top=False),
        footings=(jmpm.RigidFooting(0.0, A, force=jmpm.Ramp(Q * A, RAMP)),), sensors=((0.0, B_HEIGHT / 2),),
        integrator=integrator, dt=T_END / n_steps, t_end=T_END, output_interval=T_END / FRAMES,
        shape_functions=shape_functions, name="mandel")


def errors(r, ref):
    t = np.asarray(r.times)
    s = np.asarray(r.footing_settlement[:, 0])
    p = np.asarray(r.pore_pressure[:, 0])
    F = np.asarray(r.footing_force[:, 0])
    p0 = ref.initial_pressure()
    after = t - (t[1] - t[0]) >= RAMP  # frames whose interval (the force is its mean) is past the ramp
    p_ref = ref.pressure(0.0, t)[:, 0]
    s_ref = ref.settlement(t, B_HEIGHT)
    return dict(settlement=float(s[-1] / s_ref[-1] - 1), p_centre_max=float(np.max(np.abs(p - p_ref)[after]) / p0),
                p_centre_end=float((p[-1] - p_ref[-1]) / p0), force=float(np.max(np.abs(F[after] / (Q * A) - 1))),
                rise=float(p.max() / p0), status=int(r.final.status))


def run(cells, n_steps, shape_functions, pressure_jump):
    kw = {} if pressure_jump is None else dict(pressure_jump=pressure_jump)
    t0 = time.perf_counter()
    r = jmpm.simulate(jmpm.Params(), scene(cells, n_steps, jmpm.Implicit(**kw), shape_functions))
    out = dict(shape_functions=shape_functions, cells=cells, steps=n_steps, wall_s=round(time.perf_counter() - t0, 1),
               **errors(r, ref := reference()))
    print(json.dumps(out), flush=True)
    return out, r, ref


def table(title, rows, key, self_convergence):
    """The errors of a refinement study and their observed orders.  Against the series,
    log2(|e_k-1| / |e_k|); with `self_convergence` (the dt study at fixed h, whose errors tend to
    the cells' own error, not to 0) also the orders of the changes from run to run,
    log2(|e_k-1 - e_k-2| / |e_k - e_k-1|), and the Richardson limit of the last three runs."""
    print(f"\n{title}")
    print(f"{key:>6} " + " ".join(f"{m:>14} {'order':>6}" + (f" {'change':>10} {'order':>6}" if self_convergence else "")
                                  for m in METRICS))
    for i, row in enumerate(rows):
        cols = []
        for m in METRICS:
            e = [r[m] for r in rows[:i + 1]]
            cols.append(f"{e[-1]:14.3e} {_order(e[-2], e[-1]) if i else '':>6}")
            if self_convergence:
                change = f"{e[-1] - e[-2]:10.2e}" if i else ""
                cols.append(f" {change:>10} {_order(e[-2] - e[-3], e[-1] - e[-2]) if i > 1 else '':>6}")
        print(f"{row[key]:>6} " + " ".join(cols))
    for m in METRICS:
        e = [row[m] for row in rows]
        line = f"  {m}: |error| non-increasing {all(abs(b) <= abs(a) for a, b in zip(e, e[1:]))}"
        if self_convergence and len(e) > 2:
            ratio = (e[-2] - e[-3]) / (e[-1] - e[-2]) if e[-1] != e[-2] else np.inf
            line += (f"; changes shrinking {all(abs(b - a) < abs(a - z) for z, a, b in zip(e, e[1:], e[2:]))}"
                     f"; Richardson limit {e[-1] + (e[-1] - e[-2]) / (ratio - 1):.4e}")
        print(line)


def _order(a, b):
    return f"{np.log2(abs(a) / abs(b)):6.2f}" if a != 0 and b != 0 else ""


def curves(path, results, ref):
    import matplotlib  # only --curves draws (the Agg backend: no display needed)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_p, ax_s) = plt.subplots(1, 2, figsize=(11, 4))
    tt = np.linspace(0.0, T_END, 400)
    p0 = ref.initial_pressure()
    ax_p.plot(tt, ref.pressure(0.0, tt)[:, 0] / p0, "k-", lw=1.5, label="series")
    ax_s.plot(tt, 1e3 * ref.settlement(tt, B_HEIGHT), "k-", lw=1.5, label="series")
    for label, r in results:
        t = np.asarray(r.times)
        ax_p.plot(t, np.asarray(r.pore_pressure[:, 0]) / p0, "o", ms=3, label=label)
        ax_s.plot(t, 1e3 * np.asarray(r.footing_settlement[:, 0]), "o", ms=3, label=label)
    ax_p.set(xlabel="time [s]", ylabel="centre pressure / p0", title="Mandel: centre pressure")
    ax_s.set(xlabel="time [s]", ylabel="plate settlement [mm]", title="Mandel: plate settlement")
    for ax in (ax_p, ax_s):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=8)
    ap.add_argument("--steps", type=int, nargs="*", default=[200, 400, 800, 1600])
    ap.add_argument("--shape-functions", nargs="+", default=["gimp", "linear"])
    ap.add_argument("--h-cells", type=int, nargs="*", default=[2, 4, 8, 16])
    ap.add_argument("--h-steps", type=int, default=25, help="steps at the first of --h-cells (dt / h^2 then fixed)")
    ap.add_argument("--pressure-jump", type=float, default=None, help="Implicit.pressure_jump (default: its default)")
    ap.add_argument("--curves", default=None, help="PNG of the finest runs' curves against the series")
    a = ap.parse_args()
    drawn, ref = [], reference()
    for sf in a.shape_functions:
        rows = []
        for n in a.steps:
            out, r, _ = run(a.cells, n, sf, a.pressure_jump)
            rows.append(out)
        if rows:
            table(f"dt study, {sf}, {a.cells} cells per half-width", rows, "steps", True)
            drawn.append((f"{sf}, {a.cells} cells, {a.steps[-1]} steps", r))
        rows = []
        for cells in a.h_cells:
            n = round(a.h_steps * (cells / a.h_cells[0]) ** 2)
            out, r, _ = run(cells, n, sf, a.pressure_jump)
            rows.append(out)
        if rows:
            table(f"h study, {sf}, dt / h^2 fixed ({a.h_steps} steps at {a.h_cells[0]} cells)", rows, "cells", False)
    if a.curves:
        curves(a.curves, drawn, ref)


if __name__ == "__main__":
    main()
