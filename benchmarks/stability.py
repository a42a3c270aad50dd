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
* the checkerboard index |sum (-1)^(i+j) p_E| / sum |p_E| of the last cell pressures is reported
  (about 0 for a smooth field, 1 for a pure checkerboard).
"""

import argparse
import importlib
import json
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jmpm  # noqa: E402
from jmpm.analytic import Terzaghi  # noqa: E402

sim = importlib.import_module("jmpm.simulate")


def run_case(change, dt_factor, frames=30):
    material = dict(E=4350.0, nu=0.45, k=5.52e-5, Kf=2.2e6)
    scene_kw = dict(points_per_cell=2, width_cells=1)
    load = "step"
    for k, v in change.items():
        if k in material:
            material[k] = v
        elif k == "load":
            load = v
        else:
            scene_kw[k] = v
    base = (jmpm.scenes.terzaghi if load == "step" else jmpm.scenes.seed_column)(
        material=jmpm.Material(**material), **scene_kw)
    dt = dt_factor * jmpm.critical_dt(base)
    th = Terzaghi.for_scene(base)
    # a quarter of the consolidation time, but 300 to 30000 steps, in `frames` frames
    t_c = th.H**2 / th.cv
    interval = min(max(0.25 * t_c, 300 * dt), 30000 * dt) / frames
    interval = dt * max(1, round(interval / dt))
    scene = base.replace(dt=dt, output_interval=interval, t_end=frames * interval, save_fields=True)
    out = dict(change=change, dt_factor=dt_factor, dt=dt, n_steps=scene.n_steps)
    check = sim._host_checks
    if dt_factor > 1:
        sim._host_checks = lambda *a: None
    t0 = time.perf_counter()
    try:
        r = jmpm.simulate(jmpm.Params(), scene)
    except jmpm.ConfigError as e:
        return dict(out, result="refused", message=str(e)[:160])
    except jmpm.SimulationError as e:
        return dict(out, result="error", message=str(e)[:160])
    finally:
        sim._host_checks = check
    t = np.asarray(r.times)
    s_th = th.settlement(t)
    s_final = th.H / th.M * 50.0
    z = 10.0 - scene.sensor_positions[:, 1]
    ds = float(np.max(np.abs(np.asarray(r.settlement) - s_th)) / s_final)
    dp = float(np.max(np.abs(np.asarray(r.pore_pressure) - th.pressure(z, t))) / 50.0)
    p = np.asarray(r.fields["p_cell"][-1]).reshape(scene.grid.shape[1], scene.grid.shape[0])
    j, i = np.indices(p.shape)
    cb = float(abs(np.sum((-1.0) ** (i + j) * p)) / max(np.sum(np.abs(p)), 1e-300))
    ok = ds < 0.02 and dp < 0.02
    return dict(out, result="ok" if ok else "WRONG", settlement_err=ds, pressure_err=dp, checkerboard=cb,
                wall_s=time.perf_counter() - t0)


def cases(quick):
    changes = [{}]
    changes += [{"k": k} for k in ((1e-10, 1e-6, 1e-3, 1e-2) if not quick else (1e-8, 1e-3))]
    changes += [{"E": E} for E in ((1e2, 1e4, 1e5, 1e6) if not quick else (1e2, 1e5))]
    changes += [{"nu": nu} for nu in ((0.0, 0.3, 0.49) if not quick else (0.0, 0.49))]
    changes += [{"Kf": Kf} for Kf in ((1e4, 1e5, 1e7) if not quick else (1e4,))]
    changes += [{"points_per_cell": n} for n in ((1, 3, 4) if not quick else (1, 4))]
    changes += [{"width_cells": w} for w in ((2, 8) if not quick else (4,))]
    changes += [{"load": "ramp"}]
    factors = (0.5, 0.9, 1.1) if quick else (0.1, 0.5, 0.9, 1.0, 1.1, 1.5)
    return [(c, f) for c in changes for f in factors]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="out/stability.json")
    a = ap.parse_args()
    rows = []
    for change, f in cases(a.quick):
        row = run_case(change, f)
        rows.append(row)
        extra = (f"s_err {row['settlement_err']:.2%} p_err {row['pressure_err']:.2%} cb {row['checkerboard']:.2g}"
                 if "settlement_err" in row else row.get("message", "")[:90])
        print(f"{json.dumps(change):28s} dt = {f:4.2f} dt_crit: {row['result']:8s} {extra}", flush=True)
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(rows, fh, indent=1)
    wrong = [r for r in rows if r["result"] == "WRONG"]
    print(f"{len(rows)} cases, {len(wrong)} wrong without an error")


if __name__ == "__main__":
    main()
