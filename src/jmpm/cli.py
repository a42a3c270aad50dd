"""The `jmpm` command line: run a scene with progress, inspect and plot run files, FEM references.

    jmpm run seed_column --dt auto --out run.h5          # progress bar, frames written as they come
    jmpm run seed_column --out run.h5 --resume           # continue an interrupted run
    jmpm info run.h5
    jmpm plot run.h5 --out figures/
    jmpm export run.h5 --vtk vtk/                        # ParaView: open vtk/particles.pvd, vtk/cells.pvd
    jmpm export run.h5 --csv run.csv                     # the histories, units in the header
    jmpm fem strip_footing --out ref.h5
    jmpm compare strip_footing --out figures/

SCENE is a built-in scene name (seed_column, terzaghi, strip_footing, bank_load, levee,
granular_collapse) or a TOML scene file.  Every user error (bad option, scene, parameter, unreadable or crafted run file,
unwritable output) prints one line ``jmpm: error: ...`` saying what to change and exits with status
2; a run refused before it starts leaves no file.  A run that fails or is interrupted part-way
leaves a readable file with every completed frame and the attribute complete = False.  Everything
computes in float64 unless --float32 is given.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import sys
from types import SimpleNamespace

import numpy as np

from jmpm import xla
from jmpm.analysis import compare
from jmpm.analysis.analytic import Terzaghi
from jmpm.analysis.compare import positive
from jmpm.analysis.plotting import (
    plot_deformed,
    plot_footing,
    plot_isochrones,
    plot_plastic_strain,
    plot_pressures,
    plot_settlement,
)
from jmpm.discretisation import Params, discretize
from jmpm.integrators.step import initial_state
from jmpm.integrators.table import integrator_as
from jmpm.io import hdf5 as io
from jmpm.io import tables
from jmpm.problem import scenes
from jmpm.problem.options import OutputOptions
from jmpm.problem.scene import ConfigError
from jmpm.problem.scenefile import load_scene
from jmpm.problem.units import TIME_UNITS, pick_time_unit
from jmpm.run.progress import RunProgress, describe_steps
from jmpm.run.simulate import MAX_STEPS, SimulationError, resolve_dtype, simulate_chunks, validate_run

BUILTIN = ("seed_column", "terzaghi", "strip_footing", "bank_load", "levee", "granular_collapse")


# a number with a minus sign, exponent included (-1e-5, -.5, -inf): an option's value, never an option
_NEGATIVE_NUMBER = re.compile(r"^-(?:(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|inf|infinity|nan)$", re.IGNORECASE)
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


class _Parser(argparse.ArgumentParser):
    """argparse with one `jmpm: error:` line and exit status 2 for a bad command line, and values
    such as ``--k -1e-5`` taken as the option's value (argparse's own pattern knows no exponent, so
    ``-1e-5`` would read as an unknown option and the option as missing its value)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER  # argparse's hook for negative-number values

    def error(self, message):
        self.exit(2, f"jmpm: error: {message} (see jmpm {self.prog.split()[-1]} --help)\n"
                  if " " in self.prog else f"jmpm: error: {message} (see jmpm --help)\n")


def _dt(text):
    """--dt: a positive number of seconds or 'auto'."""
    if text == "auto":
        return text
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--dt must be a time step in s or 'auto', got {text!r}") from None
    if not (v > 0 and np.isfinite(v)):
        raise argparse.ArgumentTypeError(f"--dt must be > 0 s, got {text!r}")
    return v


def _is_file_scene(text: str) -> bool:
    """A scene argument names a file unless it is a built-in scene's name."""
    return text not in BUILTIN and (text.endswith(".toml") or os.path.sep in text or os.path.isfile(text))


