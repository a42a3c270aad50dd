"""HDF5 files of runs (h5py): time series, field frames, the scene and parameters, units, version.

A run file is data only: the scene is stored as its TOML text (`jmpm.dump_scene`) and read back
through `jmpm.load_scene`'s validation, parameters as JSON numbers; nothing in a file is ever
run as code (only numbers, text and arrays are read), and a damaged or crafted file is refused with one
`ConfigError` line.

Layout of a run file:

* datasets ``times`` (n,) [s] (the first frame at t = 0), ``settlements`` (n, n_gauges)
  [m, down positive], ``pore_pressure`` (n, n_sensors) [kPa], ``sensors`` (n_sensors, 2) [m],
  ``footing_force`` (n, n_footings) [kN/m, compression positive] and ``footing_settlement``
  (n, n_footings) [m, down positive], and with field output a group ``fields`` (``x``, ``u`` [m],
  ``velocity`` [m/s], ``p`` [kPa], ``sigma`` [kPa, xx yy xy zz], ``vol`` [m2], ``F``, ``p_cell`` [kPa], and the state
  variables the law declares saved, e.g. ``plastic_strain``, ``eq_plastic_strain``, ``pc``), one row
  per frame, and a group ``boundary`` with a group per boundary contribution (`jmpm.Result.boundary`:
  ``boundary/NAME/KEY``, one row per frame; the rigid footings' under ``footings``);
* attributes: ``scene_toml`` (the scene), ``scene_name``, ``params`` (JSON, physical units),
  ``precision`` ("float64" or "float32"), ``units``, ``jmpm_version``, ``frames_done``,
  ``n_frames``, and ``complete`` (True only once the run has finished: a run that was killed
  leaves every frame it completed and ``complete = False``);
* on every dataset the attributes ``units`` ("1" for a pure number) and ``description`` (what it
  holds, its sign convention: `dataset_attrs`); files without them are read all the same.

Frames are appended as they are computed (`RunWriter`), so an interrupted run loses nothing it had
finished.  A checkpoint (the solver state after the last written frame) is kept in the group
``checkpoint``, one dataset per leaf named by its path in the state pytree, for `jmpm run --resume`
(a boundary contribution's state among them: ``boundary/NAME/...``).  The scene text holds what a
scene file can say: its rigid bodies (``[[rigid_bodies]]``), but not the other contributions of
`Scene.boundary`, which are Python objects (their reports and state are in the file; resuming such a
run from Python passes the scene again,
`read_checkpoint` and `jmpm.run.simulate.simulate_chunks`).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
import warnings
from collections.abc import Mapping

import h5py
import jax
import jax.numpy as jnp
import meshio
import numpy as np

from jmpm import __version__
from jmpm.discretisation import Params, grid_spec, material_points, parse_flat_name, point_materials
from jmpm.io.tables import (
    FIELDS,
    FOOTING_FORCE,
    FOOTING_FORCE_PER_RADIAN,
    FOOTING_SETTLEMENT,
    PORE_PRESSURE,
    SETTLEMENT,
    VOLUME_PER_RADIAN,
    to_dataframe,
    to_xarray,
)
from jmpm.laws.registry import LAWS, parameters_of, saved_state
from jmpm.laws.registry import Soil as _Soil
from jmpm.problem.scene import ConfigError
from jmpm.problem.scenefile import dump_scene, scene_from_text
from jmpm.problem.units import pick_time_unit
from jmpm.run.engine import first_gauge

FOOTING_DATASETS = ("footing_force", "footing_settlement")  # (n, n_footings): kN/m, m
# the kinematic fields of every run, (shape per particle or cell, unit); the registered laws' saved
# state variables come beside them (`field_widths`)
KINEMATIC_FIELDS = {"x": ((2,), "m"), "u": ((2,), "m"), "velocity": ((2,), "m/s"), "p": ((), "kPa"), "sigma": ((4,), "kPa"),
                    "vol": ((), "m2"), "F": ((2, 2), "-"), "p_cell": ((), "kPa")}
SOIL_NAMES = tuple(n for n, _ in parameters_of(_Soil))  # the values every material has (a run file's params)


def field_widths() -> dict:
    """{field name: shape per particle} of every field a run file may hold: the kinematic ones and
    the saved state variables of the registered laws (`jmpm.laws.registry.saved_state`)."""
    return {**{k: w for k, (w, _) in KINEMATIC_FIELDS.items()}, **{k: v.shape for k, v in saved_state().items()}}


def units(axisymmetric: bool = False) -> str:
    """The ``units`` attribute of a run file: the datasets' units and those of every field (an
    axisymmetric run's volumes and forces per radian)."""
    state = "; ".join(f"{k} {v.unit}" for k, v in saved_state().items())
    vol, force = ("m3/rad per radian", "kN/rad") if axisymmetric else ("m2 per unit thickness", "kN/m")
    return ("times s; settlements m (positive downward); pore_pressure kPa (compression positive); sensors m; "
            f"fields: x, u m; velocity m/s; p, p_cell kPa; sigma kPa (xx, yy, xy, zz; tension positive); vol {vol}; "
            f"F deformation gradient dx/dX; {state}; footing_force {force} (compression positive); footing_settlement m "
            "(positive downward)")


