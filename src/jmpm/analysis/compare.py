"""MPM against the FEM reference (and Terzaghi where it applies) for a built-in scene.

    python -m jmpm.compare seed_column --out out [--dt 0.008] [--fresh-fem]

Runs `jmpm.simulate` on the scene (default cell size 0.5 m, 2 x 2 points per cell, dt from
`jmpm.stable_dt` rounded to divide the output interval), reads the stored FEM history from
the package data (`jmpm.fem.references`; or runs the FEM with --fresh-fem), prints the largest differences after the first
tenth of the loading and writes `<scene>_compare.png` (settlement of every gauge and pressure at
every sensor against time).
"""

from __future__ import annotations

import argparse
import os

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from jmpm.analysis.analytic import Terzaghi
from jmpm.analysis.plotting import pick_time_unit
from jmpm.discretisation import Params
from jmpm.problem import scenes
from jmpm.run.simulate import simulate


def mpm_dt(scene):
    """The scene's dt="auto" choice: the largest stable dt that divides the output interval [s]."""
    return scene.replace(dt="auto").time_step


def differences(mpm, ref, scene):
    """Largest |MPM - FEM| per gauge (relative to the FEM) and per sensor (over the load), after the
    first tenth of the loading."""
    # jmpm.fem needs scikit-fem, the optional `fem` extra: imported when a comparison is made
    from jmpm.fem.references import column_differences, first_tenth, load_scale

    q, _ = load_scale(scene)
    return column_differences(mpm, ref, q, first_tenth(scene))


def plot_compare(mpm, ref, scene, path, theory=None, time_unit="auto"):
    """Settlement [mm] of every gauge and excess pore pressure [kPa] at every sensor against time,
    MPM-FDM (solid) over the FEM reference (dotted, in the same colour) and Terzaghi (dashed black)
    where given; time in the unit `jmpm.plotting.pick_time_unit` chooses (or `time_unit`).
    path: PNG file; None: return the `Figure`."""
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    name, sec = pick_time_unit(float(np.asarray(mpm.times)[-1]), time_unit)
    t = np.asarray(mpm.times) / sec
    t_ref = np.asarray(ref["times"]) / sec
    for i, g in enumerate(scene.gauges):
        (ln,) = a1.plot(t, 1e3 * np.asarray(mpm.settlements)[:, i], label=f"MPM-FDM {g.name}")
        a1.plot(t_ref, 1e3 * ref["settlements"][:, i], ":", lw=2.5, color=ln.get_color(), zorder=3,
                label=f"FEM {g.name}")
    if theory is not None:
        a1.plot(t, 1e3 * theory.settlement(t * sec), "k--", lw=1.4, zorder=4, label="Terzaghi")
    a1.set_ylabel("settlement [mm]")
    a1.invert_yaxis()
    a1.legend(fontsize=7)
    for j, (x, y) in enumerate(scene.sensor_positions):
        (ln,) = a2.plot(t, np.asarray(mpm.pore_pressure)[:, j], lw=1, label=f"({x:g}, {y:g})")
        a2.plot(t_ref, ref["pore_pressure"][:, j], ":", lw=2, color=ln.get_color(), zorder=3)
    a2.set_ylabel("excess pore pressure [kPa]")
    handles = a2.get_legend_handles_labels()[0] + [
        Line2D([], [], color="0.3", lw=1, label="MPM-FDM (solid)"),
        Line2D([], [], color="0.3", ls=":", lw=2, label="FEM reference (dotted)")]
    a2.legend(handles=handles, fontsize=6, ncol=2, title="piezometer at (x, y) [m] (initial position)",
              title_fontsize=7)
    for a in (a1, a2):
        a.set_xlabel(f"time [{name}]")
        a.grid(alpha=0.3)
    fig.suptitle(f"{scene.name}: MPM-FDM against the FEM reference")
    if path is None:
        return fig
    fig.savefig(path, dpi=120)
    return path


def run(name, out="out", dt=None, fresh_fem=False, data=None):
    base = getattr(scenes, name)()
    scene = base.replace(dt=dt or mpm_dt(base))
    mpm = simulate(Params(), scene)
    if fresh_fem:
        # jmpm.fem needs scikit-fem, the optional `fem` extra
        from jmpm.fem import simulate as fem_simulate  # (the optional extra, as above)
        from jmpm.fem.references import REFERENCES  # (the optional extra, as above)

        refine, fdt = REFERENCES[name][1]
        r = fem_simulate(None, base, refine=refine, dt=fdt)
        ref = dict(times=r.times, settlements=r.settlements, pore_pressure=r.pore_pressure)
    else:
        # jmpm.fem needs scikit-fem, the optional `fem` extra
        from jmpm.fem.references import load_reference, reference_path

        ref = load_reference(os.path.join(data, f"{name}.h5") if data else reference_path(name))
    ds, dp = differences(mpm, ref, scene)
    theory = Terzaghi.for_scene(scene) if name in ("seed_column", "terzaghi") else None
    os.makedirs(out, exist_ok=True)
    path = plot_compare(mpm, ref, scene, os.path.join(out, f"{name}_compare.png"), theory)
    return scene, ds, dp, path


def main(argv=None):
    ap = argparse.ArgumentParser(description="MPM against the FEM reference for a built-in scene")
    ap.add_argument("scene", choices=["seed_column", "terzaghi", "strip_footing", "bank_load"])
    ap.add_argument("--out", default="out")
    ap.add_argument("--dt", type=float, default=None, help="MPM time step [s] (default: stable, dividing the output interval)")
    ap.add_argument("--fresh-fem", action="store_true", help="run the FEM instead of reading the stored reference")
    a = ap.parse_args(argv)
    scene, ds, dp, path = run(a.scene, a.out, a.dt, a.fresh_fem)
    print(f"{scene.name} (MPM dt = {scene.time_step:.4g} s), after the first tenth of the loading:")
    for g, d in zip(scene.gauges, ds):
        print(f"  settlement {g.name:>12}: max |MPM - FEM| / FEM = {100 * d:.2f}%")
    for (x, y), d in zip(scene.sensor_positions, dp):
        print(f"  pressure at ({x:g}, {y:g}) m: max |MPM - FEM| / q = {100 * d:.2f}%")
    print("wrote", path)


if __name__ == "__main__":
    main()
