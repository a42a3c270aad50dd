"""The `jmpm` command line: run a scene with progress, inspect and plot run files, FEM references.

    jmpm run seed_column --dt auto --out run.h5          # progress bar, frames written as they come
    jmpm run seed_column --out run.h5 --resume           # continue an interrupted run
    jmpm info run.h5
    jmpm plot run.h5 --out figures/
    jmpm export run.h5 --vtk vtk/                        # ParaView: open vtk/particles.pvd, vtk/cells.pvd
    jmpm fem strip_footing --out ref.h5
    jmpm compare strip_footing --out figures/

SCENE is a built-in scene name (seed_column, terzaghi, strip_footing, bank_load, levee).  Errors
print what to change and exit with status 2; an interrupted or failed run leaves a readable file
with every completed frame and the attribute complete = False.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

BUILTIN = ("seed_column", "terzaghi", "strip_footing", "bank_load", "levee")


def _scene(args):
    from . import scenes
    from .scenefile import load_scene

    if args.scene.endswith(".toml") or os.path.sep in args.scene:
        scene = load_scene(args.scene)
        kw = {k: getattr(args, k) for k in ("t_end", "output_interval") if getattr(args, k, None) is not None}
        if getattr(args, "dt", None) is not None:
            kw["dt"] = "auto" if args.dt == "auto" else float(args.dt)
        if getattr(args, "cell_size", None) is not None or getattr(args, "points_per_cell", None) is not None:
            raise SystemExit("jmpm: --cell-size and --points-per-cell apply to built-in scenes; edit the TOML file")
        scene = scene.replace(**kw) if kw else scene
        return scene.replace(save_fields=True) if getattr(args, "fields", False) else scene
    if args.scene not in BUILTIN:
        raise SystemExit(f"jmpm: unknown scene {args.scene!r}; built-in scenes are {', '.join(BUILTIN)}, "
                         "or give a .toml scene file")
    kw = {}
    for name in ("cell_size", "points_per_cell", "t_end", "output_interval"):
        v = getattr(args, name, None)
        if v is not None:
            kw[name] = v
    if args.dt is not None:
        kw["dt"] = "auto" if args.dt == "auto" else float(args.dt)
    scene = getattr(scenes, args.scene)(**kw)
    if getattr(args, "fields", False):
        scene = scene.replace(save_fields=True)
    return scene


def scene_from_repr(text):
    """Rebuild a `Scene` from the repr stored in a run file (only scene classes are allowed)."""
    from . import scene as sc

    names = {n: getattr(sc, n) for n in sc.__all__}
    return eval(text, {"__builtins__": {}}, names)  # noqa: S307 - a namespace of scene classes only


class Progress:
    """A one-line progress bar with ETA on stderr (only when it is a terminal, or forced)."""

    def __init__(self, total, stream=sys.stderr, force=False):
        self.total, self.stream, self.t0 = total, stream, time.perf_counter()
        self.enabled = force or stream.isatty()

    def update(self, done, t_model):
        el = time.perf_counter() - self.t0
        eta = el / max(done, 1e-9) * (self.total - done) if done else float("nan")
        bar = "#" * int(30 * done / self.total)
        line = f"[{bar:<30}] {100 * done / self.total:5.1f}%  frame {done}/{self.total}  t = {t_model:.6g} s  " \
               f"elapsed {el:.0f} s  ETA {eta:.0f} s"
        if self.enabled:
            self.stream.write("\r" + line)
            self.stream.flush()
        return line

    def close(self):
        if self.enabled:
            self.stream.write("\n")


def cmd_run(args):
    import jax

    if not args.float32:
        jax.config.update("jax_enable_x64", True)
    from . import io
    from .model import Params, discretize
    from .simulate import simulate_chunks
    from .step import initial_state

    if args.dt is None and not args.scene.endswith(".toml"):
        args.dt = "auto"
    scene = _scene(args)
    params = Params(E=args.E, nu=args.nu, k=args.k)
    state, first = None, 0
    if args.resume:
        if not os.path.exists(args.out):
            raise SystemExit(f"jmpm: --resume: {args.out} does not exist")
        stored = io.load(args.out)["attrs"]
        if stored["complete"]:
            print(f"{args.out} is already complete ({stored['frames_done']} frames)")
            return 0
        scene = scene_from_repr(stored["scene"])
        params = Params(**{k: stored["params"][k] for k in ("E", "nu", "k", "rho", "porosity", "Kf", "rho_w")})
        first = int(stored["frames_done"])
        model = discretize(scene.replace(t_end=scene.output_interval))
        like = initial_state(params.resolve(scene.material, model.x0_p.dtype), model)
        if first:
            state = io.read_checkpoint(args.out, like)
        writer = io.RunWriter(args.out, scene, params, mode="a")
    else:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        try:
            writer = io.RunWriter(args.out, scene, params, mode="w")
        except OSError as e:
            raise SystemExit(f"jmpm: cannot write {args.out}: {e}") from None
    print(f"{scene.name}: {scene.n_steps} steps of {scene.dt:.6g} s, {scene.n_frames} frames -> {args.out}",
          file=sys.stderr)
    bar = Progress(scene.n_frames, force=args.progress)
    ok = False
    try:
        for chunk in simulate_chunks(params, scene, args.chunk, state=state, first_frame=first):
            writer.append(chunk)
            bar.update(chunk["frames_done"], chunk["times"][-1])
        ok = True
    finally:
        bar.close()
        writer.close(complete=ok)
    print(f"done: {args.out}", file=sys.stderr)
    return 0


def cmd_info(args):
    from . import io

    run = io.load(args.file)
    a = run["attrs"]
    print(f"file      {args.file}")
    print(f"scene     {a['scene_name']}  (jmpm {a['jmpm_version']})")
    print(f"params    {json.dumps(a['params'])}")
    print(f"frames    {a['frames_done']} of {a['n_frames']}  complete: {bool(a['complete'])}")
    if len(run["times"]):
        print(f"time      {run['times'][0]:.6g} .. {run['times'][-1]:.6g} s")
        for i, n in enumerate(a["gauge_names"]):
            print(f"gauge     {n or i}: final settlement {1e3 * run['settlements'][-1, i]:.4g} mm")
    print(f"fields    {', '.join(run['fields']) or 'none'}")
    return 0


def cmd_plot(args):
    from types import SimpleNamespace

    from . import io
    from .analytic import Terzaghi
    from .plotting import plot_deformed, plot_isochrones, plot_settlement

    run = io.load(args.file)
    if not len(run["times"]):
        raise SystemExit(f"jmpm: {args.file} holds no frames yet")
    scene = scene_from_repr(run["attrs"]["scene"])
    res = SimpleNamespace(times=run["times"], settlements=run["settlements"], pore_pressure=run["pore_pressure"],
                          scene=scene)
    os.makedirs(args.out, exist_ok=True)
    theory = None
    if scene.name in ("seed_column", "terzaghi"):
        from .model import Params

        theory = Terzaghi.for_scene(scene, Params(**run["attrs"]["params"]))
    refs = []
    data = os.path.join(os.path.dirname(__file__), "..", "..", "tests", "data", f"{scene.name}.h5")
    if os.path.exists(data):
        from .fem.references import load_reference, physics_key

        ref = load_reference(data)
        same = scene.output_interval == float(ref["times"][1] - ref["times"][0])
        if same and ref["attrs"].get("physics") == physics_key(scene.replace(t_end=float(ref["times"][-1]))):
            for i, g in enumerate(scene.gauges):
                refs.append((f"FEM {g.name or i}", ref["times"], ref["settlements"][:, i]))
    base = os.path.join(args.out, os.path.splitext(os.path.basename(args.file))[0])
    paths = [plot_settlement(res, base + "_settlement.png", theory=theory, references=refs)]
    if scene.sensors:
        t = run["times"]
        picks = [t[int(i)] for i in np.linspace(0, len(t) - 1, 5)]
        paths.append(plot_isochrones(res, base + "_isochrones.png", picks, theory=theory))
    F = run["fields"]
    if F:
        i = len(run["times"]) - 1 if args.frame is None else args.frame
        paths.append(plot_deformed(F["x"][i], F["u"][i], F["p"][i], base + "_deformed.png", args.magnification,
                                   title=f"{scene.name}, t = {run['times'][i]:.6g} s (displacement x "
                                         f"{args.magnification:g})"))
    for p in paths:
        print(p)
    return 0


def cmd_export(args):
    from . import io

    for p in io.export_vtk(args.file, args.vtk):
        print(p)
    return 0


def cmd_fem(args):
    import jax

    jax.config.update("jax_enable_x64", True)
    from . import io
    from .fem import simulate as fem_simulate

    args.dt = None
    scene = _scene(args)
    r = fem_simulate(None, scene, refine=args.refine, dt=args.fem_dt)
    io.save(r, args.out)
    print(f"FEM {scene.name}: {r.info} in {r.wall_time:.1f} s -> {args.out}")
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(prog="jmpm", description="Two-phase MPM-FDM for saturated soil")
    sub = ap.add_subparsers(dest="cmd", required=True)

    def scene_args(p):
        p.add_argument("scene", help=f"built-in scene ({', '.join(BUILTIN)}) or a .toml scene file")
        p.add_argument("--cell-size", type=float, help="cell size [m]")
        p.add_argument("--points-per-cell", type=int, help="n for n x n material points per cell")
        p.add_argument("--t-end", type=float, help="end time [s]")
        p.add_argument("--output-interval", type=float, help="time between frames [s]")

    p = sub.add_parser("run", help="run a scene and write an HDF5 run file")
    scene_args(p)
    p.add_argument("--dt", default=None, help="time step [s] or 'auto' (default: auto for built-in scenes, "
                   "the file's value for a TOML scene)")
    p.add_argument("--out", required=True, help="HDF5 run file")
    p.add_argument("--E", type=float, help="Young's modulus [kPa] (default: the scene's)")
    p.add_argument("--nu", type=float, help="Poisson's ratio (default: the scene's)")
    p.add_argument("--k", type=float, help="permeability [m/s] (default: the scene's)")
    p.add_argument("--fields", action="store_true", help="store particle fields every frame")
    p.add_argument("--chunk", type=int, default=20, help="frames per chunk (progress and checkpoint interval)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    p.add_argument("--float32", action="store_true", help="single precision (default float64)")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when not a terminal")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("info", help="summarise a run file")
    p.add_argument("file")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("plot", help="settlement and isochrone PNGs of a run file")
    p.add_argument("file")
    p.add_argument("--out", default=".", help="folder for the PNGs")
    p.add_argument("--magnification", type=float, default=50.0, help="displacement scale of the deformed plot")
    p.add_argument("--frame", type=int, default=None, help="frame of the deformed plot (default: the last)")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("export", help="ParaView time series (.pvd/.vtu) of a run file made with --fields")
    p.add_argument("file")
    p.add_argument("--vtk", required=True, help="output folder")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("fem", help="run the FEM reference for a built-in scene")
    scene_args(p)
    p.add_argument("--out", required=True)
    p.add_argument("--refine", type=int, default=2, help="elements per grid cell along each axis")
    p.add_argument("--fem-dt", type=float, default=None, help="largest FEM time step [s]")
    p.set_defaults(func=cmd_fem)

    p = sub.add_parser("compare", help="MPM against the FEM reference (and Terzaghi), with a plot")
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=lambda a: __import__("jmpm.compare", fromlist=["main"]).main(a.rest))

    args = ap.parse_args(argv)
    from .scene import ConfigError
    from .simulate import SimulationError

    try:
        return args.func(args) or 0
    except (ConfigError, SimulationError) as e:
        print(f"jmpm: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("jmpm: interrupted; completed frames are in the file (complete = False); resume with --resume",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