# (units, description) of the top-level datasets
DATASETS = {
    "times": ("s", "output time of each frame; the first frame is the initial state at t = 0"),
    "settlements": (SETTLEMENT[0], SETTLEMENT[2] + "; one column per gauge, in the order of the attribute gauge_names"),
    "pore_pressure": (PORE_PRESSURE[0], PORE_PRESSURE[2] + "; one column per sensor, in the order of the scene's sensors"),
    "sensors": ("m", "initial position (x, y) of each pore-pressure sensor, in the order of the scene's sensors"),
    "footing_force": (FOOTING_FORCE[0], FOOTING_FORCE[2] + "; one column per footing"),
    "footing_settlement": (FOOTING_SETTLEMENT[0], FOOTING_SETTLEMENT[2] + "; one column per footing"),
}
# the FEM's nodal fields (`jmpm.fem.FEMResult.fields`: no "x", the mesh's own nodes)
FEM_FIELDS = {"u": ("m", "displacement of each Q2 node of the FEM mesh"),
              "p": ("kPa", "excess pore pressure at each vertex of the FEM mesh, compression positive")}
# the checkpoint's leaves of `jmpm.integrators.explicit.State` and of the rigid footings' state (a
# law's state variables are described by their declaration, the implicit Newton solver's are "unknown")
CHECKPOINT = {
    "u_p": ("m", "displacement of each material point from its initial position"),
    "v_p": ("m/s", "velocity of each material point"),
    "sigma_p": ("kPa", "effective stress (xx, yy, xy, zz) of each material point, tension positive"),
    "p_p": ("kPa", "excess pore pressure of each material point, compression positive"),
    "vol_p": ("m2", "volume of each material point per metre out of plane"),
    "F_p": ("1", "deformation gradient dx/dX of each material point"),
    "a_I": ("m/s2", "nodal acceleration of the last step"),
    "p_E": ("kPa", "excess pore pressure of each grid cell, compression positive"),
    "dp_E": ("kPa", "the last step's change of each grid cell's excess pore pressure"),
    "zeta_E": ("m2", "the last step's change of each grid cell's fluid content"),
    "u_t": ("m", "displacement of each surface tracer (loads, gauges, sensors)"),
    "step": ("1", "steps taken"),
    "status": ("1", "failure bits (jmpm.Status; 0: fine)"),
    "max_residual": ("1", "largest relative CG residual so far"),
    "cg_iterations": ("1", "CG iterations summed over all steps"),
    "max_cg_iterations": ("1", "most CG iterations in one step"),
    "law/_law": ("1", "index of each material point's law among the scene's laws (jmpm.laws.base.MixedLaw)"),
    "boundary/footings/u": ("m", "settlement of each rigid footing, positive downward"),
    "boundary/footings/v": ("m/s", "settlement rate of each rigid footing, positive downward"),
    "boundary/footings/reaction": ("kN/m", "force of each rigid footing on the soil in the last step, compression "
                                           "positive"),
    "boundary/footings/impulse": ("kN s/m", "time integral of each rigid footing's force since the last frame"),
}
_CHECKPOINT = "solver state after the last written frame (jmpm run --resume): "


def _unit(u: str) -> str:
    return "1" if u in ("-", "") else u  # a pure number, as CF writes it


def _law_variable(name):
    """The `StateVariable` called `name` of a registered law (saved or not), or None."""
    for e in LAWS.values():
        for v in getattr(e.law, "state_variables", ()):
            if v.name == name:
                return v
    return None


def _field_attrs(key: str, nodal: bool) -> tuple[str, str]:
    if nodal and key in FEM_FIELDS:
        units, text = FEM_FIELDS[key]
    elif key in FIELDS:
        units, text = FIELDS[key][1], FIELDS[key][3]
    else:
        v = _law_variable(key)
        units, text = ("unknown", f"field {key!r}") if v is None else (_unit(v.unit), v.description or key)
    return units, text + "; one row per frame"


