"""HDF5 files of runs (h5py): time series, field frames, the scene and parameters, units, version.

Layout of a run file:

* datasets ``times`` (n,) [s], ``settlements`` (n, n_gauges) [m, down positive],
  ``pore_pressure`` (n, n_sensors) [kPa], ``sensors`` (n_sensors, 2) [m], and with field output a
  group ``fields`` (``x``, ``u`` [m], ``p`` [kPa], ``sigma`` [kPa, xx yy xy zz], ``vol`` [m2],
  ``p_cell`` [kPa]), one row per frame;
* attributes: ``scene`` (repr), ``scene_name``, ``params`` (JSON, physical units), ``units``,
  ``jmpm_version``, ``frames_done``, ``n_frames``, and ``complete`` (True only once the run has
  finished: a run that was killed leaves every frame it completed and ``complete = False``).

Frames are appended as they are computed (`RunWriter`), so an interrupted run loses nothing it had
finished.  A checkpoint (the solver state after the last written frame) is kept in the group
``checkpoint`` for `jmpm run --resume`.
"""

from __future__ import annotations

import json

import h5py
import numpy as np

UNITS = ("times s; settlements m (positive downward); pore_pressure kPa (compression positive); sensors m; "
         "fields: x, u m; p, p_cell kPa; sigma kPa (xx, yy, xy, zz; tension positive); vol m2 per unit thickness")


def params_dict(params, scene) -> dict:
    """Every material parameter as a float (the scene's where None)."""
    from .model import Params

    return {n: float(getattr(scene.material, n) if getattr(params, n) is None else getattr(params, n))
            for n in Params._NAMES}


class RunWriter:
    """Append frames of a run to an HDF5 file as they come."""

    def __init__(self, path, scene, params, mode="w"):
        from . import __version__

        self.path = path
        self.f = h5py.File(path, mode)
        f = self.f
        if mode == "w":
            n_g, n_s = len(scene.gauges), len(scene.sensors)
            f.create_dataset("times", shape=(0,), maxshape=(None,), dtype="f8")
            f.create_dataset("settlements", shape=(0, n_g), maxshape=(None, n_g), dtype="f8")
            f.create_dataset("pore_pressure", shape=(0, n_s), maxshape=(None, n_s), dtype="f8")
            f["sensors"] = scene.sensor_positions
            f.attrs["scene"] = repr(scene)
            f.attrs["scene_name"] = scene.name
            f.attrs["params"] = json.dumps(params_dict(params, scene))
            f.attrs["units"] = UNITS
            f.attrs["jmpm_version"] = __version__
            f.attrs["n_frames"] = scene.n_frames
            f.attrs["frames_done"] = 0
            f.attrs["complete"] = False
            f.attrs["gauge_names"] = json.dumps([g.name for g in scene.gauges])
        f.flush()

    def append(self, chunk, checkpoint=True):
        f = self.f
        n0 = f["times"].shape[0]
        n = len(chunk["times"])
        for name in ("times", "settlements", "pore_pressure"):
            ds = f[name]
            ds.resize(n0 + n, axis=0)
            ds[n0:] = chunk[name]
        for k, v in chunk["fields"].items():
            g = f.require_group("fields")
            if k not in g:
                g.create_dataset(k, shape=(0,) + v.shape[1:], maxshape=(None,) + v.shape[1:], dtype="f8")
            g[k].resize(n0 + n, axis=0)
            g[k][n0:] = v
        if checkpoint:
            self._checkpoint(chunk["state"])
        f.attrs["frames_done"] = n0 + n
        f.flush()

    def _checkpoint(self, state):
        import jax

        if "checkpoint" in self.f:
            del self.f["checkpoint"]
        g = self.f.create_group("checkpoint")
        for name, leaf in zip(state.__dataclass_fields__, jax.tree_util.tree_leaves(state)):
            g[name] = np.asarray(leaf)

    def close(self, complete: bool):
        self.f.attrs["complete"] = bool(complete)
        self.f.close()


def read_checkpoint(path, like_state):
    """The solver state stored in a run file, shaped like `like_state` (a `State`)."""
    import jax
    import jax.numpy as jnp

    with h5py.File(path, "r") as f:
        g = f["checkpoint"]
        leaves = [jnp.asarray(g[name][()], dtype=getattr(leaf, "dtype", None))
                  for name, leaf in zip(like_state.__dataclass_fields__, jax.tree_util.tree_leaves(like_state))]
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(like_state), leaves)


def save(result, path, params=None):
    """Write a finished `jmpm.Result` (or `jmpm.fem.FEMResult`) to an HDF5 run file."""
    from .model import Params

    scene = result.scene
    w = RunWriter(path, scene, params or Params())
    fields = {k: np.asarray(v) for k, v in getattr(result, "fields", {}).items()
              if np.asarray(v).ndim >= 1 and np.asarray(v).shape[0] == len(np.asarray(result.times))}
    w.append(dict(times=np.asarray(result.times), settlements=np.asarray(result.settlements),
                  pore_pressure=np.asarray(result.pore_pressure), fields=fields), checkpoint=False)
    w.close(complete=True)
    return path


