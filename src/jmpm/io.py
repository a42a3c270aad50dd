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