def dataset_attrs(name: str, nodal: bool = False, axisymmetric: bool = False,
                  reports: dict | None = None) -> tuple[str, str]:
    """(units, description) of the dataset at path `name` of a run file (``times``,
    ``fields/sigma``, ``boundary/footings/force``, ``checkpoint/law/pc``, ...): the physical unit
    ("1" for a pure number, "unknown" for a boundary contribution's own reports) and what it
    holds with its sign convention.  `nodal`: the fields are an FEM run's nodal ones;
    `axisymmetric`: an axisymmetric run's (forces and volumes per radian); `reports`: {contribution
    name: {key: (units, description)}} of the scene's boundary contributions (`Boundary.report_attrs`)."""
    parts = name.split("/")
    if axisymmetric and name in ("footing_force", "boundary/footings/force"):
        return FOOTING_FORCE_PER_RADIAN[0], FOOTING_FORCE_PER_RADIAN[2] + "; one column per footing"
    if axisymmetric and name in ("fields/vol", "checkpoint/vol_p"):
        return VOLUME_PER_RADIAN
    if name in DATASETS:
        return DATASETS[name]
    if parts[0] == "fields" and len(parts) == 2:
        return _field_attrs(parts[1], nodal)
    if parts[0] == "boundary" and len(parts) == 3:
        if parts[1] == "footings" and parts[2] in ("force", "settlement"):
            units, _, text = FOOTING_FORCE if parts[2] == "force" else FOOTING_SETTLEMENT
            return units, text + "; one row per frame, one column per footing"
        known = (reports or {}).get(parts[1], {})
        if parts[2] in known:
            units, text = known[parts[2]]
            return units, text + "; one row per frame"
        return "unknown", f"report {parts[2]!r} of the boundary contribution {parts[1]!r} (jmpm.Boundary.report), one row per frame"
    if parts[0] == "checkpoint":
        leaf = "/".join(parts[1:])
        if leaf in CHECKPOINT:
            units, text = CHECKPOINT[leaf]
            return units, _CHECKPOINT + text
        v = _law_variable(parts[-1]) if parts[1] == "law" else None
        if v is not None:
            return _unit(v.unit), _CHECKPOINT + f"{v.description or v.name} (state of the constitutive law)"
        return "unknown", _CHECKPOINT + f"leaf {leaf!r} of the state pytree"
    return "unknown", f"dataset {name!r}"


def describe_datasets(f, nodal: bool = False, axisymmetric: bool = False, reports: dict | None = None) -> None:
    """Give every dataset of the open run file `f` that has none the attributes ``units`` and
    ``description`` (`dataset_attrs`)."""

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and "units" not in obj.attrs:
            obj.attrs["units"], obj.attrs["description"] = dataset_attrs(name, nodal, axisymmetric, reports)

    f.visititems(visit)


def _is_param_name(key) -> bool:
    try:
        parse_flat_name(key)
    except ConfigError:
        return False
    return True


def params_dict(params, scene) -> dict:
    """Every parameter of every material as a float (the scene's where None), by flat name
    (`jmpm.Params.flat`: "E", "E[1]", ...)."""
    return {n: float(v) for n, v in params.flat(scene).items()}


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary name beside `path`; rename it to `path` only if the block succeeds, so a
    failure never leaves a half-written file under the final name.  The file has the user's usual
    mode (0o666 less the umask)."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".partial", dir=folder)
    os.close(fd)
    # mkstemp makes the file 0600: the final file gets the mode any new file of the user gets
    umask = os.umask(0)  # (the umask is read by setting it: it is put straight back)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def prepare_output(path, *, overwrite: bool = False, what: str = "output file") -> None:
    """Refuse an output path that cannot be written (a folder on the way is a file, no permission)
    or that exists (unless `overwrite`); create missing folders.

    Raises:
        ConfigError: naming the path and what to do.
    """
    path = os.path.abspath(path)
    if os.path.isdir(path):
        raise ConfigError(f"cannot write {what} {path}: it is a folder")
    if os.path.exists(path) and not overwrite:
        raise ConfigError(f"{what} {path} exists: pass --force to overwrite it (or --resume to continue a run)")
    folder = os.path.dirname(path)
    try:
        os.makedirs(folder, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise ConfigError(f"cannot write {what} {path}: a part of {folder} is a file, not a folder") from None
    except OSError as e:
        raise ConfigError(f"cannot write {what} {path}: {e.strerror or e}") from None
    if not os.access(folder, os.W_OK):
        raise ConfigError(f"cannot write {what} {path}: no permission to write in {folder}")


def prepare_folder(folder, what: str = "write to") -> None:
    """Create an output folder, or refuse with one line: it is a file, or it cannot be made."""
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise ConfigError(f"cannot {what} {folder}: it is a file, not a folder")
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"cannot {what} {folder}: {e.strerror or e}") from None