def _read_scene_file(path):
    """load_scene, with a binary file (an HDF5 run file above all) refused in one line."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        head = b""  # load_scene reports the unreadable file
    if head.startswith(HDF5_SIGNATURE):
        raise ConfigError(f"{path} is an HDF5 file, not a TOML scene file: read a run file with jmpm info (or plot, "
                          f"export) {path}; continue an unfinished run with jmpm run SCENE --out {path} --resume")
    if b"\0" in head:
        raise ConfigError(f"{path} is a binary file, not a TOML scene file")
    return load_scene(path)


def _regrid(scene, cell_size):
    """The scene on cells of `cell_size` [m] over the same grid extent (shape recomputed)."""
    g = scene.grid
    x0, y0, x1, y1 = g.extent
    n = [(x1 - x0) / cell_size, (y1 - y0) / cell_size]
    if any(abs(v - round(v)) > 1e-9 * max(1.0, v) or round(v) < 1 for v in n):
        raise ConfigError(f"--cell-size {cell_size:g}: the grid's extent {x1 - x0:g} m x {y1 - y0:g} m is not a "
                          f"whole number of {cell_size:g} m cells; choose a cell size that divides both")
    return scene.replace(grid=dataclasses.replace(g, cell_size=cell_size, shape=(round(n[0]), round(n[1]))))


def _scene(args):

    if _is_file_scene(args.scene):
        scene = _read_scene_file(args.scene)
        if getattr(args, "cell_size", None) is not None:
            scene = _regrid(scene, args.cell_size)
        kw = {k: getattr(args, k) for k in ("t_end", "output_interval", "points_per_cell")
              if getattr(args, k, None) is not None}
        if getattr(args, "dt", None) is not None:
            kw["dt"] = args.dt
        if getattr(args, "integrator", None) is not None:
            kw["integrator"] = integrator_as(scene.integrator, args.integrator)
        scene = scene.replace(**kw) if kw else scene
        return scene.replace(output=OutputOptions(save_fields=True)) if getattr(args, "fields", False) else scene
    if args.scene not in BUILTIN:
        raise ConfigError(f"unknown scene {args.scene!r}; built-in scenes are {', '.join(BUILTIN)}, "
                          "or give a .toml scene file")
    kw = {}
    for name in ("cell_size", "points_per_cell", "t_end", "output_interval", "integrator"):
        v = getattr(args, name, None)
        if v is not None:
            kw[name] = v
    if getattr(args, "dt", None) is not None:
        kw["dt"] = args.dt
    scene = getattr(scenes, args.scene)(**kw)
    if getattr(args, "fields", False):
        scene = scene.replace(output=OutputOptions(save_fields=True))
    return scene


def cmd_run(args):

    precision = "float32" if args.float32 else "float64"
    max_steps = args.max_steps if args.max_steps > 0 else None
    state, first = None, 0
    if args.resume:
        if not os.path.exists(args.out):
            raise ConfigError(f"--resume: {args.out} does not exist")
        run = io.load(args.out)
        if run.complete:
            print(f"{args.out} is already complete ({run.attrs['frames_done']} frames)")
            return 0
        scene, precision, params = run.scene, run.precision, run.params
        validate_run(params, scene, max_steps=max_steps)
        first = int(run.attrs["frames_done"])
        if first:
            model = discretize(scene.replace(t_end=scene.output_interval), resolve_dtype(precision))
            state = io.read_checkpoint(args.out, initial_state(params.resolve(scene, model.x0_p.dtype), model))
        writer = io.RunWriter(args.out, scene, params, mode="a")
    else:
        scene = _scene(args)
        params = Params(E=args.E, nu=args.nu, k=args.k)
        validate_run(params, scene, max_steps=max_steps)  # a refused run leaves no file behind
        io.prepare_output(args.out, overwrite=args.force, what="run file")
        writer = io.RunWriter(args.out, scene, params, mode="w", precision=precision)
    shown = RunProgress(scene, first_frame=first, show_bar=args.progress or sys.stderr.isatty())
    geometry = f", {scene.describe_geometry()}" if scene.axisymmetric else ""
    shown.say(f"{scene.name}: {describe_steps(scene)}, {scene.n_frames} frames ({precision}){geometry} -> {args.out}")
    ok = False
    try:
        for chunk in simulate_chunks(params, scene, args.chunk, state=state, first_frame=first, dtype=precision,
                                     max_steps=max_steps, on_compiled=shown.compiled, initial_frame_alone=True):
            writer.append(chunk)
            shown.chunk(chunk)
        ok = True
    finally:
        shown.close()
        writer.close(complete=ok)
    print(f"done: {args.out}", file=sys.stderr)
    return 0


def cmd_info(args):

    run = io.load(args.file)
    a = run.attrs
    print(f"file      {args.file}")
    print(f"scene     {a['scene_name']}  (jmpm {a['jmpm_version']}, {a['precision']})")
    print(f"params    {json.dumps(a['params'])}")
    if run.scene.axisymmetric:
        print(f"geometry  {run.scene.describe_geometry()}")
    print(f"frames    {a['frames_done']} of {a['n_frames']}  complete: {bool(a['complete'])}")
    if len(run.times):
        name, sec = pick_time_unit(float(run.times[-1]))
        print(f"time      {run.times[0] / sec:.6g} .. {run.times[-1] / sec:.6g} {name}"
              + (f" ({run.times[-1]:.6g} s)" if name != "s" else ""))
        for i, n in enumerate(a["gauge_names"]):
            print(f"gauge     {n or i}: final settlement {1e3 * run.settlements[-1, i]:.4g} mm")
        _print_footings_and_pressure(run)
    print(f"fields    {', '.join(run.fields) or 'none'}")
    return 0


def _print_footings_and_pressure(run):
    """`jmpm info`'s lines of each footing's force and settlement at the last frame and of the peak
    excess pore pressure over the sensors and frames."""
    scene = run.scene
    for i, ft in enumerate(scene.footings):
        print(f"footing   {ft.name or i}: at t = {run.times[-1]:.6g} s force {run.footing_force[-1, i]:.4g} kN/m, "
              f"settlement {1e3 * run.footing_settlement[-1, i]:.4g} mm")
    p = run.pore_pressure
    if p.size:
        k, j = np.unravel_index(int(np.argmax(p)), p.shape)
        x, y = scene.sensor_positions[j]
        print(f"pressure  peak excess {float(p[k, j]):.4g} kPa at sensor {j} ({x:g}, {y:g}) m, "
              f"t = {run.times[k]:.6g} s")


def _frame_index(run, args) -> int:
    """--frame or --time (nearest saved frame) or the default: the frame with the largest excess pore pressure
    (the last frame of a run without any: a dry one)."""
    t = run.times
    if args.frame is not None and args.time is not None:
        raise ConfigError("give --frame or --time, not both")
    if args.frame is not None:
        if not -len(t) <= args.frame < len(t):
            raise ConfigError(f"--frame {args.frame} is not in the file's {len(t)} frames (0..{len(t) - 1})")
        return args.frame % len(t)
    if args.time is not None:
        if not t[0] - 1e-9 <= args.time <= t[-1] + 1e-9:
            raise ConfigError(f"--time {args.time} s is outside the saved {t[0]:g}..{t[-1]:g} s")
        return int(np.argmin(np.abs(t - args.time)))
    p = np.abs(run.fields["p"]).max(axis=1) if run.fields else np.zeros(len(t))
    return int(np.argmax(p)) if np.any(p > 0) else len(t) - 1


def cmd_plot(args):
    from jmpm.fem.references import matching_reference  # the optional `fem` extra (scikit-fem)

    run = io.load(args.file)
    if not len(run.times):
        raise ConfigError(f"{args.file} holds no frames yet")
    scene = run.scene
    tu = args.time_unit
    theory = None
    if scene.name in ("seed_column", "terzaghi"):
        theory = Terzaghi.for_scene(scene, run.params)
    ref = matching_reference(scene) if run.attrs["params"] == io.params_dict(Params(), scene) else None
    i = _frame_index(run, args) if run.fields else None
    io.prepare_folder(args.out, "write plots to")
    base = os.path.join(args.out, os.path.splitext(os.path.basename(args.file))[0])
    paths = [plot_settlement(run, base + "_settlement.png", theory=theory, reference=ref, time_unit=tu)]
    if scene.footings:
        paths.append(plot_footing(run, base + "_footing.png", time_unit=tu))
    if scene.sensors:
        paths.append(plot_pressures(run, base + "_pressure.png", theory=theory, reference=ref, time_unit=tu))
        xs = scene.sensor_positions[:, 0]
        if len(xs) > 1 and np.ptp(xs) < 1e-9:  # sensors on one vertical: isochrones make sense
            paths.append(plot_isochrones(run, base + "_isochrones.png", theory=theory, time_unit=tu))
    if i is not None:
        F = run.fields
        paths.append(plot_deformed(scene, F["x"][i], F["u"][i], F["p"][i], run.times[i], base + "_deformed.png",
                                   magnification=args.magnification, time_unit=tu))
        if "eq_plastic_strain" in F:
            paths.append(plot_plastic_strain(scene, F["x"][i], F["eq_plastic_strain"][i], run.times[i],
                                             base + "_plastic_strain.png", time_unit=tu))
    for p in paths:
        print(p)
    return 0


def cmd_export(args):

    if args.vtk is None and args.csv is None:
        raise ConfigError("export needs --vtk FOLDER (ParaView) or --csv FILE (the histories), or both")
    if args.csv is not None:  # the histories of `jmpm.io.tables.to_dataframe`, written atomically
        run = io.load(args.file)
        io.prepare_output(args.csv, overwrite=True, what="CSV file")
        try:
            with io.atomic_path(args.csv) as tmp:
                tables.write_csv(run, tmp)
        except ImportError as e:  # pandas missing: one error line naming the extra
            raise ConfigError(str(e)) from None
        print(args.csv)
    for p in io.export_vtk(args.file, args.vtk) if args.vtk is not None else ():
        print(p)
    return 0


def _plain(v) -> str:
    """A number (NumPy's too) or a tuple of them as a person writes it: 16482, 0.5, 30 x 20."""
    if isinstance(v, (tuple, list)):
        return " x ".join(_plain(x) for x in v)
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.6g}"
    return str(v)


