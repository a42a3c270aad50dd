"""MPM against the FEM reference (and Terzaghi where it applies) for a built-in scene or a scene file.

    python -m jmpm.analysis.compare seed_column --out out [--dt 0.008] [--fresh-fem]
    jmpm compare examples/terzaghi.toml --out out --refine 2

Runs `jmpm.simulate` on the scene (dt from the scene's stability limit, rounded to divide the
output interval), reads the stored FEM history whose physics matches the scene from the package
data (`jmpm.fem.references`) or, for any other scene (or with --fresh-fem), runs the FEM, prints
the largest differences after the first tenth of the loading and writes `<scene>_compare.png`
(settlement of every gauge and pressure at every sensor against time).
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
from jmpm.problem.scene import ConfigError
from jmpm.problem.scenefile import load_scene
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


def run(scene, out="out", dt=None, fresh_fem=False, data=None, *, refine=None, fem_dt=None):
    """Run the MPM on `scene` (a `Scene` or a built-in scene's name) at `dt` [s] (default: `mpm_dt`)
    and compare it with the FEM: the stored reference whose physics matches the scene (`data`: a
    folder of references named after the scenes instead of the package's), else a fresh FEM run
    (`jmpm.fem.simulate` at `refine` elements per cell, largest step `fem_dt` [s]; for a built-in
    scene the stored reference's resolution by default).  Returns (scene, settlement differences,
    pressure differences, path of the plot, where the reference came from)."""
    # jmpm.fem needs scikit-fem, the optional `fem` extra: imported when a comparison is made
    from jmpm.fem import simulate as fem_simulate
    from jmpm.fem.biot import check_scene  # (the optional extra, as above)
    from jmpm.fem.references import (  # (the optional extra, as above)
        REFERENCES,
        first_tenth,
        load_reference,
        matching_reference,
        reference_path,
    )

    base = getattr(scenes, scene)() if isinstance(scene, str) else scene
    check_scene(base)  # refuse what the FEM does not model before the MPM runs
    if not base.loads:
        raise ConfigError(f"compare measures the differences against the largest surface load: scene {base.name!r} "
                          "has no [[loads]]")
    if base.frame_times[-1] < first_tenth(base):
        raise ConfigError(f"compare starts after the first tenth of the loading ({first_tenth(base):g} s): "
                          f"t_end = {base.t_end:g} s ends before it; raise t_end")
    ref, source = None, "fresh FEM"
    if not fresh_fem:
        if data or (isinstance(scene, str) and reference_path(scene)):  # a built-in scene: its stored history
            ref = load_reference(os.path.join(data, f"{base.name}.h5") if data else reference_path(scene))
        else:
            ref = _frames_of(matching_reference(base), base.frame_times)
        source = "stored FEM reference"
    if ref is None:
        stored = REFERENCES[base.name][1] if base.name in REFERENCES else (2, None)
        r = fem_simulate(None, base, refine=refine or stored[0], dt=fem_dt or stored[1])
        ref, source = dict(times=r.times, settlements=r.settlements, pore_pressure=r.pore_pressure), "fresh FEM"
    mpm_scene = base.replace(dt=dt or mpm_dt(base))
    mpm = simulate(Params(), mpm_scene)
    ds, dp = differences(mpm, ref, mpm_scene)
    theory = Terzaghi.for_scene(mpm_scene) if base.name in ("seed_column", "terzaghi") else None
    os.makedirs(out, exist_ok=True)
    path = plot_compare(mpm, ref, mpm_scene, os.path.join(out, f"{base.name}_compare.png"), theory)
    return mpm_scene, ds, dp, path, source


def _frames_of(ref, times):
    """The stored reference `ref` cut to the frame times `times` [s] (a shorter run of the same physics), or
    None where it does not hold them."""
    if ref is None or len(ref["times"]) < len(times) or not np.allclose(ref["times"][:len(times)], times):
        return None
    return {k: (v[:len(times)] if k in ("times", "settlements", "pore_pressure") else v) for k, v in ref.items()}


def add_arguments(ap):
    """Declare compare's arguments on an argparse parser (`python -m jmpm.analysis.compare` and `jmpm compare`)."""
    ap.add_argument("scene", help="built-in scene (seed_column, terzaghi, strip_footing, bank_load: a stored FEM "
                    "reference) or a .toml scene file (the FEM runs: one rectangular linear elastic body, surface loads)")
    ap.add_argument("--out", default="out", help="folder of SCENE_compare.png (default: out)")
    ap.add_argument("--dt", type=positive("--dt"), default=None,
                    help="MPM time step [s] (default: stable, dividing the output interval)")
    ap.add_argument("--fresh-fem", action="store_true", help="run the FEM instead of reading the stored reference")
    ap.add_argument("--refine", type=positive("--refine", int), default=None,
                    help="FEM elements per grid cell along each axis when the FEM runs (default: the stored "
                         "reference's, 2 for other scenes)")
    ap.add_argument("--fem-dt", type=positive("--fem-dt"), default=None,
                    help="largest FEM time step [s] when the FEM runs (default: the stored reference's, else "
                         "output interval / 20)")


def positive(name, kind=float):
    """An argparse type: a finite number (`kind` float, or int for a whole one) > 0, refused with a
    message naming the option `name`."""

    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            what = "a whole number" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{name} must be {what}, got {text!r}") from None
        if not (v > 0 and np.isfinite(v)):
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {text!r}")
        return v

    return parse


def report(scene, ds, dp, path, source):
    """Print the differences `run` returned."""
    print(f"{scene.name} (MPM dt = {scene.time_step:.4g} s) against the {source}, after the first tenth of the "
          "loading:")
    for g, d in zip(scene.gauges, ds):
        print(f"  settlement {g.name:>12}: max |MPM - FEM| / FEM = {100 * d:.2f}%")
    for (x, y), d in zip(scene.sensor_positions, dp):
        print(f"  pressure at ({x:g}, {y:g}) m: max |MPM - FEM| / q = {100 * d:.2f}%")
    print("wrote", path)


def main(argv=None):
    ap = argparse.ArgumentParser(description="MPM against the FEM reference for a scene")
    add_arguments(ap)
    a = ap.parse_args(argv)
    scene = load_scene(a.scene) if a.scene.endswith(".toml") or os.path.sep in a.scene else a.scene
    report(*run(scene, a.out, a.dt, a.fresh_fem, refine=a.refine, fem_dt=a.fem_dt))


if __name__ == "__main__":
    main()
