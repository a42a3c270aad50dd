"""Labelled and tabular forms of a run's outputs: an `xarray.Dataset` of everything (`to_xarray`)
and a `pandas.DataFrame` of the histories (`to_dataframe`), from a `jmpm.Result` or from the
`jmpm.io.hdf5.RunFile` `jmpm.io.load` reads from a run file (the same Dataset and DataFrame for a run
and its saved file).

xarray and pandas are the optional extra ``tables`` (``pip install 'jmpm[tables]'``); they are
imported only when one of these functions is called.

Dataset (`to_xarray`): the variables carry the names of `jmpm.Result`'s attributes
(``settlements``, ``pore_pressure``, ``footing_force``, ``footing_settlement``, the fields'
keys) on named dimensions:

* ``time`` (coordinate: the output times [s]); ``gauge`` (the gauges' names, with ``gauge_x0``,
  ``gauge_x1`` [m]); ``sensor`` (0, 1, ..., with ``sensor_x``, ``sensor_y`` [m], the initial
  positions); ``footing`` (the footings' names, with ``footing_x0``, ``footing_x1`` [m]);
* with fields: ``point`` (material points), ``cell`` (grid cells, with the centres ``cell_x``,
  ``cell_y`` [m]), ``component`` ("xx", "yy", "xy", "zz" of a stress or strain), ``direction``
  ("x", "y" of a position or displacement) and ``reference_direction`` (the second index of F);
* a batched result (`jmpm.simulate_batch`) puts ``member`` (0, 1, ...) in front of every variable
  but the common time; ``status`` holds a result's failure bits (per member).

A boundary contribution's other reports (`jmpm.Boundary.report`, not the footings') are the
variables ``boundary_NAME_KEY``; their units are the contribution's own ("unknown" here).  Every
variable and every coordinate of a quantity has the attributes ``units`` ("1" for a pure number),
``long_name`` and a ``description`` that states the sign convention; the coordinates of labels and
indices (names, components, members) have no ``units``.  A run file's Dataset has no ``status`` (a file has none), and the
attributes ``complete``, ``frames_done``, ``n_frames``, ``jmpm_version`` and ``params`` (JSON)
instead.

DataFrame (`to_dataframe`): one row per output time (index ``time [s]``), one column per history,
named ``QUANTITY LABEL [UNIT]`` so that the units survive a CSV file: ``settlement GAUGE [m]``,
``pore_pressure sN x=X y=Y [kPa]`` (sensor N at its initial position), ``footing_force FOOTING
[kN/m]``, ``footing_settlement FOOTING [m]``, and ``NAME.KEY`` (``NAME.KEY[j]``) for the other
contributions' reports of one value (of a row of values) per frame.  ``df.attrs`` holds
``units`` and ``description`` ({column: text}) and the scene's name.  A batched result is
refused: a table holds one run (``result.member(i).to_dataframe()``, or `to_xarray`'s member
dimension).
"""

from __future__ import annotations

import json
from collections.abc import Mapping

import numpy as np

from jmpm.discretisation import grid_spec
from jmpm.laws.registry import saved_state
from jmpm.problem.scene import ConfigError

COMPONENTS = ("xx", "yy", "xy", "zz")  # the order of stored stresses and strains
DIRECTIONS = ("x", "y")
_INSTALL = "pip install 'jmpm[tables]'"

# (units, long name, description) of what every run has
SETTLEMENT = ("m", "settlement", "mean settlement of the top surface over the gauge's x0..x1, positive downward")
PORE_PRESSURE = ("kPa", "excess pore pressure",
                 "excess pore pressure (over hydrostatic with a water table) at the sensor, a point that moves with "
                 "the soil from (sensor_x, sensor_y); compression positive")
FOOTING_FORCE = ("kN/m", "footing force",
                 "vertical force of the rigid footing on the soil per metre out of plane, compression positive, of the "
                 "modelled part (a half model gives half); the mean over the output interval before the frame (0 at t = 0)")