def load(path) -> dict:
    """Read a run file: dict with the datasets, "fields" (dict) and "attrs" (params decoded)."""
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        from .scene import ConfigError

        raise ConfigError(f"cannot read run file {path}: {e}") from None
    with f:
        out = {k: f[k][()] for k in ("times", "settlements", "pore_pressure", "sensors")}
        out["fields"] = {k: v[()] for k, v in f["fields"].items()} if "fields" in f else {}
        attrs = dict(f.attrs)
    attrs["params"] = json.loads(attrs["params"])
    attrs["gauge_names"] = json.loads(attrs.get("gauge_names", "[]"))
    out["attrs"] = attrs
    return out


# -- ParaView output -----------------------------------------------------------------------------


def _vtu(path, points, cells, cell_type, point_data=None, cell_data=None):
    """Write an ASCII VTK UnstructuredGrid (.vtu) file."""

    def arr(name, a):
        a = np.asarray(a, float)
        nc = 1 if a.ndim == 1 else a.shape[1]
        body = " ".join(f"{v:.9g}" for v in a.ravel())
        return f'<DataArray type="Float64" Name="{name}" NumberOfComponents="{nc}" format="ascii">{body}</DataArray>'

    pts = np.zeros((len(points), 3))
    pts[:, :2] = points
    n_per = cells.shape[1]
    conn = " ".join(str(int(i)) for i in cells.ravel())
    offs = " ".join(str(n_per * (i + 1)) for i in range(len(cells)))
    types = " ".join([str(cell_type)] * len(cells))
    pd = "".join(arr(k, v) for k, v in (point_data or {}).items())
    cd = "".join(arr(k, v) for k, v in (cell_data or {}).items())
    with open(path, "w") as f:
        f.write('<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="0.1" byte_order="LittleEndian">'
                f'<UnstructuredGrid><Piece NumberOfPoints="{len(pts)}" NumberOfCells="{len(cells)}">'
                f"<PointData>{pd}</PointData><CellData>{cd}</CellData>"
                f"<Points>{arr('Points', pts)}</Points>"
                f'<Cells><DataArray type="Int64" Name="connectivity" format="ascii">{conn}</DataArray>'
                f'<DataArray type="Int64" Name="offsets" format="ascii">{offs}</DataArray>'
                f'<DataArray type="UInt8" Name="types" format="ascii">{types}</DataArray></Cells>'
                "</Piece></UnstructuredGrid></VTKFile>\n")


def _pvd(path, entries):
    with open(path, "w") as f:
        f.write('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1"><Collection>\n')
        for t, name in entries:
            f.write(f'<DataSet timestep="{t:.9g}" file="{name}"/>\n')
        f.write("</Collection></VTKFile>\n")


def export_vtk(path, folder, scene=None) -> list:
    """Write a ParaView time series of a run file: particles (points with every field) and grid cells
    (excess pore pressure), as .vtu frames and particles.pvd / cells.pvd collections.

    Returns the two .pvd paths.  The run must have been made with fields (`--fields`).
    """
    import os

    from .model import grid_spec
    from .scene import ConfigError

    run = load(path)
    if not run["fields"]:
        raise ConfigError(f"{path} has no field frames: run with --fields (scene.save_fields = true)")
    if scene is None:
        from .cli import scene_from_repr

        scene = scene_from_repr(run["attrs"]["scene"])
    spec = grid_spec(scene)
    os.makedirs(folder, exist_ok=True)
    F = run["fields"]
    nodes = spec.node_xy()
    quads = spec.cell_nodes()
    p_list, c_list = [], []
    n_p = F["x"].shape[1]
    verts = np.arange(n_p)[:, None]
    for i, t in enumerate(run["times"]):
        u3 = np.zeros((n_p, 3))
        u3[:, :2] = F["u"][i]
        pdata = {"displacement": u3, "p": F["p"][i], "sigma_xx": F["sigma"][i][:, 0], "sigma_yy": F["sigma"][i][:, 1],
                 "sigma_xy": F["sigma"][i][:, 2], "sigma_zz": F["sigma"][i][:, 3], "volume": F["vol"][i]}
        name = f"particles_{i:05d}.vtu"
        _vtu(os.path.join(folder, name), F["x"][i], verts, 1, point_data=pdata)
        p_list.append((t, name))
        cname = f"cells_{i:05d}.vtu"
        _vtu(os.path.join(folder, cname), nodes, quads, 9, cell_data={"p": F["p_cell"][i]})
        c_list.append((t, cname))
    out = [os.path.join(folder, "particles.pvd"), os.path.join(folder, "cells.pvd")]
    _pvd(out[0], p_list)
    _pvd(out[1], c_list)
    return out