def cmd_fem(args):
    from jmpm import fem  # the optional `fem` extra (scikit-fem)

    args.dt = None
    scene = _scene(args)
    fem.check_scene(scene)  # a scene no FEM models is refused before the output is touched
    io.prepare_output(args.out, overwrite=args.force, what="FEM result file")
    r = fem.reference(None, scene, refine=args.refine, dt=args.fem_dt)
    io.save(r, args.out)
    info = ", ".join(f"{k} {_plain(v)}" for k, v in r.info.items())
    print(f"FEM {scene.name}: {info} in {r.wall_time:.1f} s -> {args.out}")
    return 0


def cmd_compare(args):

    # a built-in scene goes by name (compare reads its stored reference); --dt goes to compare.run, not the scene
    scene = args.scene if args.scene in BUILTIN else _scene(SimpleNamespace(scene=args.scene))
    compare.report(*compare.run(scene, args.out, args.dt, args.fresh_fem, refine=args.refine, fem_dt=args.fem_dt))
    return 0


def _scene_args(p, mpm=True):
    """The scene argument and the options that change the scene (`_scene`); `mpm=False` leaves out those
    only the MPM reads."""
    p.add_argument("scene", help=f"built-in scene ({', '.join(BUILTIN)}) or a .toml scene file")
    p.add_argument("--cell-size", type=float, help="cell size [m] (a scene file's grid keeps its extent: "
                   "the cell size must divide it)")
    if mpm:
        p.add_argument("--points-per-cell", type=int, help="n for n x n material points per cell")
    p.add_argument("--t-end", type=float, help="end time [s]")
    p.add_argument("--output-interval", type=float, help="time between frames [s]")
    if mpm:
        p.add_argument("--integrator", choices=("explicit", "implicit"),
                       help="explicit (the paper's scheme) or implicit (quasi-static, steps chosen for accuracy)")