class RunWriter:
    """Append frames of a run to an HDF5 file as they come."""

    def __init__(self, path, scene, params, mode="w", precision="float64"):

        self.path = path
        self.axisymmetric = scene.axisymmetric
        self.reports = {c.name: c.report_attrs(scene.axisymmetric) for c in scene.boundary}
        try:
            self.f = h5py.File(path, mode)
        except OSError as e:
            raise ConfigError(f"cannot write run file {path}: {e}") from None
        f = self.f
        if mode == "w":
            n_g, n_s = len(scene.gauges), len(scene.sensors)
            f.create_dataset("times", shape=(0,), maxshape=(None,), dtype="f8")
            f.create_dataset("settlements", shape=(0, n_g), maxshape=(None, n_g), dtype="f8")
            f.create_dataset("pore_pressure", shape=(0, n_s), maxshape=(None, n_s), dtype="f8")
            n_f = len(scene.footings)
            for name in FOOTING_DATASETS:
                f.create_dataset(name, shape=(0, n_f), maxshape=(None, n_f), dtype="f8")
            f["sensors"] = scene.sensor_positions
            f.attrs["scene_toml"] = dump_scene(scene.replace(dt=scene.time_step))  # the dt that ran
            f.attrs["scene_name"] = scene.name
            f.attrs["params"] = json.dumps(params if isinstance(params, dict) else params_dict(params, scene))
            if isinstance(params, dict):  # a FEM reference's file: the parameters its model used, no others
                f.attrs["fem_reference"] = True
            f.attrs["precision"] = precision
            f.attrs["units"] = units(scene.axisymmetric)
            f.attrs["jmpm_version"] = __version__
            f.attrs["n_frames"] = scene.n_frames
            f.attrs["frames_done"] = 0
            f.attrs["complete"] = False
            f.attrs["gauge_names"] = json.dumps([g.name for g in scene.gauges])
        describe_datasets(f, axisymmetric=self.axisymmetric, reports=self.reports)
        f.flush()

    def append(self, chunk, checkpoint=True):
        f = self.f
        n0 = f["times"].shape[0]
        n = len(chunk["times"])
        for name in ("times", "settlements", "pore_pressure") + FOOTING_DATASETS:
            ds = f[name]
            ds.resize(n0 + n, axis=0)
            ds[n0:] = chunk[name] if name in chunk else np.zeros((n, ds.shape[1]))
        for k, v in chunk["fields"].items():
            if n0 and k not in f.get("fields", {}):  # a field the file's first frames lack (an older version's run)
                continue
            _append_rows(f.require_group("fields"), k, v, n0)
        for name, report in chunk.get("boundary", {}).items():
            g = f.require_group("boundary").require_group(name)
            for k, v in report.items():
                _append_rows(g, k, np.asarray(v), n0)
        if checkpoint:
            self._checkpoint(chunk["state"])
        describe_datasets(f, nodal=bool(chunk["fields"]) and "x" not in chunk["fields"], axisymmetric=self.axisymmetric,
                          reports=self.reports)
        f.attrs["frames_done"] = n0 + n
        f.flush()

    def _checkpoint(self, state):
        if "checkpoint" in self.f:
            del self.f["checkpoint"]
        g = self.f.create_group("checkpoint")
        for name, leaf in state_leaves(state):
            g[name] = np.asarray(leaf)

    def close(self, complete: bool):
        self.f.attrs["complete"] = bool(complete)
        self.f.close()


def _append_rows(group, name, v, n0):
    """Write the frames v (n, ...) at rows n0.. of the growing dataset `name` of `group` (made on first use)."""
    if name not in group:
        group.create_dataset(name, shape=(0,) + v.shape[1:], maxshape=(None,) + v.shape[1:], dtype="f8",
                             chunks=(1,) + v.shape[1:])
    group[name].resize(n0 + v.shape[0], axis=0)
    group[name][n0:] = v


def state_leaves(state) -> list:
    """(path name, leaf) of every leaf of a state pytree, by `tree_flatten_with_path` (nested
    fields get names like ``law/eps_p``)."""

    out = []
    for path, leaf in jax.tree_util.tree_flatten_with_path(state)[0]:
        parts = []
        for k in path:
            part = getattr(k, "name", None)
            part = getattr(k, "key", part) if part is None else part
            part = getattr(k, "idx", part) if part is None else part
            parts.append(str(part))
        out.append(("/".join(parts), leaf))
    return out


def read_checkpoint(path, like_state):
    """The solver state stored in a run file, shaped like `like_state` (a `State`).

    Raises:
        ConfigError: the checkpoint is missing, or a leaf is missing or of another shape.
    """

    def bad(what):
        return ConfigError(f"{path}: the checkpoint cannot be resumed ({what}); start the run again")

    leaves = []
    try:
        with h5py.File(path, "r") as f:
            if not isinstance(f.get("checkpoint"), h5py.Group):
                raise bad("no checkpoint group")
            g = f["checkpoint"]
            for name, leaf in state_leaves(like_state):
                ds = g.get(name)
                if not isinstance(ds, h5py.Dataset):
                    raise bad(f"no dataset {name!r}")
                if ds.shape != tuple(leaf.shape) or ds.dtype.kind not in "fiub":
                    raise bad(f"{name!r} has shape {ds.shape} and type {ds.dtype}, expected {tuple(leaf.shape)}")
                v = ds[()]
                if v.dtype.kind == "f" and not np.all(np.isfinite(v)):
                    raise bad(f"{name!r} holds NaN or infinite values")
                leaves.append(jnp.asarray(v, dtype=leaf.dtype))
    except OSError as e:
        raise bad(str(e)) from None
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(like_state), leaves)


def save(result, path, params=None):
    """Write a finished `jmpm.Result` (or `jmpm.fem.FEMResult`) to an HDF5 run file (atomically:
    the file appears only once it is complete)."""

    scene = result.scene
    with atomic_path(path) as tmp:
        # a FEM result lists the parameters it used (`FEMResult.parameters`), not every one of the material
        params = params or getattr(result, "parameters", None) or Params()
        w = RunWriter(tmp, scene, params, precision=getattr(result, "precision", "float64"))
        fields = {k: np.asarray(v) for k, v in getattr(result, "fields", {}).items()
                  if np.asarray(v).ndim >= 1 and np.asarray(v).shape[0] == len(np.asarray(result.times))}
        boundary = {name: {k: np.asarray(v) for k, v in report.items()}
                    for name, report in getattr(result, "boundary", {}).items()}
        w.append(dict(times=np.asarray(result.times), settlements=np.asarray(result.settlements),
                      pore_pressure=np.asarray(result.pore_pressure), fields=fields, boundary=boundary,
                      **{k: np.asarray(getattr(result, k)) for k in FOOTING_DATASETS if hasattr(result, k)}),
                 checkpoint=False)
        w.close(complete=True)
    return path