FOOTING_SETTLEMENT = ("m", "footing settlement", "settlement of the rigid footing, positive downward")
# an axisymmetric run's (x the radius): forces and volumes per radian of the circumference
FOOTING_FORCE_PER_RADIAN = ("kN/rad", "footing force",
                            "vertical force of the rigid circular footing on the soil per radian of its circumference "
                            "(the whole footing's force is 2 pi times it), compression positive; the mean over the "
                            "output interval before the frame (0 at t = 0)")
VOLUME_PER_RADIAN = ("m3/rad", "material point volume per radian of the circumference (its in-plane area x its radius)")


def footing_force_attrs(axisymmetric: bool = False) -> tuple[str, str, str]:
    """(units, long name, description) of a footing's force: per metre out of plane, or per radian in an
    axisymmetric run."""
    return FOOTING_FORCE_PER_RADIAN if axisymmetric else FOOTING_FORCE
# the kinematic fields: (dimensions after time, units, long name, description)
FIELDS = {
    "x": (("point", "direction"), "m", "position", "material point position (current configuration)"),
    "u": (("point", "direction"), "m", "displacement", "displacement of the material point from its initial position"),
    "velocity": (("point", "direction"), "m/s", "velocity",
                 "velocity of the material point (implicit mode: the last step's displacement increment over its dt)"),
    "p": (("point",), "kPa", "excess pore pressure", "excess pore pressure at the material point, compression positive"),
    "sigma": (("point", "component"), "kPa", "effective stress",
              "effective stress (xx, yy, xy, zz) at the material point, tension positive; the excess pore pressure p "
              "(compression positive) adds -p I to the total stress"),
    "vol": (("point",), "m2", "volume", "material point volume per metre out of plane"),
    "F": (("point", "direction", "reference_direction"), "1", "deformation gradient",
          "deformation gradient F[direction i, reference_direction j] = dx_i/dX_j"),
    "p_cell": (("cell",), "kPa", "cell excess pore pressure",
               "excess pore pressure of the grid cell, compression positive"),
}


def _xarray():
    try:
        import xarray  # the optional `tables` extra, loaded only when a Dataset is asked for
    except ImportError as e:
        raise ImportError(f"jmpm's Dataset output needs xarray and pandas: {_INSTALL}") from e
    return xarray


def _pandas():
    try:
        import pandas  # the optional `tables` extra, loaded only when a DataFrame is asked for
    except ImportError as e:
        raise ImportError(f"jmpm's DataFrame output needs pandas: {_INSTALL}") from e
    return pandas


def _unit(u: str) -> str:
    """A unit as the Dataset writes it ("-" of the laws' declarations is "1", as CF writes a pure number)."""
    return "1" if u in ("-", "") else u


def _labels(names, kind: str) -> list[str]:
    """Unique labels of named items: the name, or ``KIND{i}`` where it is empty; all ``KIND{i} NAME``
    when two share a name."""
    out = [n or f"{kind}{i}" for i, n in enumerate(names)]
    if len(set(out)) < len(out):
        out = [f"{kind}{i} {n}".rstrip() for i, n in enumerate(names)]
    return out


