"""Stability stress test: does the solver either give the right answer or stop with an error?

    python benchmarks/stability.py [--quick] [--out out/stability.json]

Each case is a 10 m column (Terzaghi's problem, where the theory is known) with one parameter
changed from the paper's values: k, E, nu, Kf, points per cell, column width, step or ramp load,
and dt as a multiple of the measured limit `jmpm.critical_dt` (beyond 1 the up-front refusal is
bypassed, to see what the scheme itself does).  A run is classified as

* "refused" / "error": the solver raised ConfigError / SimulationError (with its message);
* "ok": it finished and the settlement and pressures match Terzaghi (within 2% of the final
  settlement and 2% of the load, at every frame);
* "WRONG": it finished without an error but disagrees with Terzaghi; the goal is none;
* the reference is Terzaghi while the strain q/M is at most 2%, the large-strain consolidation
  solution (`jmpm.analytic.LargeStrainConsolidation`, the same law at finite strain) above it
  (E = 100 kPa under 50 kPa: 13%; soft columns loaded to 1%, 10% and 30% final strain);

Every dt of one case covers the same physical window (so a difference between dt's is the dt's
doing); the smallest dt of the range (1e-5 s) runs at most 2.5 million steps (25 s).  Frames are
compared once the drained-top boundary layer sqrt(cv t) spans two cells.
* the checkerboard index |sum (-1)^(i+j) p_E| / sum |p_E| of the last cell pressures is reported
  (about 0 for a smooth field, 1 for a pure checkerboard).
"""

import argparse
import json
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jmpm  # noqa: E402
from jmpm.analysis.analytic import LargeStrainConsolidation, Terzaghi  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def run_case(change, dt_factor, frames=30, dt_abs=None):
    material = dict(E=4350.0, nu=0.45, k=5.52e-5, Kf=2.2e6)
    scene_kw = dict(points_per_cell=2, width_cells=1)
    load, q = "step", 50.0
    for k, v in change.items():
        if k in material:
            material[k] = v
        elif k == "load":
            load = v
        elif k == "strain":  # the load that gives this final strain, 1 - exp(-q / M)
            nu = material["nu"]
            M = material["E"] * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
            q = M * np.log(1.0 / (1.0 - v))
        else:
            scene_kw[k] = v
    base = (jmpm.scenes.terzaghi if load == "step" else jmpm.scenes.seed_column)(
        material=jmpm.Material(**material), **scene_kw)
    W = base.grid.shape[0] * base.grid.cell_size
    if load == "ramp 1 s":  # 50 undrained wave periods: quasi-static, and short enough for tiny dt
        base = base.replace(loads=(jmpm.SurfaceLoad(0.0, W, jmpm.Ramp(q, 1.0)),))
    elif q != 50.0:
        base = base.replace(loads=(jmpm.SurfaceLoad(0.0, W, jmpm.Step(q) if load == "step" else jmpm.Ramp(q, 1000.0)),))
    dt_crit = jmpm.critical_dt(base)
    dt = dt_abs if dt_abs is not None else dt_factor * dt_crit
    th = Terzaghi.for_scene(base)
    strain = q / th.M
    ref = th if strain <= LARGE_STRAIN else LargeStrainConsolidation.for_scene(base)
    # one physical window for every dt of a case: a quarter of the consolidation time, but 300 to 30000
    # steps of 0.9 dt_crit; at most MAX_STEPS steps (a very small dt covers less)
    t_c = th.H**2 / th.cv
    dt_ref = 0.9 * dt_crit
    window = min(max(0.25 * t_c, 300 * dt_ref), 30000 * dt_ref, MAX_STEPS * dt)
    interval = dt * max(1, round(window / frames / dt))
    scene = base.replace(dt=dt, output_interval=interval, t_end=frames * interval, output=jmpm.OutputOptions(save_fields=True))
    out = dict(change=change, dt_factor=dt / dt_crit, dt=dt, n_steps=scene.n_steps, strain=strain)
    t0 = time.perf_counter()
    try:
        r = jmpm.simulate(jmpm.Params(), scene, check_stability=dt <= dt_crit)
    except jmpm.ConfigError as e:
        return dict(out, result="refused", message=str(e)[:160])
    except jmpm.SimulationError as e:
        return dict(out, result="error", message=str(e)[:160])
    t = np.asarray(r.times)
    # Terzaghi is quasi-static; a step load rings (an elastic wave, damped only by Darcy flow and the
    # Newmark constants, less so at small dt).  Compare where the ringing has gone: the later half of
    # the window and at least 50 undrained transit periods 4H/c_u in.
    mat = base.material
    c_u = np.sqrt((th.M + mat.Kf / mat.porosity) / mat.rho)  # undrained P-wave speed
    t_from = max(0.5 * t[-1], 50 * 4 * th.H / c_u) if load == "step" else 1.0 if load == "ramp 1 s" else 0.0
    late = t >= t_from
    out["compared_from_s"] = float(t_from)
    if not np.any(late):
        return dict(out, result="no-ref", message=f"window {t[-1]:.3g} s is all dynamic ringing (t_from = {t_from:.3g} s)",
                    wall_s=time.perf_counter() - t0)
    t = t[late]
    s_th = ref.settlement(t)
    s_final = th.H / th.M * q if ref is th else ref.final_settlement()
    z = 10.0 - scene.sensor_positions[:, 1]
    ds = float(np.max(np.abs(np.asarray(r.settlement)[late] - s_th)) / s_final)
    # pressures where the consolidation boundary layer at the drained top is resolved: sqrt(cv t) spans two
    # cells, or the sensor lies well below the layer (before that the cell-centred drained boundary is
    # under-resolved: a few % of q at the top sensors, whatever dt)
    h = scene.grid.cell_size
    layer = np.sqrt(th.cv * t)[:, None]
    resolved = (layer >= 2 * h) | (z[None, :] >= 3 * layer + 2 * h)
    diff = np.abs(np.asarray(r.pore_pressure)[late] - ref.pressure(z, t))
    dp = float(np.max(np.where(resolved, diff, 0.0)) / q)
    p = np.asarray(r.fields["p_cell"][-1]).reshape(scene.grid.shape[1], scene.grid.shape[0])
    j, i = np.indices(p.shape)
    cb = float(abs(np.sum((-1.0) ** (i + j) * p)) / max(np.sum(np.abs(p)), 1e-300))
    result = "ok" if ds < 0.02 and dp < 0.02 else "WRONG"
    return dict(out, result=result, reference="terzaghi" if ref is th else "large strain",
                settlement_err=ds, pressure_err=dp, checkerboard=cb,
                cg_iterations_per_step=r.cg_iterations_per_step, wall_s=time.perf_counter() - t0)