# -- reading, with every part checked -------------------------------------------------------------


class _Bad(Exception):
    pass


def _attr(attrs, name, kind):
    if name not in attrs:
        raise _Bad(f"attribute {name!r} is missing")
    v = attrs[name]
    if isinstance(v, bytes):
        v = v.decode("utf-8", "replace")
    if kind is str:
        if not isinstance(v, str):
            raise _Bad(f"attribute {name!r} is not text")
        return v
    if kind is bool:
        if not isinstance(v, (bool, np.bool_)):
            raise _Bad(f"attribute {name!r} is not true/false")
        return bool(v)
    if kind is int:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 0:
            raise _Bad(f"attribute {name!r} is not a count")
        return int(v)
    raise AssertionError(kind)


def _dataset(f, name, ndim):
    ds = f.get(name)
    if not isinstance(ds, h5py.Dataset):
        raise _Bad(f"dataset {name!r} is missing")
    if ds.dtype.kind not in "fiu" or ds.ndim != ndim:
        raise _Bad(f"dataset {name!r} is not a {ndim}-D numeric array")
    return np.asarray(ds[()], dtype=float)


def _boundary_group(f) -> dict:
    """{name: {key: array}} of the file's ``boundary`` group ({} in files without it): every
    member a group of numeric datasets of at least one dimension (the frames)."""
    if "boundary" not in f:
        return {}
    g = f["boundary"]
    if not isinstance(g, h5py.Group) or not all(isinstance(g[name], h5py.Group) for name in g):
        raise _Bad("'boundary' is not a group of groups")
    return {name: {k: _dataset(g[name], k, max(1, getattr(g[name].get(k), "ndim", 1))) for k in g[name]}
            for name in g}


def _open(path):
    """The run file at `path` opened for reading (ConfigError if it is missing or not HDF5)."""
    try:
        return h5py.File(path, "r")
    except FileNotFoundError:
        raise ConfigError(f"run file {path} does not exist") from None
    except Exception as e:  # h5py raises OSError and others for damaged or foreign files
        raise ConfigError(f"cannot read run file {path}: not an HDF5 file or damaged ({type(e).__name__})") from None


def _datasets(f) -> dict:
    """{name: array} of the run's time series: times (n_frames,) [s], settlements (n_frames, n_gauges)
    [m], pore_pressure (n_frames, n_sensors) [kPa], sensors (n_sensors, 2) [m] and the footings'
    (n_frames, n_footings) histories."""
    out = {"times": _dataset(f, "times", 1), "settlements": _dataset(f, "settlements", 2),
           "pore_pressure": _dataset(f, "pore_pressure", 2), "sensors": _dataset(f, "sensors", 2)}
    for name in FOOTING_DATASETS:  # files of earlier versions (no footings) lack them
        out[name] = _dataset(f, name, 2) if name in f else np.zeros((len(out["times"]), 0))
    return out


def _fields(f) -> dict:
    """{name: (n_frames, n_p, ...)} of the file's ``fields`` group ({} in files without it), each a
    field some registered law saves (`field_widths`)."""
    fields, widths = {}, field_widths()
    if "fields" in f:
        g = f["fields"]
        if not isinstance(g, h5py.Group):
            raise _Bad("'fields' is not a group")
        for k in g:
            if k not in widths:
                raise _Bad(f"unknown field {k!r} (no registered law saves it)")
            fields[k] = _dataset(g, k, 2 + len(widths[k]))
    return fields


def _decoded_attrs(attrs, text: str) -> dict:
    """The run's attributes decoded and checked: names, version, frame counts, precision, units, the
    stored scene's TOML `text`, the parameter values ("params") and the gauge names from their JSON."""
    dec = {"scene_name": _attr(attrs, "scene_name", str), "jmpm_version": _attr(attrs, "jmpm_version", str),
           "n_frames": _attr(attrs, "n_frames", int), "frames_done": _attr(attrs, "frames_done", int),
           "complete": _attr(attrs, "complete", bool), "scene_toml": text,
           "precision": _attr(attrs, "precision", str), "units": attrs.get("units", "")}
    try:
        params = json.loads(_attr(attrs, "params", str))
        names = json.loads(_attr(attrs, "gauge_names", str))
    except (json.JSONDecodeError, RecursionError):
        raise _Bad("attribute 'params' or 'gauge_names' is not JSON") from None
    complete = set(SOIL_NAMES) <= set(params) or bool(attrs.get("fem_reference", False)) if isinstance(params, dict) else False
    if not (isinstance(params, dict) and complete and all(_is_param_name(n) for n in params)
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    for v in params.values())):
        raise _Bad(f"attribute 'params' must give the numbers {', '.join(SOIL_NAMES)} and those of the "
                   "material's law (registered parameter names; 'E[1]' for the values of scene.materials[1])")
    if not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
        raise _Bad("attribute 'gauge_names' must be a list of names")
    if dec["precision"] not in ("float64", "float32"):
        raise _Bad("attribute 'precision' must be float64 or float32")
    dec["params"], dec["gauge_names"] = params, names
    return dec