def _histories(source) -> dict:
    """What both forms are made of, from a `jmpm.Result` or a run file's `jmpm.io.load` (a
    `RunFile`, or any mapping with its keys): arrays as numpy, the scene, the gauges' and footings'
    names and extents, the sensors' positions."""
    if isinstance(source, Mapping):
        if not {"times", "settlements", "scene", "attrs"} <= set(source):
            raise ConfigError("to_xarray/to_dataframe take a jmpm.Result or what jmpm.io.load(path) returns; this "
                              f"mapping has the keys {sorted(source)}")
        a = source["attrs"]
        reports = {n: r for n, r in source.get("boundary", {}).items() if n != "footings"}
        return dict(scene=source["scene"], times=np.asarray(source["times"]), lead=(),
                    settlements=np.asarray(source["settlements"]), pore_pressure=np.asarray(source["pore_pressure"]),
                    footing_force=np.asarray(source["footing_force"]),
                    footing_settlement=np.asarray(source["footing_settlement"]),
                    gauge_names=list(a["gauge_names"]), sensors=np.asarray(source["sensors"]).reshape(-1, 2),
                    boundary=reports, fields=dict(source.get("fields", {})), status=None,
                    attrs=dict(scene_name=a["scene_name"], precision=a["precision"], jmpm_version=a["jmpm_version"],
                               complete=int(a["complete"]), frames_done=int(a["frames_done"]),
                               n_frames=int(a["n_frames"]), params=json.dumps(a["params"])))
    if not all(hasattr(source, k) for k in ("times", "settlements", "pore_pressure", "boundary", "fields", "scene")):
        raise ConfigError(f"to_xarray/to_dataframe take a jmpm.Result or what jmpm.io.load(path) returns, "
                          f"not a {type(source).__name__}")
    scene = source.scene
    status = np.asarray(source.status)
    settle = np.asarray(source.settlements)
    footings = source.boundary.get("footings", {})
    empty = np.zeros(settle.shape[:-1] + (0,), settle.dtype)
    return dict(scene=scene, times=np.asarray(source.times), lead=status.shape, settlements=settle,
                pore_pressure=np.asarray(source.pore_pressure),
                footing_force=np.asarray(footings.get("force", empty)),
                footing_settlement=np.asarray(footings.get("settlement", empty)),
                gauge_names=[g.name for g in scene.gauges], sensors=scene.sensor_positions,
                boundary={n: r for n, r in source.boundary.items() if n != "footings"}, fields=dict(source.fields),
                status=status, attrs=dict(scene_name=scene.name, precision=getattr(source, "precision", "float64")))


def _attrs(units: str | None, long_name: str, description: str) -> dict:
    """A variable's attributes; `units` None for labels and indices (names, components), which have none."""
    out = {"long_name": long_name, "description": description}
    return out if units is None else {"units": _unit(units), **out}


def _field_meta(key: str, shape: tuple, axisymmetric: bool = False) -> tuple:
    """(dimensions after time, units, long name, description) of field `key` of per-frame `shape`."""
    if key == "vol" and axisymmetric:
        return (FIELDS["vol"][0], VOLUME_PER_RADIAN[0], FIELDS["vol"][2], VOLUME_PER_RADIAN[1])
    if key in FIELDS:
        return FIELDS[key]
    v = saved_state().get(key)
    dims = ("point",) + tuple("component" if n == 4 else f"{key}_dim{j}" for j, n in enumerate(shape[1:]))
    if v is None:
        return dims, "unknown", key, f"field {key!r} (no registered law declares it)"
    return dims, v.unit, v.description or key, f"{v.description or key}, a state variable of the constitutive law"