def build_parser() -> argparse.ArgumentParser:
    """The parser of the `jmpm` command and its subcommands (the docs' CLI reference is rendered from it)."""
    ap = _Parser(prog="jmpm", description="Two-phase MPM-FDM for saturated soil (units: m, s, kPa)")
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)

    p = sub.add_parser("run", help="run a scene and write an HDF5 run file")
    _scene_args(p)
    p.add_argument("--dt", type=_dt, default=None, help="time step [s] or 'auto' (default: the scene's, "
                   "'auto' for built-in scenes)")
    p.add_argument("--out", required=True, help="HDF5 run file (refused if it exists, unless --force or --resume)")
    p.add_argument("--force", action="store_true", help="overwrite an existing run file")
    p.add_argument("--E", type=float, help="Young's modulus [kPa] (default: the scene's)")
    p.add_argument("--nu", type=float, help="Poisson's ratio (default: the scene's)")
    p.add_argument("--k", type=float, help="permeability [m/s] (default: the scene's)")
    p.add_argument("--fields", action="store_true", help="store particle fields every frame")
    p.add_argument("--chunk", type=positive("--chunk", int), default=20, help="frames per chunk (progress and checkpoint interval)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    p.add_argument("--float32", action="store_true", help="single precision (default float64; the file records it)")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when not a terminal")
    p.add_argument("--max-steps", type=int, default=MAX_STEPS,
                   help="refuse a run of more steps than this before it starts (0: no bound)")
    p.set_defaults(func=cmd_run)

    run_file = "HDF5 run file written by jmpm run"
    p = sub.add_parser("info", help="summarise a run file")
    p.add_argument("file", help=run_file)
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("plot", help="PNGs of a run file: settlement and load, pore pressure per sensor, deformed body")
    p.add_argument("file", help=run_file)
    p.add_argument("--out", default=".", help="folder for the PNGs")
    p.add_argument("--magnification", type=positive("--magnification"), default=None,
                   help="displacement scale of the deformed plot (default: 50, or true scale where a point "
                        "moved more than 2%% of the body's size)")
    p.add_argument("--frame", type=int, default=None,
                   help="frame index of the deformed plot (0 = t 0; negative counts from the end)")
    p.add_argument("--time-unit", choices=("auto",) + tuple(TIME_UNITS), default="auto",
                   help="unit of the time axes (default: chosen from the run's length)")
    p.add_argument("--time", type=float, default=None,
                   help="time [s] of the deformed plot (nearest saved frame); default: the frame with the largest "
                        "excess pore pressure")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("export", help="ParaView time series (.pvd/.vtu) of a run file made with --fields, or its "
                       "histories as CSV")
    p.add_argument("file", help=run_file + " (--vtk needs one run with --fields)")
    p.add_argument("--vtk", help="output folder of the ParaView files")
    p.add_argument("--csv", help="CSV file of the histories (time [s], settlements, sensor pressures, footings; "
                   "units in the header; needs the tables extra: pip install 'jmpm[tables]')")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("fem", help="run the FEM reference for a scene: linear elastic Biot (one saturated "
                       "rectangular body, surface loads) or elasto-plastic (a rigid footing on one dry rectangular "
                       "body of elastic or Mohr-Coulomb soil); anything else is refused")
    _scene_args(p, mpm=False)
    p.add_argument("--out", required=True, help="HDF5 file of the FEM histories")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.add_argument("--refine", type=positive("--refine", int), default=2, help="elements per grid cell along each "
                   "axis (Biot); the graded mesh's refinement, 4 x refine elements under the footing (footing)")
    p.add_argument("--fem-dt", type=positive("--fem-dt"), default=None, help="largest FEM time step [s]")
    p.set_defaults(func=cmd_fem)

    p = sub.add_parser("compare", help="MPM against the FEM reference (and Terzaghi), with a plot")
    compare.add_arguments(p)
    p.set_defaults(func=cmd_compare)

    return ap


def main(argv=None):
    xla.tune()  # XLA's CPU options for the step, before the first computation (`jmpm.xla`)
    args = build_parser().parse_args(argv)
    try:
        return args.func(args) or 0
    except (ConfigError, SimulationError) as e:
        print(f"jmpm: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("jmpm: interrupted; completed frames are in the file (complete = False); resume with --resume",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