def _read(f):
    """(scene TOML, datasets, fields, boundary reports, decoded attributes) of an open run file;
    `_Bad` where one is missing or malformed."""
    attrs = dict(f.attrs)
    if "scene_toml" not in attrs and "scene" in attrs:
        raise _Bad("it was written by jmpm 0.1, which stored the scene as Python code; that is not read "
                   "(it could run code): run the scene again")
    text = _attr(attrs, "scene_toml", str)
    out = _datasets(f)
    fields = _fields(f)
    boundary = _boundary_group(f)
    dec = _decoded_attrs(attrs, text)
    return text, out, fields, boundary, dec


def _check_against_scene(path, scene, out, fields, boundary, dec) -> None:
    """Every array's shape and every count matches the stored `scene` and the frames stored
    (ConfigError naming the first that does not)."""
    widths = field_widths()
    def need(cond, what):
        if not cond:
            raise ConfigError(f"{path} is not a readable jmpm run file: {what}")

    n = len(out["times"])
    need(out["settlements"].shape == (n, len(scene.gauges)), "settlements do not match the scene's gauges")
    need(out["pore_pressure"].shape == (n, len(scene.sensors)), "pore_pressure does not match the scene's sensors")
    need(out["sensors"].shape == (len(scene.sensors), 2), "sensors do not match the scene")
    for name in FOOTING_DATASETS:
        need(out[name].shape == (n, len(scene.footings)), f"{name} does not match the scene's footings")
    need(len(dec["gauge_names"]) == len(scene.gauges), "gauge_names do not match the scene")
    need(dec["n_frames"] == scene.n_frames, "n_frames does not match the scene")
    need(dec["frames_done"] == n <= dec["n_frames"], f"frames_done = {dec['frames_done']} but {n} frames stored")
    need(np.all(np.isfinite(out["times"])) and np.all(np.diff(out["times"]) > 0), "times are not increasing")
    for k, v in fields.items():
        need(v.shape[0] == n and v.shape[2:] == tuple(widths[k]), f"field {k!r} has shape {v.shape}")
    for name, report in boundary.items():
        for k, v in report.items():
            need(v.shape[0] == n, f"boundary/{name}/{k} has {v.shape[0]} frames, not {n}")


class RunFile(Mapping):
    """A run file as `load` reads it: the outputs under the names of `jmpm.Result`'s attributes,
    the stored scene and parameters, and the file's attributes.

    Attributes (arrays as numpy, float64):
        times: (n_frames,) output times [s] (the first frame at t = 0).
        settlements: (n_frames, n_gauges) settlement of each gauge [m, positive downward].
        pore_pressure: (n_frames, n_sensors) excess pore pressure at the sensors [kPa, compression positive].
        sensors: (n_sensors, 2) the sensors' initial positions [m].
        footing_force: (n_frames, n_footings) [kN/m, compression positive]; footing_settlement:
            (n_frames, n_footings) [m, positive downward] (as `jmpm.Result.footing_force`).
        fields: {name: (n_frames, n_points, ...)} the field frames ({} without field output),
            named and in the units of `jmpm.Result.fields`.
        boundary: {name: {key: (n_frames, ...)}} the boundary contributions' reports (`jmpm.Result.boundary`).
        scene: the stored `jmpm.Scene`, validated as a scene file is.
        attrs: the file's attributes, decoded: scene_name, jmpm_version, n_frames, frames_done,
            complete, precision, units, scene_toml, params (flat names: {"E": ..., "k[1]": ...}),
            gauge_names.
        path: the file read.

    What a file does not hold (the solver's final state, the failure bits) has no attribute here:
    a stopped run's file has ``complete`` False and every frame it finished.

    It is also a read-only mapping with the keys "times", "settlements", "pore_pressure",
    "sensors", "footing_force", "footing_settlement", "fields", "boundary", "attrs" and "scene"
    (``run["settlements"]`` is ``run.settlements``), so code that read the dict `load` returned in
    earlier versions works unchanged.
    """

    KEYS = ("times", "settlements", "pore_pressure", "sensors", *FOOTING_DATASETS, "fields", "boundary", "attrs",
            "scene")

    def __init__(self, path, data: dict):
        self.path = str(path)
        self._data = {k: data[k] for k in self.KEYS}
        for k, v in self._data.items():
            setattr(self, k, v)

    def __getitem__(self, key):
        return self._data[key]

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        a = self.attrs
        return (f"RunFile({self.path!r}: scene {a['scene_name']!r}, {a['frames_done']} of {a['n_frames']} frames, "
                f"complete={a['complete']}, fields={sorted(self.fields)})")

    @property
    def params(self) -> Params:
        """The parameter values the run used, as `jmpm.Params` (`attrs["params"]`)."""
        return Params.from_flat(self.attrs["params"])

    @property
    def precision(self) -> str:
        """"float64" or "float32", the floating-point type the run computed in."""
        return self.attrs["precision"]

    @property
    def complete(self) -> bool:
        """True once the run finished; False for a run stopped before t_end (its frames are all there)."""
        return bool(self.attrs["complete"])

    @property
    def settlement(self) -> np.ndarray:
        """(n_frames,) settlement of the scene's first gauge [m, positive downward]."""
        return first_gauge(self.settlements, self.scene)

    def times_in(self, unit: str = "auto") -> np.ndarray:
        """The output times in `unit` ("s", "min", "h", "day", "year"; "auto": the unit
        `jmpm.problem.units.pick_time_unit` chooses for the scene's length), as `jmpm.Result.times_in`."""
        return np.asarray(self.times) / pick_time_unit(float(self.scene.t_end), unit)[1]

    def to_xarray(self, *, fields: bool = True):
        """The run as an `xarray.Dataset` (`jmpm.io.tables.to_xarray`): the Dataset of its `jmpm.Result`,
        with the file's attributes (complete, frames_done, n_frames, jmpm_version, params)."""
        return to_xarray(self, fields=fields)

    def to_dataframe(self):
        """The histories as a `pandas.DataFrame` indexed by time [s] (`jmpm.io.tables.to_dataframe`)."""
        return to_dataframe(self)