def to_xarray(source, *, fields: bool = True):
    """An `xarray.Dataset` of a run (module docstring): a `jmpm.Result` (batched or not) or the
    `RunFile` of `jmpm.io.load`.  The values are the result's arrays as they are (no copy of float32 into float64).

    Args:
        source: the run.
        fields: include the particle and cell fields (where the run saved them).

    Raises:
        ImportError: xarray is not installed (``pip install 'jmpm[tables]'``).
        ConfigError: `source` is neither a result nor a run file's `RunFile`.
    """
    xr = _xarray()
    h = _histories(source)
    scene, lead = h["scene"], h["lead"]
    mdims = ("member",) if len(lead) == 1 else tuple(f"member_{i}" for i in range(len(lead)))
    gauges, footings = scene.gauges, scene.footings
    coords = {
        "time": ("time", h["times"], _attrs("s", "time", "output time; the frame at 0 is the initial state, before any "
                                                         "load acts")),
        "gauge": ("gauge", np.array(_labels(h["gauge_names"], "gauge"), dtype=str),
                  _attrs(None, "settlement gauge", "the gauge's name")),
        "gauge_x0": ("gauge", np.array([g.x0 for g in gauges], float), _attrs("m", "gauge start", "left end of the gauge")),
        "gauge_x1": ("gauge", np.array([g.x1 for g in gauges], float), _attrs("m", "gauge end", "right end of the gauge")),
        "sensor": ("sensor", np.arange(len(h["sensors"]), dtype=np.int32),
                   _attrs(None, "pore pressure sensor", "index in scene.sensors")),
        "sensor_x": ("sensor", h["sensors"][:, 0], _attrs("m", "sensor x", "initial x of the sensor")),
        "sensor_y": ("sensor", h["sensors"][:, 1], _attrs("m", "sensor y", "initial y of the sensor")),
        "footing": ("footing", np.array(_labels([f.name for f in footings], "footing"), dtype=str),
                    _attrs(None, "rigid footing", "the footing's name")),
        "footing_x0": ("footing", np.array([f.x0 for f in footings], float),
                       _attrs("m", "footing start", "left end of the footing")),
        "footing_x1": ("footing", np.array([f.x1 for f in footings], float),
                       _attrs("m", "footing end", "right end of the footing")),
    }
    for i, d in enumerate(mdims):
        coords[d] = (d, np.arange(lead[i], dtype=np.int32), _attrs(None, "batch member", "index of the batch member"))
    data = {
        "settlements": (mdims + ("time", "gauge"), h["settlements"], _attrs(*SETTLEMENT)),
        "pore_pressure": (mdims + ("time", "sensor"), h["pore_pressure"], _attrs(*PORE_PRESSURE)),
        "footing_force": (mdims + ("time", "footing"), h["footing_force"],
                          _attrs(*footing_force_attrs(h["scene"].axisymmetric))),
        "footing_settlement": (mdims + ("time", "footing"), h["footing_settlement"], _attrs(*FOOTING_SETTLEMENT)),
    }
    if h["status"] is not None:
        data["status"] = (mdims, h["status"].astype(np.int32),
                          _attrs("", "status", "failure bits of the run (jmpm.Status); 0: it ran to the end"))
    for name, report in h["boundary"].items():
        for key, v in report.items():
            v = np.asarray(v)
            extra = tuple(f"boundary_{name}_{key}_dim{j}" for j in range(v.ndim - len(lead) - 1))
            data[f"boundary_{name}_{key}"] = (mdims + ("time",) + extra, v, _attrs(
                "unknown", f"{name} {key}", f"what the boundary contribution {name!r} reports as {key!r} at each frame"))
    if fields and h["fields"]:
        _add_fields(h, mdims, coords, data, scene)
    # a dimension of length 0 (no footings, no sensors) is left out with its variables: netCDF-3 files
    # read one as the unlimited dimension
    dims_of = lambda d: (d,) if isinstance(d, str) else tuple(d)  # noqa: E731
    empty = {name for d, v, _ in [*data.values(), *coords.values()] for name, n in zip(dims_of(d), np.shape(v))
             if n == 0 and name != "time"}
    keep = lambda items: {k: xr.Variable(d, v, attrs=a) for k, (d, v, a) in items if not empty & set(dims_of(d))}  # noqa: E731
    ds = xr.Dataset(keep(data.items()), coords=keep(coords.items()))
    ds.attrs.update(h["attrs"], title=f"jmpm run of scene {h['attrs']['scene_name']!r}",
                    conventions="units: kN, m, s, Mg (kPa); settlements positive downward; pore pressure is the excess "
                                "over hydrostatic, compression positive; stress is effective, tension positive")
    return ds


