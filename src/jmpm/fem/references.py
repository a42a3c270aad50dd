"""Reference histories of the FEM for the built-in scenes, stored as small HDF5 files.

They ship inside the package (``jmpm/data``, package data), so `jmpm compare` and the FEM overlay
of `jmpm plot` work from a regular install.  Regenerate them all (minutes) with

    python -m jmpm.fem.references src/jmpm/data

Each file holds `times` [s] (the first frame at t = 0), `settlements` [m] (frames x gauges),
`pore_pressure` [kPa] (frames x sensors), `sensors` [m] and, as attributes, the scene (its TOML
text, `jmpm.dump_scene`), the physics key it was matched by, the material, the FEM
mesh and time step, the convergence check against a finer mesh and a finer time step (largest
relative settlement change and largest pressure change over the load, after the first tenth of the
loading), the FEM wall time and the package version.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from importlib import resources

import h5py
import numpy as np

from jmpm import __version__
from jmpm.fem.biot import simulate
from jmpm.problem import scenes
from jmpm.problem.scenefile import dump_scene

# scene factory, stored FEM resolution (refine, dt), finer check (refine, dt)
REFERENCES = {
    "seed_column": (scenes.seed_column, (4, 1.0), [(8, 1.0), (4, 0.5)]),
    "terzaghi": (scenes.terzaghi, (4, 1.0), [(8, 1.0), (4, 0.5)]),
    "strip_footing": (scenes.strip_footing, (2, 1.0), [(4, 1.0), (2, 0.5)]),
    "bank_load": (scenes.bank_load, (4, 1.0), [(8, 1.0), (4, 0.5)]),
}


PHYSICS_FIELDS = ("grid", "bodies", "material", "walls", "drainage", "loads", "gravity", "g", "gauges", "sensors",
                  "t_end", "output_interval")


def _canonical(v) -> str:
    """A text of `v` that does not depend on the order of a dataclass's fields (each object's fields
    by name), so that a key survives a reordering of a class's fields.  An empty ``name`` (a label
    left unset, e.g. a body no stage names) is left out: labels do not change the physics, and an
    unnamed object keeps the key it had before it could be named."""
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        fields = [f for f in sorted(dataclasses.fields(v), key=lambda f: f.name)
                  if not (f.name == "name" and getattr(v, f.name) == "")]
        inner = ", ".join(f"{f.name}={_canonical(getattr(v, f.name))}" for f in fields)
        return f"{type(v).__name__}({inner})"
    if isinstance(v, (tuple, list)):
        return "(" + ", ".join(_canonical(x) for x in v) + ("," if len(v) == 1 else "") + ")"
    return repr(v)


def physics_key(scene) -> str:
    """What the FEM answer depends on (solver settings such as dt or the CG preconditioner left out).
    The stored references are all saturated; a dry scene's key says so (and matches none)."""
    key = _canonical(tuple((f, getattr(scene, f)) for f in PHYSICS_FIELDS))
    return key if scene.water else key + " dry"


DATA = resources.files("jmpm") / "data"


def reference_path(name: str) -> str | None:
    """Path of the stored FEM reference of a built-in scene, or None if there is none."""
    p = DATA / f"{name}.h5"
    return str(p) if p.is_file() else None


def load_reference(path):
    """Read a stored reference: dict of arrays plus `attrs` (numbers and strings only)."""
    with h5py.File(path, "r") as f:
        out = {k: f[k][()] for k in f.keys()}
        out["attrs"] = dict(f.attrs)
    return out


def matching_reference(scene):
    """The stored FEM reference whose physics equals `scene`'s (same output interval too), or None."""
    path = reference_path(scene.name)
    if path is None:
        return None
    ref = load_reference(path)
    t = ref["times"]
    if len(t) < 2 or abs(scene.output_interval - float(t[1] - t[0])) > 1e-9 * scene.output_interval:
        return None
    if ref["attrs"].get("physics") != physics_key(scene.replace(t_end=float(t[-1]))):
        return None
    return ref