def load(path) -> RunFile:
    """Read and check a run file: a `RunFile`, whose attributes are named as `jmpm.Result`'s (times,
    settlements, pore_pressure, footing_force, footing_settlement, fields, boundary, scene,
    precision, settlement, `times_in`, `to_xarray`, `to_dataframe`) and which is also a mapping
    of them (``run["times"]``), with "sensors" and "attrs" (the file's attributes, parameters decoded).

    Raises:
        ConfigError: one line naming the file and what is wrong (not HDF5, not a jmpm run file,
            damaged, written by a jmpm that stored the scene as code, inconsistent shapes).
    """

    f = _open(path)
    try:
        with f:
            text, out, fields, boundary, dec = _read(f)
    except _Bad as e:
        raise ConfigError(f"{path} is not a readable jmpm run file: {e}") from None
    except ConfigError:
        raise
    except Exception as e:  # a damaged dataset (h5py/OSError/ValueError on read)
        raise ConfigError(f"{path} is damaged: {type(e).__name__}: {str(e)[:200]}") from None
    try:
        scene = scene_from_text(text, f"{path} (stored scene)")
    except ConfigError as e:
        raise ConfigError(f"{path} is not a readable jmpm run file: {e}") from None

    _check_against_scene(path, scene, out, fields, boundary, dec)
    return RunFile(path, dict(out, fields=fields, boundary=boundary, attrs=dec, scene=scene))


# -- ParaView output -----------------------------------------------------------------------------


def _pvd(path, entries):
    with open(path, "w") as f:
        f.write('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1"><Collection>\n')
        for t, name in entries:
            f.write(f'<DataSet timestep="{t:.12g}" file="{name}"/>\n')
        f.write("</Collection></VTKFile>\n")


def _write_vtu(path, mesh):

    with atomic_path(path) as tmp:
        meshio.vtu.write(tmp, mesh, binary=True, compression="zlib")


def total_stress(sigma, p) -> np.ndarray:
    """(..., 4) total stress (xx, yy, xy, zz) [kPa], tension positive: sigma' - p I of the effective
    stress `sigma` (..., 4) [kPa, tension positive] and the excess pore pressure `p` (...) [kPa,
    compression positive]: p is taken off the normal components xx, yy, zz, the shear xy is the
    effective one.  With gravity and a water table p is the excess over hydrostatic, and this is the
    total stress less the hydrostatic pore pressure."""
    out = np.array(sigma, dtype=float)
    out[..., [0, 1, 3]] -= np.asarray(p, dtype=float)[..., None]
    return out


def tensor9(s) -> np.ndarray:
    """(n, 9): the plane-strain tensors (n, 4) = (xx, yy, xy, zz) as 3x3 matrices, row by row
    (xx, xy, xz, yx, yy, yz, zx, zy, zz; xz = yz = 0), the layout ParaView reads as a tensor."""
    s = np.asarray(s, dtype=float)
    t = np.zeros((len(s), 9))
    t[:, 0], t[:, 1], t[:, 3], t[:, 4], t[:, 8] = s[:, 0], s[:, 2], s[:, 2], s[:, 1], s[:, 3]
    return t


def material_ids(scene, x0) -> np.ndarray | None:
    """(n_p,) int32: the index in `scene.materials` of each point's material (the discretisation's
    `jmpm.discretisation.point_materials`, reproduced from the scene), given the points' initial
    positions `x0` (n_p, 2) [m] from the run; None where those are not the scene's points (a file
    from a jmpm that placed its points otherwise, a frame of NaN)."""
    ref = material_points(scene)[0]
    spacing = scene.grid.cell_size / scene.points_per_cell
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != ref.shape or not np.all(np.abs(x0 - ref) <= 1e-3 * spacing):
        return None
    return point_materials(scene)


def _pad3(v):
    out = np.zeros((len(v), 3))
    out[:, :2] = v
    return out