MAX_STEPS = 2_500_000
LARGE_STRAIN = 0.02  # q / M above which the large-strain solution is the reference


def cases(quick):
    changes = [{}]
    changes += [{"k": k} for k in ((1e-10, 1e-6, 1e-3, 1e-2) if not quick else (1e-8, 1e-3))]
    changes += [{"E": E} for E in ((1e2, 1e4, 1e5, 1e6) if not quick else (1e2, 1e5))]
    changes += [{"nu": nu} for nu in ((0.0, 0.3, 0.49) if not quick else (0.0, 0.49))]
    changes += [{"Kf": Kf} for Kf in ((1e4, 1e5, 1e7) if not quick else (1e4,))]
    changes += [{"points_per_cell": n} for n in ((1, 3, 4) if not quick else (1, 4))]
    changes += [{"width_cells": w} for w in ((2, 8) if not quick else (4,))]
    changes += [{"load": "ramp"}]
    changes += [{"nu": 0.0, "Kf": 1e4}, {"nu": 0.3, "Kf": 1e3}]
    soft = dict(E=1000.0, nu=0.25, k=5e-4)  # large strains: final strain 1%, 10%, 30%, step and ramp
    changes += [dict(soft, strain=e, load=ld) for e in ((0.01, 0.1, 0.3) if not quick else (0.3,))
                for ld in ("step", "ramp")]
    factors = (0.5, 0.9, 1.1) if quick else (0.1, 0.5, 0.9, 1.0, 1.1, 1.5)
    out = [(c, f, None) for c in changes for f in factors]
    out += [({"load": "ramp 1 s"}, None, 1e-5), ({"load": "ramp 1 s"}, 0.9, None),  # the smallest dt of the range
            ({"load": "ramp 1 s", "k": 1e-3}, None, 1e-5)]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="out/stability.json")
    a = ap.parse_args()
    rows = []
    for change, f, dt_abs in cases(a.quick):
        row = run_case(change, f, dt_abs=dt_abs)
        rows.append(row)
        extra = (f"s_err {row['settlement_err']:.2%} p_err {row['pressure_err']:.2%} cb {row['checkerboard']:.2g}"
                 if "settlement_err" in row else row.get("message", "")[:90])
        print(f"{json.dumps(change):28s} dt = {row['dt_factor']:6.4f} dt_crit ({row['dt']:.3g} s): {row['result']:8s} {extra}",
              flush=True)
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(rows, fh, indent=1)
    wrong = [r for r in rows if r["result"] == "WRONG"]
    print(f"{len(rows)} cases, {len(wrong)} wrong without an error")
    for r in wrong:
        print("  WRONG:", json.dumps(r["change"]), f"dt = {r['dt_factor']:.3g} dt_crit")
    plot_map(rows, os.path.splitext(a.out)[0] + ".png")


def plot_map(rows, path):
    """The stability map: one row per case, dt / dt_crit across, coloured by outcome."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = []
    for r in rows:
        lab = json.dumps(r["change"]) if r["change"] else "paper values"
        if lab not in labels:
            labels.append(lab)
    colours = {"ok": "tab:green", "error": "tab:red", "refused": "tab:orange", "WRONG": "black", "no-ref": "tab:gray"}
    fig, ax = plt.subplots(figsize=(8, 0.32 * len(labels) + 1.5))
    for r in rows:
        y = labels.index(json.dumps(r["change"]) if r["change"] else "paper values")
        marker = "s" if r.get("checkerboard", 0) < 0.1 else "x"
        ax.scatter(r["dt_factor"], y, c=colours[r["result"]], marker=marker, s=40)
    for name, c in colours.items():
        ax.scatter([], [], c=c, label=name)
    ax.axvline(1.0, color="k", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_yticks(range(len(labels)), labels, fontsize=7)
    ax.set_xlabel("dt / jmpm.critical_dt (measured limit)")
    ax.set_title("stability stress test: Terzaghi column, one parameter changed")
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=130)


if __name__ == "__main__":
    main()