def _series(run, name):
    """A history of a result object or of a dict read by `load_reference`."""
    return np.asarray(run[name] if isinstance(run, dict) else getattr(run, name))


def column_differences(a, b, q_ref, t_from, scale="gauge"):
    """Per gauge: largest |a - b| relative settlement difference; per sensor: largest |a - b| / q_ref;
    over the frames with t >= t_from.  `a` and `b` are results or reference dicts (b is the reference).

    scale: "gauge" divides each gauge's difference by its own settlement, "max" by the largest
    settlement of any gauge at that time (for gauges that barely move, e.g. beside a load).
    """
    m = _series(b, "times") >= t_from
    sa, sb = _series(a, "settlements")[m], _series(b, "settlements")[m]
    ref = np.abs(sb) if scale == "gauge" else np.max(np.abs(sb), axis=1, keepdims=True)
    ds = np.max(np.abs(sa - sb) / ref, axis=0)
    dp = np.max(np.abs(_series(a, "pore_pressure")[m] - _series(b, "pore_pressure")[m]), axis=0) / q_ref
    return ds, dp


def compare(a, b, q_ref, t_from, scale="gauge"):
    """Largest settlement and pressure differences over all gauges and sensors (`column_differences`)."""
    ds, dp = column_differences(a, b, q_ref, t_from, scale)
    return float(ds.max()), float(dp.max())


def load_scale(scene) -> tuple[float, float]:
    """(largest load value [kPa], end of its loading [s]) of a scene."""
    tabs = [ld.q.table() for ld in scene.loads]
    q = max(max(abs(v) for v in t.values) for t in tabs)
    t_load = max(t.times[-1] for t in tabs)
    return q, t_load


def first_tenth(scene) -> float:
    """Start of the compared window: a tenth of the loading time (or of t_end for a step load)."""
    _, t_load = load_scale(scene)
    return 0.1 * (t_load if t_load > 0 else scene.t_end)


def generate(name, folder, check=True):
    make, (refine, dt), finer = REFERENCES[name]
    scene = make()
    t0 = time.perf_counter()
    ref = simulate(None, scene, refine=refine, dt=dt)
    wall = time.perf_counter() - t0
    q, _ = load_scale(scene)
    attrs = dict(
        scene_toml=dump_scene(scene),
        physics=physics_key(scene),
        material=repr(scene.material),
        fem_refine=refine,
        fem_element_size_m=scene.grid.cell_size / refine,
        fem_dt_max_s=dt,
        fem_scheme=ref.info["scheme"],
        fem_wall_time_s=wall,
        units="times s; settlements m (positive down); pore_pressure kPa (compression positive); sensors m",
    )
    if check:
        for r2, dt2 in finer:
            fine = simulate(None, scene, refine=r2, dt=dt2)
            ds, dp = compare(ref, fine, q, first_tenth(scene))
            attrs[f"check_refine{r2}_dt{dt2}_settlement_rel"] = ds
            attrs[f"check_refine{r2}_dt{dt2}_pressure_over_q"] = dp
    attrs["jmpm_version"] = __version__
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, f"{name}.h5")
    with h5py.File(path, "w") as f:
        f["times"] = ref.times
        f["settlements"] = ref.settlements
        f["pore_pressure"] = ref.pore_pressure
        f["sensors"] = scene.sensor_positions
        f["gauges"] = np.array([[g.x0, g.x1] for g in scene.gauges])
        for k, v in attrs.items():
            f.attrs[k] = v
    return path, attrs


def main(argv=None):
    ap = argparse.ArgumentParser(description="Regenerate the FEM reference histories")
    ap.add_argument("folder", nargs="?", default=str(DATA))
    ap.add_argument("--only", nargs="*", default=list(REFERENCES))
    ap.add_argument("--no-check", action="store_true", help="skip the finer-mesh / finer-dt check")
    a = ap.parse_args(argv)
    for name in a.only:
        path, attrs = generate(name, a.folder, check=not a.no_check)
        print(path, {k: (round(v, 6) if isinstance(v, float) else v) for k, v in attrs.items() if k.startswith(("check", "fem_wall"))})


if __name__ == "__main__":
    main()