def _particle_data(F, i, material) -> dict:
    """The point data of frame i of the fields F (`export_vtk`'s table)."""
    s, p = np.asarray(F["sigma"][i]), np.asarray(F["p"][i])
    data = {} if material is None else {"material_id": material}
    data.update({"displacement_m": _pad3(F["u"][i]), "excess_pore_pressure_kPa": p,
                 "effective_stress_kPa": tensor9(s), "total_stress_kPa": tensor9(total_stress(s, p)),
                 "volume_m2": np.asarray(F["vol"][i])})
    if "velocity" in F:  # run files written before the velocities were saved have none
        data["velocity_m_s"] = _pad3(F["velocity"][i])
    if "F" in F:  # the volumetric strain ln J, of a large deformation
        Fi = np.asarray(F["F"][i])
        data["log_volume_strain"] = np.log(np.abs(Fi[:, 0, 0] * Fi[:, 1, 1] - Fi[:, 0, 1] * Fi[:, 1, 0]))
    for k in F:  # the law's saved state: stored tensors as tensors, the unit in the name
        if k in KINEMATIC_FIELDS:
            continue
        v = _law_variable(k)
        unit = "" if v is None else _unit(v.unit)
        name = k if unit in ("1", "unknown") else f"{k}_{unit}"
        a = np.asarray(F[k][i])
        if a.ndim == 1:
            data[name] = a
        elif a.shape[1:] == (4,):
            data[name] = tensor9(a)
        else:
            data[name] = a.reshape(len(a), -1)
    return data


def export_vtk(path, folder) -> list:
    """Write a ParaView time series of a run file with meshio: particles (vertex cells, one binary
    zlib-compressed .vtu per frame) and grid cells, with the collections particles.pvd / cells.pvd
    (written last, each file renamed into place only when complete).

    Point data of the particles (the unit is the end of the name, none for a pure number; tensors
    are 9 components, the 3x3 matrix row by row, xz = yz = 0 in plane strain, which ParaView shows
    as XX, XY, ... ZZ):

    * ``material_id``: the index in the scene's ``materials`` of the point's body's material (left
      out, with a warning, where the stored points are not the scene's, `material_ids`);
    * ``displacement_m`` (3 components, z = 0) [m]; ``velocity_m_s`` (3 components, z = 0) [m/s]
      (the explicit scheme's point velocity, the implicit mode's displacement increment of the last
      step over its dt; absent from files written before velocities were saved);
    * ``excess_pore_pressure_kPa`` [kPa, compression positive; over hydrostatic with a water table];
    * ``effective_stress_kPa`` [kPa, tension positive];
    * ``total_stress_kPa`` [kPa, tension positive]: sigma' - p I (`total_stress`; with a water
      table, less the hydrostatic pore pressure);
    * ``volume_m2`` [m2 per metre out of plane]; ``log_volume_strain`` ln det F [-];
    * the law's saved state: ``plastic_strain`` (tensor) and ``eq_plastic_strain`` [-] of the
      elasto-plastic laws, ``pc_kPa`` of Cam-Clay.

    Cell data of the grid cells: ``excess_pore_pressure_kPa`` [kPa].  The names are identifiers, which ParaView's
    Calculator takes as they are.

    Returns the two .pvd paths.  The run must have been made with fields (`--fields`).

    Raises:
        ConfigError: unreadable run file, no material-point fields, or a folder that cannot be written.
    """

    run = load(path)
    if not run.fields:
        raise ConfigError(f"{path} has no field frames: run with --fields ([output] save_fields = true)")
    F = run.fields
    if not {"x", "u", "p", "sigma", "vol", "p_cell"} <= set(F):
        raise ConfigError(f"{path} has no material-point fields (an FEM run's nodal fields): nothing to export to VTK")
    scene = run.scene
    spec = grid_spec(scene)
    prepare_folder(folder, "export to")
    nodes = _pad3(spec.node_xy())
    quads = spec.cell_nodes()
    n_p = F["x"].shape[1]
    verts = np.arange(n_p)[:, None]
    material = material_ids(scene, F["x"][0] - F["u"][0]) if len(run.times) else None
    if material is None and len(run.times):
        warnings.warn(f"{path}: the stored points are not those of its scene; material_id is left out", stacklevel=2)
    p_list, c_list = [], []
    for i, t in enumerate(run.times):
        name = f"particles_{i:05d}.vtu"
        mesh = meshio.Mesh(_pad3(F["x"][i]), [("vertex", verts)], point_data=_particle_data(F, i, material))
        _write_vtu(os.path.join(folder, name), mesh)
        p_list.append((t, name))
        cname = f"cells_{i:05d}.vtu"
        _write_vtu(os.path.join(folder, cname),
                   meshio.Mesh(nodes, [("quad", quads)], cell_data={"excess_pore_pressure_kPa": [F["p_cell"][i]]}))
        c_list.append((t, cname))
    out = [os.path.join(folder, "particles.pvd"), os.path.join(folder, "cells.pvd")]
    for pvd, entries in zip(out, (p_list, c_list)):
        with atomic_path(pvd) as tmp:
            _pvd(tmp, entries)
    return out