def _add_fields(h, mdims, coords, data, scene) -> None:
    """The fields' variables and the coordinates they need (`to_xarray`)."""
    nl = len(mdims)
    for key, v in h["fields"].items():
        v = np.asarray(v)
        dims, units, long_name, description = _field_meta(key, v.shape[nl + 1:], h["scene"].axisymmetric)
        data[key] = (mdims + ("time",) + dims, v, _attrs(units, long_name, description))
    used = {name for dims, _, _ in data.values() for name in dims}
    if "component" in used:
        coords["component"] = ("component", np.array(COMPONENTS), _attrs(None, "tensor component",
                                                                          "xx, yy, xy in the plane; zz out of plane"))
    for d in ("direction", "reference_direction"):
        if d in used:
            coords[d] = (d, np.array(DIRECTIONS), _attrs(None, d.replace("_", " "), "axis of the plane"))
    if "cell" in used:
        centres = grid_spec(scene).cell_centres()
        coords["cell_x"] = ("cell", centres[:, 0], _attrs("m", "cell centre x", "x of the grid cell's centre"))
        coords["cell_y"] = ("cell", centres[:, 1], _attrs("m", "cell centre y", "y of the grid cell's centre"))


def _columns(source) -> tuple[dict, dict]:
    """({column name: (units, description, (n_frames,) values)}, `_histories`) of one run: the
    columns of `to_dataframe`, in its order."""
    h = _histories(source)
    if h["lead"]:
        n = int(np.prod(h["lead"]))
        raise ConfigError(f"to_dataframe takes one run; this result is a batch of {n} members (shape {h['lead']}): "
                          "use result.member(i).to_dataframe(), or result.to_xarray() (a 'member' dimension)")
    cols = {}
    for label, col in zip(_labels(h["gauge_names"], "gauge"), h["settlements"].T):
        cols[f"settlement {label} [m]"] = (SETTLEMENT[0], f"{label}: {SETTLEMENT[2]}", col)
    for i, ((x, y), col) in enumerate(zip(h["sensors"], h["pore_pressure"].T)):
        cols[f"pore_pressure s{i} x={x:g} y={y:g} [kPa]"] = (PORE_PRESSURE[0], f"sensor {i}: {PORE_PRESSURE[2]}", col)
    labels = _labels([f.name for f in h["scene"].footings], "footing")
    force = footing_force_attrs(h["scene"].axisymmetric)
    for label, col in zip(labels, h["footing_force"].T):
        cols[f"footing_force {label} [{force[0]}]"] = (force[0], f"{label}: {force[2]}", col)
    for label, col in zip(labels, h["footing_settlement"].T):
        cols[f"footing_settlement {label} [m]"] = (FOOTING_SETTLEMENT[0], f"{label}: {FOOTING_SETTLEMENT[2]}", col)
    for name, report in h["boundary"].items():
        for key, v in report.items():
            v = np.asarray(v)
            what = f"what the boundary contribution {name!r} reports as {key!r}"
            if v.ndim == 1:
                cols[f"{name}.{key}"] = ("unknown", what, v)
            elif v.ndim == 2:
                cols.update({f"{name}.{key}[{j}]": ("unknown", f"{what}, entry {j}", v[:, j]) for j in range(v.shape[1])})
    return cols, h


def to_dataframe(source):
    """A `pandas.DataFrame` of the histories of one run (module docstring): a `jmpm.Result` or the
    `RunFile` of `jmpm.io.load`; index ``time [s]``, the units in the column names and in
    ``df.attrs["units"]``.

    Raises:
        ImportError: pandas is not installed (``pip install 'jmpm[tables]'``).
        ConfigError: a batched result (use ``result.member(i)``), or `source` is neither a result
            nor a run file's `RunFile`.
    """
    pd = _pandas()
    cols, h = _columns(source)
    df = pd.DataFrame({k: v for k, (_, _, v) in cols.items()}, index=pd.Index(h["times"], name="time [s]"))
    df.attrs.update(units={"time [s]": "s", **{k: u for k, (u, _, _) in cols.items()}},
                    description={k: d for k, (_, d, _) in cols.items()}, scene_name=h["attrs"]["scene_name"])
    return df


def write_csv(source, path) -> str:
    """Write `to_dataframe(source)` to the CSV file `path` (a header line of the column names with
    their units, then one line per output time at full precision); returns `path`."""
    to_dataframe(source).to_csv(path)  # floats as Python writes them: the shortest text that reads back exactly
    return path


__all__ = ["to_xarray", "to_dataframe", "write_csv", "COMPONENTS", "DIRECTIONS"]
