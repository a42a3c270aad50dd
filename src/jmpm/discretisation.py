"""From a user `Scene` to the fixed-size arrays of the compiled solver, and the `Params` it
differentiates.

`Params` holds the material values as traced leaves (changing them never recompiles);
`Model` holds the discretised scene: material points, tracers (surface points that carry loads,
settlement gauges and pore-pressure sensors), boundary masks, load tables, plus the static
configuration (grid, dt, Newmark constants, ...) that fixes shapes and control flow.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jmpm.boundary.contributions import contributions
from jmpm.boundary.footing import table_at
from jmpm.kernels.grid import WALL_NORMAL_AXIS, WALLS, GridSpec
from jmpm.kernels.pytree import pytree, static
from jmpm.laws.base import law_of
from jmpm.laws.registry import Soil, fluid_names, ordered, parameter_names
from jmpm.problem.options import CG, Checkpoint
from jmpm.problem.scene import ConfigError, Scene, as_polygon
from jmpm.problem.stages import activation_time, body_weights, permanent, present_at
from jmpm.solvers.pressure import drained_tuple


class Params:
    """Material parameters, the leaves `jax.grad` differentiates: a container of values by name,
    filled from the parameters the registered laws declare (`jmpm.laws.registry`).

    ``jmpm.Params(E=5e3, k=1e-5)``: any name a registered law declares (E, nu, k, rho, porosity,
    Kf, rho_w of every material; cohesion, friction_angle, dilation_angle, tension_cutoff of
    `jmpm.MohrCoulomb`; lambda_, kappa, M, OCR, preconsolidation of `jmpm.CamClay`; a user's own
    law's).  A name left out (or None) takes the scene's material value; reading it gives None.
    A name the scene's material does not have (cohesion for an elastic `jmpm.Material`) must stay
    unset.

    Layered ground: the top-level values are those of ``scene.materials[0]`` (`Scene.material`,
    the soil of every body without a material of its own); ``materials={i: Params(...)}`` gives
    those of ``scene.materials[i]``, i >= 1 (a body's own material, `Scene.materials` lists them).
    Example, a clay layer (body 0, the scene's material) under a sand fill (body 1, its own)::

        jmpm.Params(k=1e-8, materials={1: jmpm.Params(E=3e4)})

    A pytree: its leaves are the values set (in the registry's order of names), then those of
    `materials`; `jax.grad` returns the same form.  Flat names (`flat`, `from_flat`; the
    calibration, the run files and the command line) write the value of material i as ``"E[i]"``
    (``"E"`` is ``"E[0]"``).  The pore water is one fluid: its values (`FLUID`: Kf, rho_w) are set at
    the top level only.

    Raises:
        TypeError: a name no registered law declares (as a dataclass refuses an unknown keyword).
    """

    __slots__ = ("_values", "materials")
    FLUID = fluid_names()  # values of the pore water: one for every material

    def __init__(self, *, materials=None, **values):
        known = parameter_names()
        unknown = [n for n in values if n not in known]
        if unknown:
            raise TypeError(f"Params got an unexpected parameter {unknown[0]!r}: the registered laws' parameters are "
                            f"{', '.join(known)}")
        object.__setattr__(self, "_values", {n: values[n] for n in ordered(values) if values[n] is not None})
        object.__setattr__(self, "materials", materials)

    @classmethod
    def _of(cls, values: dict, materials=None) -> Params:
        """A `Params` of `values` as given (any names, None kept: pytree rebuilds and resolved values)."""
        out = object.__new__(cls)
        object.__setattr__(out, "_values", dict(values))
        object.__setattr__(out, "materials", materials)
        return out

    def __getattr__(self, name):
        values = object.__getattribute__(self, "_values")
        if name in values:
            return values[name]
        if not name.startswith("_") and name in parameter_names():
            return None
        raise AttributeError(f"jmpm.Params has no parameter {name!r}")

    def __setattr__(self, name, value):
        raise dataclasses.FrozenInstanceError(f"cannot assign to field {name!r} (Params is immutable: use replace)")

    def __repr__(self) -> str:
        parts = [f"{n}={v!r}" for n, v in self._values.items()]
        if self.materials is not None:
            parts.append(f"materials={self.materials!r}")
        return f"Params({', '.join(parts)})"

    def __eq__(self, other) -> bool:
        if not isinstance(other, Params):
            return NotImplemented
        return self.items() == other.items() and self.materials == other.materials

    def __hash__(self) -> int:  # as a frozen dataclass's: of the values (refused for arrays)
        return hash((tuple(self.items().items()), None if self.materials is None else tuple(self.materials.items())))

    def __reduce__(self):  # copy.copy, deepcopy and serialisation rebuild without the (immutable) attribute setter
        return Params._of, (self._values, self.materials)

    def items(self) -> dict:
        """{name: value} of the values set, in the registry's order."""
        return {n: v for n, v in self._values.items() if v is not None}

    def replace(self, **changes) -> Params:
        """A copy with the values `changes` set (None: back to the scene's)."""
        top = {**self._values, **{n: v for n, v in changes.items() if n != "materials"}}
        return Params(materials=changes.get("materials", self.materials), **top)

    @staticmethod
    def names_for(material: Soil) -> tuple[str, ...]:
        """The parameters `material` has values for (its declared ones that are not None), in the
        registry's order."""
        return ordered(n for n, v in material.values().items() if v is not None)

    def filled(self, material: Soil) -> dict:
        """{name: value} for the parameters of `material` (`names_for`), with `material`'s value
        where this field is None (the one place that rule lives; values may be traced).

        Raises:
            ConfigError: a field is set that `material` does not have.
        """
        names = self.names_for(material)
        for n, v in self._values.items():
            if n not in names and v is not None:
                raise ConfigError(f"params.{n} is set, but the scene's material ({type(material).__name__}) has no "
                                  f"{n}; its parameters are {', '.join(names)}")
        return {name: getattr(material, name) if self._values.get(name) is None else self._values[name] for name in names}

    def _entries(self, n_materials: int) -> dict:
        """{i: Params} of `materials`, checked against the scene's number of materials."""
        entries = {} if self.materials is None else self.materials
        if not isinstance(entries, dict):
            raise ConfigError(f"params.materials must be a dict {{index: jmpm.Params}}, got {type(entries).__name__}")
        for i, e in entries.items():
            if isinstance(i, bool) or not isinstance(i, int) or not 1 <= i < n_materials:
                have = f"1..{n_materials - 1}" if n_materials > 1 else "none: the scene has one material"
                raise ConfigError(f"params.materials[{i!r}]: no such material (scene.materials[i] for i = {have}; "
                                  f"index 0 is the top level of Params)")
            if not isinstance(e, Params) or e.materials is not None:
                raise ConfigError(f"params.materials[{i}] must be a jmpm.Params without materials of its own")
            for n in self.FLUID:
                if getattr(e, n) is not None:
                    raise ConfigError(f"params.materials[{i}].{n} is set: the pore water is one fluid, set params.{n}")
        return entries

    def filled_all(self, scene) -> list[dict]:
        """`filled` for every material of `scene` (`Scene.materials`), in order; the pore water's
        values (Kf, rho_w) are those of material 0 everywhere.

        Raises:
            ConfigError: an entry of `materials` that the scene does not have, or a field set that its
                material does not have.
        """
        mats = scene.materials
        entries = self._entries(len(mats))
        out = [self.filled(mats[0])]
        for i in range(1, len(mats)):
            try:
                v = entries.get(i, Params()).filled(mats[i])
            except ConfigError as e:
                raise ConfigError(str(e).replace("params.", f"params.materials[{i}].", 1)
                                  .replace("the scene's material", f"scene.materials[{i}]")) from None
            v.update({n: out[0][n] for n in self.FLUID})
            out.append(v)
        return out

    def resolve(self, scene, dtype) -> Params:
        """The values the compiled step reads, cast to `dtype` arrays (names no material has: unset).

        `scene` may be a `Scene` or, for one material, a material.  With one material every value
        is a scalar; with several (layers), each is an array (n_materials,) (the fluid's Kf and
        rho_w stay scalars), and where a material lacks a name (cohesion in an elastic layer) it
        holds another material's value, never read for it."""
        if isinstance(scene, Soil):
            return Params._of({name: jnp.asarray(v, dtype=dtype) for name, v in self.filled(scene).items()})
        vals = self.filled_all(scene)
        if len(vals) == 1:
            return Params._of({name: jnp.asarray(v, dtype=dtype) for name, v in vals[0].items()})
        out = {}
        for name in ordered(n for v in vals for n in v):
            have = [v[name] for v in vals if name in v]
            if name in self.FLUID:
                out[name] = jnp.asarray(vals[0][name], dtype=dtype)
            else:
                out[name] = jnp.stack([jnp.asarray(v.get(name, have[0]), dtype=dtype) for v in vals])
        return Params._of(out)

    def flat(self, scene) -> dict:
        """{name: value} of every parameter of every material of `scene`, the scene's values where
        None: ``"E"`` for material 0, ``"E[i]"`` for material i (see the class docstring)."""
        out = {}
        for i, v in enumerate(self.filled_all(scene)):
            out.update({(n if i == 0 else f"{n}[{i}]"): x for n, x in v.items() if i == 0 or n not in self.FLUID})
        return out

    def with_flat(self, values: dict) -> Params:
        """A copy with the values of flat names (`flat`) set: ``params.with_flat({"k[1]": 1e-8})``."""
        top = dict(self._values)
        entries = dict(self.materials or {})
        for key, v in values.items():
            name, i = parse_flat_name(key)
            if i == 0:
                top[name] = v
            else:
                entries[i] = entries.get(i, Params()).replace(**{name: v})
        return Params(**top, materials=entries or None)

    @staticmethod
    def from_flat(values: dict) -> Params:
        """The `Params` of flat names (`flat`): ``{"E": 5e3, "k[1]": 1e-8}``."""
        top, entries = {}, {}
        for key, v in values.items():
            name, i = parse_flat_name(key)
            if i == 0:
                top[name] = v
            else:
                entries.setdefault(i, {})[name] = v
        return Params(**top, materials={i: Params(**e) for i, e in sorted(entries.items())} or None)


def _flatten_params(p: Params):
    """Pytree children of a `Params`: its values (keyed by name), then `materials`."""
    names = tuple(p._values)
    children = [(jax.tree_util.GetAttrKey(n), v) for n, v in p._values.items()]
    return children + [(jax.tree_util.GetAttrKey("materials"), p.materials)], names


jax.tree_util.register_pytree_with_keys(
    Params, _flatten_params, lambda names, children: Params._of(dict(zip(names, children[:-1])), children[-1]))


def parse_flat_name(key: str) -> tuple[str, int]:
    """``"E"`` -> ("E", 0), ``"k[2]"`` -> ("k", 2).

    Raises:
        ConfigError: not a parameter name (with an optional [index]).
    """
    name, i = key, 0
    if isinstance(key, str) and key.endswith("]") and "[" in key:
        name, _, idx = key[:-1].partition("[")
        i = int(idx) if idx.isdigit() else -1
    if name not in parameter_names() or i < 0:
        raise ConfigError(f"{key!r} is not a parameter name: one of {', '.join(parameter_names())}, for a body's own "
                          f"material with its index in scene.materials, e.g. 'E[1]'")
    return name, i


@pytree
class Activation:
    """The activation weight w(t) of each material point (`jmpm.problem.stages`): that of its body's
    row, a piecewise-linear table held constant outside it (`jmpm.boundary.footing.table_at`).

    Attributes:
        times: (n_bodies, n_tab) [s]; values: (n_bodies, n_tab) [-] (shorter tables padded with their
            last value).  body_p: (n_p,) int32 the body (row) of each point.
    """

    times: jnp.ndarray
    values: jnp.ndarray
    body_p: jnp.ndarray


@pytree
class Model:
    """The discretised scene (arrays are leaves, the rest is static)."""

    spec: GridSpec = static()
    dt: float = static()  # the resolved time step [s]
    integrator: object = static()  # the time integrator (`jmpm.Explicit` or `jmpm.Implicit`)
    pressure_solver: CG = static()  # the explicit step's pressure solve
    adjoint: Checkpoint = static()  # reverse mode's checkpointing of the time loop
    shape_functions: str = static()  # `Scene.shape_functions`
    anti_locking: str = static()  # `Scene.anti_locking`
    law: object = static()  # the constitutive law (jmpm.constitutive; a MixedLaw for layers of different laws)
    n_materials: int = static()  # len(scene.materials): > 1 means per-particle parameter values
    water_table: float | None = static()  # y of the phreatic surface [m] (None: above the ground)
    g: float = static()
    gravity: bool = static()
    water: bool = static()
    cg_maxiter: int = static()  # resolved (None -> 2 x cells + 20)
    save_every: int = static()
    output_interval: float = static()  # [s] between frames (save_every steps; their sizes vary when graded)
    n_intervals: int = static()  # output intervals of the time loop (frames after t = 0)
    drained: tuple = static()
    open_walls: tuple = static()  # (`_open_walls`)
    save_fields: bool = static()
    unroll: int = static()  # steps per iteration of the compiled time loop (small scenes: loop overhead)
    jump_coefficient: float = static()  # the implicit step's pressure-jump stabilisation [m2/kPa] (jmpm.implicit)
    jump_inertia: float = static()  # [s2]: with Newmark it is divided by 1 + this / dt^2 (`_jump_coefficients`)
    graded: bool = static()  # graded implicit steps: dt_steps / t_steps hold each step's size and end time

    x0_p: jnp.ndarray  # (n_p, 2) initial positions [m]
    vol0_p: jnp.ndarray  # (n_p,) initial volumes [m2] per unit thickness (axisymmetric: [m3/rad], area x r)
    overburden_p: jnp.ndarray  # (n_p, n_materials, 2) length of each material above each point [m], above /
    # below the water table (`overburden_lengths`: the geostatic start)
    free_I: jnp.ndarray  # (n_nodes, 2) 1 where a velocity component is free, 0 where fixed
    cell_nodes: jnp.ndarray  # (n_cells, 4) int32
    x0_t: jnp.ndarray  # (n_t, 2) initial tracer positions [m]
    load_dir_t: jnp.ndarray  # (n_loads, n_t, 2) force per unit pressure [m] (= kN/m per kPa; axisymmetric:
    # [m2/rad] = kN/rad per kPa, the tributary length x the tracer's initial radius)
    load_times: jnp.ndarray  # (n_loads, n_tab) [s]
    load_values: jnp.ndarray  # (n_loads, n_tab) [kPa]
    gauge_w: jnp.ndarray  # (n_gauges, n_t) weights of tracers in each gauge (rows sum to 1)
    sensor_t: jnp.ndarray  # (n_sensors,) int32 tracer index of each pressure sensor
    material_p: jnp.ndarray  # (n_p,) int32 material index of each particle (0: the scene's material)
    dt_steps: jnp.ndarray  # (n_steps,) graded implicit steps [s] (0: a step that does nothing); (0,) if uniform
    t_steps: jnp.ndarray  # (n_steps,) the time at the end of each of them [s]
    # the boundary contributions the steps ask (`jmpm.boundary.base`: the rigid footings, `Scene.boundary`),
    # in their discretised form (pytrees: static configuration, arrays of the run's dtype)
    boundary: tuple
    # staged construction (`Scene.stages`, `jmpm.problem.stages`): the points' activation weights, or None
    activation: Activation | None = None
    batch_members: int = static(default=1)  # members of a `simulate_batch` run (reverse mode's memory plan)
    drained_phase: bool = static(default=False)  # no pressure solve, excess p = 0 (`jmpm.settle_under_gravity`)
    # `Scene.geometry` "axisymmetric": x is the radius, volumes, masses, forces and flows per radian (`radii`)
    axisymmetric: bool = static(default=False)

    @property
    def layered(self) -> bool:
        """Several materials: parameter values are per particle (`per_particle`)."""
        return self.n_materials > 1

    @property
    def has_loads(self) -> bool:
        return self.load_dir_t.shape[0] > 0

    @property
    def n_steps(self) -> int:
        return self.save_every * self.n_intervals


def material_points(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """n x n points per cell inside the union of the bodies: positions (n_p, 2) [m], volumes [m2]."""
    pts, vol, _, _ = _material_points(scene)
    return pts, vol


def point_materials(scene: Scene) -> np.ndarray:
    """(n_p,) int32: the index in `scene.materials` of the material of each point of
    `material_points` (same order; the last body that contains a point decides), as
    `Model.material_p` holds it."""
    return _material_points(scene)[2]


def point_bodies(scene: Scene) -> np.ndarray:
    """(n_p,) int32: the index in `scene.bodies` of the body of each point of `material_points` (the
    last body that contains it; it decides the point's material and its stage)."""
    return _material_points(scene)[3]


def _material_points(scene: Scene):
    """`material_points`, the index in `scene.materials` of each point's material and the index of its
    body in `scene.bodies` (the last body that contains it decides both)."""
    gr, n = scene.grid, scene.points_per_cell
    h = gr.cell_size
    nx, ny = gr.shape
    a = (np.arange(n) + 0.5) / n
    sub = np.stack(np.meshgrid(a, a, indexing="xy"), axis=-1).reshape(-1, 2)
    j, i = np.divmod(np.arange(nx * ny), nx)
    base = np.stack([i, j], axis=1).astype(float)
    pts = (base[:, None, :] + sub[None, :, :]).reshape(-1, 2) * h + np.asarray(gr.origin)
    which = np.full(len(pts), -1)
    body = np.full(len(pts), -1)
    for i, b in enumerate(scene.bodies):
        inside_b = as_polygon(b).contains(pts)
        which = np.where(inside_b, scene.body_material_index(i), which)
        body = np.where(inside_b, i, body)
    inside = which >= 0
    pts = pts[inside]
    if len(pts) == 0:
        raise ConfigError("the bodies contain no material point: refine the grid or enlarge the bodies")
    return pts, np.full(len(pts), (h / n) ** 2), which[inside].astype(np.int32), body[inside].astype(np.int32)


def overburden_lengths(scene: Scene, x_p: np.ndarray, material_p: np.ndarray, bodies=None) -> np.ndarray:
    """(n_p, n_materials, 2): the length [m] of each material in the column above each point (from
    the point up to the top surface), split into the part above (``[..., 0]``) and below
    (``[..., 1]``) the water table; the geostatic stress is the weight of these lengths.

    The points lie on a lattice of columns; each represents the square of side s = h / n around it,
    the point itself the upper half of its own.  The topmost point of a column also stands for the
    material between its square and the surface above it (a sloping top), so the lengths of a column
    add up to the depth below the top surface.  `bodies`: the bodies whose top surface closes the
    columns (default the scene's; `staged_overburden`)."""
    s = scene.grid.cell_size / scene.points_per_cell
    n_mat = len(scene.materials)
    col = np.round((x_p[:, 0] - scene.grid.origin[0]) / s - 0.5).astype(np.int64)
    y = x_p[:, 1]
    y_top, _ = scene.top_surface(x_p[:, 0], bodies)
    y_top = np.where(np.isfinite(y_top), y_top, y + 0.5 * s)
    order = np.lexsort((-y, col))  # by column, from the top down
    out = np.zeros((len(y), n_mat, 2))
    table = np.inf if scene.water_table is None or not scene.water else scene.water_table
    cols = col[order]
    bounds = np.concatenate([[0], np.flatnonzero(np.diff(cols)) + 1, [len(order)]])

    def lengths(m, lo, hi):  # (n, n_mat, 2) lengths of [lo, hi] of material m above / below the table
        full = np.maximum(hi - lo, 0.0)
        wet = np.clip(np.minimum(hi, table) - lo, 0.0, full)
        seg = np.zeros((len(m), n_mat, 2))
        seg[np.arange(len(m)), m, 0], seg[np.arange(len(m)), m, 1] = full - wet, wet
        return seg

    for start, stop in zip(bounds[:-1], bounds[1:]):
        idx = order[start:stop]  # one column, top first
        m = material_p[idx]
        hi = y[idx] + 0.5 * s  # the top of each point's square; of the topmost point: the surface
        hi[0] = max(y_top[idx[0]], y[idx[0]])
        whole = lengths(m, y[idx] - 0.5 * s, hi)
        above = np.cumsum(whole, axis=0) - whole  # the squares of the points above each point
        out[idx] = above + lengths(m, y[idx], hi)  # + the upper half of its own (the topmost: to the surface)
    return out


def far_field_overburden(scene: Scene, x_p: np.ndarray, material_p: np.ndarray) -> np.ndarray:
    """`overburden_lengths` as the far side's layers give them at each point's level
    (``initial_state = "k0_far_field"``): the lengths of the column of points farthest along x
    (the far field of a half model or of an axisymmetric one), interpolated linearly in y at every
    point and falling to zero at that column's top surface; a point above it has none.  For bodies
    wished in place (a cone or a pile in a horizontally layered ground): the soil beside and under
    them starts with the stress of the undisturbed layers at its depth, which the bodies' faces
    then carry, instead of the little weight left in its own column."""
    lengths = overburden_lengths(scene, x_p, material_p)
    s = scene.grid.cell_size / scene.points_per_cell
    col = np.round((x_p[:, 0] - scene.grid.origin[0]) / s - 0.5).astype(np.int64)
    far = np.flatnonzero(col == col.max())
    order = far[np.argsort(x_p[far, 1])]
    y_ref = x_p[order, 1]
    y_top = float(scene.top_surface(x_p[order[-1:], 0])[0][0])
    y_top = y_top if np.isfinite(y_top) and y_top > y_ref[-1] else y_ref[-1] + 0.5 * s
    ys = np.concatenate([y_ref, [y_top]])
    out = np.zeros_like(lengths)
    for m in range(lengths.shape[1]):
        for k in range(2):
            ref = np.concatenate([lengths[order, m, k], [0.0]])
            out[:, m, k] = np.interp(x_p[:, 1], ys, ref, right=0.0)
    return out


def staged_overburden(scene: Scene, x_p: np.ndarray, material_p: np.ndarray, body_p: np.ndarray) -> np.ndarray:
    """`overburden_lengths` of each point at its placement (`jmpm.problem.stages`): for the bodies in
    place from t = 0, the columns of those bodies only; for a body a stage places, the columns of the
    bodies in place once that stage has started (itself, those placed with it or before, less those
    whose removal has started).  Without stages, `overburden_lengths`."""
    if not scene.stages:
        return overburden_lengths(scene, x_p, material_p)
    names = [b.name for b in scene.bodies]
    placed = [activation_time(scene.stages, n) for n in names]
    out = np.zeros((len(x_p), len(scene.materials), 2))
    groups = [(None, [a is None for a in placed])]
    groups += [(t, present_at(scene.stages, tuple(names), t)) for t in sorted({a for a in placed if a is not None})]
    for t, present in groups:
        present = np.asarray(present)
        mine = np.asarray([a == t for a in placed])[body_p]  # the points placed at t (None: from the start)
        if not mine.any():
            continue
        cols = present[body_p]
        bodies = [b for b, keep in zip(scene.bodies, present) if keep]
        lengths = overburden_lengths(scene, x_p[cols], material_p[cols], bodies)
        out[np.flatnonzero(cols)[mine[cols]]] = lengths[mine[cols]]
    return out


def _activation_tables(scene: Scene, body_p: np.ndarray) -> dict | None:
    """The points' activation weights as `Activation`'s arrays (one table row per body, padded by
    holding the last value), or None for a scene without stages."""
    if not scene.stages:
        return None
    named = {n for st in scene.stages for n in st.activate + st.deactivate}
    for n in sorted(named):
        owners = [i for i, b in enumerate(scene.bodies) if b.name == n]
        if not np.isin(owners, body_p).any():
            raise ConfigError(f"the stages name the body {n!r}, but it holds no material point (a later body covers "
                              "it, or it is thinner than the points' spacing): enlarge it or refine the grid")
    tables = [body_weights(scene.stages, b.name) for b in scene.bodies]
    n_tab = max(2, max(len(t) for t, _ in tables))
    times, values = np.zeros((len(tables), n_tab)), np.zeros((len(tables), n_tab))
    for r, (t, v) in enumerate(tables):
        t, v = list(t), list(v)
        while len(t) < n_tab:
            t.append(t[-1] + 1.0)
            v.append(v[-1])
        times[r], values[r] = t, v
    return dict(times=times, values=values, body_p=np.asarray(body_p, np.int32))


def _surface_points(scene: Scene, x0: float, x1: float, bodies=None):
    """Tracers on the top surface (of `bodies`, default the scene's) over [x0, x1]: positions,
    x-widths, outward normals."""
    h = scene.grid.cell_size / scene.points_per_cell
    if x1 - x0 <= 1e-12:
        xs, w = np.array([x0]), np.array([1.0])
    else:
        m = max(1, int(math.ceil((x1 - x0) / h - 1e-9)))
        w = np.full(m, (x1 - x0) / m)
        xs = x0 + (np.arange(m) + 0.5) * w
    y, nrm = scene.top_surface(xs, bodies)
    if not np.all(np.isfinite(y)):
        raise ConfigError(f"the stretch {x0}..{x1} m is not entirely on a body's top surface")
    return np.stack([xs, y], axis=1), w, nrm


def _fixed_mask(scene: Scene) -> np.ndarray:
    """(n_nodes, 2): 0 where a wall's condition fixes a velocity component, else 1."""
    spec = grid_spec(scene)
    free = np.ones((spec.n_nodes, 2))
    for side, nodes in spec.wall_nodes().items():
        kind = getattr(scene.walls, side)
        if kind == "fixed":
            free[nodes, :] = 0
        elif kind == "roller":
            free[nodes, WALL_NORMAL_AXIS[side]] = 0
    return free


def grid_spec(scene: Scene) -> GridSpec:
    gr = scene.grid
    return GridSpec(nx=gr.shape[0], ny=gr.shape[1], h=gr.cell_size, x0=gr.origin[0], y0=gr.origin[1])


def _tracers(scene: Scene):
    """The tracers (points that move with the soil but carry no material): the surface loads' points,
    then the gauges', then the sensors.

    Returns (x_t, load_parts, gauge_parts, sensor_idx): positions (n_t, 2) [m]; per load (tracer
    indices, force per unit pressure (n, 2) [m], its table); per gauge (tracer indices, weights
    summing to 1); the sensors' tracer indices (n_sensors,).
    """
    tracers = []

    def add(points):
        start = sum(len(t) for t in tracers)
        tracers.append(points)
        return np.arange(start, start + len(points))

    load_parts = []
    for ld in scene.loads:
        pts, w, nrm = _surface_points(scene, ld.x0, ld.x1)
        idx = add(pts)
        length = w / np.abs(nrm[:, 1])  # surface length of each tributary stretch
        load_parts.append((idx, -nrm * length[:, None], ld.q.table()))
    gauge_parts = []
    ground = [b for b, keep in zip(scene.bodies, permanent(scene.stages, [b.name for b in scene.bodies])) if keep]
    for gg in scene.gauges:  # (with stages: on the ground no stage places or removes, `permanent`)
        pts, w, _ = _surface_points(scene, gg.x0, gg.x1, ground if scene.stages and ground else None)
        if scene.axisymmetric and gg.x1 > gg.x0:  # the mean over the annulus: each tracer's ring area weights it
            w = w * pts[:, 0]
        gauge_parts.append((add(pts), w / w.sum()))
    sensor_idx = add(np.asarray(scene.sensor_positions)) if scene.sensors else np.zeros(0, int)
    x_t = np.concatenate(tracers, axis=0) if tracers else np.zeros((0, 2))
    return x_t, load_parts, gauge_parts, sensor_idx


def _load_tables(load_parts, n_t: int):
    """The surface loads as arrays: the force per unit pressure on each tracer (n_loads, n_t, 2) [m]
    and the load tables' times [s] and values [kPa] (n_loads, n_tab), the shorter ones padded by
    holding their last value."""
    n_tab = max([len(t.times) for _, _, t in load_parts] + [2])
    load_dir = np.zeros((len(load_parts), n_t, 2))
    load_times = np.zeros((len(load_parts), n_tab))
    load_values = np.zeros((len(load_parts), n_tab))
    for r, (idx, force, tab) in enumerate(load_parts):
        load_dir[r, idx] = force
        t, v = list(tab.times), list(tab.values)
        while len(t) < n_tab:  # pad: hold the last value
            t.append(t[-1] + 1.0)
            v.append(v[-1])
        load_times[r], load_values[r] = t, v
    return load_dir, load_times, load_values


def _gauge_weights(gauge_parts, n_t: int) -> np.ndarray:
    """(n_gauges, n_t) weights of the tracers in each gauge (rows sum to 1)."""
    gauge_w = np.zeros((len(gauge_parts), n_t))
    for r, (idx, w) in enumerate(gauge_parts):
        gauge_w[r, idx] = w
    return gauge_w


def _static_fields(scene: Scene, spec: GridSpec, n_p: int, schedule) -> dict:
    """The static fields of `Model` (compiled into the program): the grid, the resolved step, the
    numerics' components, the law, the flags and the output plan; `n_p` material points, `schedule`
    the graded implicit steps (None if uniform)."""
    return dict(
        spec=spec,
        dt=float(scene.time_step),
        integrator=scene.integrator,
        pressure_solver=scene.pressure_solver,
        adjoint=scene.adjoint,
        shape_functions=scene.shape_functions,
        anti_locking=scene.anti_locking,
        **_jump_coefficients(scene, spec.h),
        law=law_of(scene.materials),
        n_materials=len(scene.materials),
        water_table=None if scene.water_table is None else float(scene.water_table),
        g=float(scene.g),
        gravity=bool(scene.gravity),
        water=bool(scene.water),
        cg_maxiter=scene.pressure_solver.maxiter_for(spec.n_cells),
        save_every=scene.save_every,
        output_interval=float(scene.output_interval),
        n_intervals=scene.n_intervals,
        drained=drained_tuple(scene.drainage),
        save_fields=bool(scene.output.save_fields),
        # a small scene's step is a few microseconds of work: unrolling the time loop removes most of
        # its per-iteration overhead; a large one would only compile longer
        unroll=scene.integrator.unroll_for(n_p),
        graded=schedule is not None,
        axisymmetric=scene.axisymmetric,
    )


@functools.lru_cache(maxsize=32)
def _discretize_host(scene: Scene):
    """The host (NumPy) work of `discretize`, cached per scene: (static fields of `Model`, {name:
    array} of its leaves in float64 / int, (the boundary contributions in their discretised form, the
    `Activation` arrays or None))."""
    spec = grid_spec(scene)
    x_p, vol_p, material_p, body_p = _material_points(scene)
    overburden = (far_field_overburden(scene, x_p, material_p) if scene.initial_state == "k0_far_field"
                  else staged_overburden(scene, x_p, material_p, body_p))
    x_t, load_parts, gauge_parts, sensor_idx = _tracers(scene)
    n_t = len(x_t)
    load_dir, load_times, load_values = _load_tables(load_parts, n_t)
    gauge_w = _gauge_weights(gauge_parts, n_t)
    if scene.axisymmetric:  # per radian: a point's volume area x r, a load's force on its annulus (x r)
        vol_p = vol_p * x_p[:, 0]
        load_dir = load_dir * x_t[None, :, 0:1]

    schedule = scene.step_schedule
    static_fields = _static_fields(scene, spec, len(x_p), schedule)
    static_fields["open_walls"] = _open_walls(scene, spec, x_p, vol_p / x_p[:, 0] if scene.axisymmetric else vol_p)
    arrays = dict(
        x0_p=x_p,
        vol0_p=vol_p,
        overburden_p=overburden,
        free_I=_fixed_mask(scene),
        cell_nodes=spec.cell_nodes(),
        x0_t=x_t,
        load_dir_t=load_dir,
        load_times=load_times,
        load_values=load_values,
        gauge_w=gauge_w,
        sensor_t=np.asarray(sensor_idx, dtype=np.int32),
        material_p=material_p,
        dt_steps=np.zeros(0) if schedule is None else schedule.reshape(-1),
        t_steps=np.zeros(0) if schedule is None else np.cumsum(schedule.reshape(-1)),
    )
    boundary = tuple(c.discretise(scene, spec) for c in contributions(scene))
    activation = _activation_tables(scene, body_p)
    return static_fields, arrays, (boundary, activation)


def _open_walls(scene: Scene, spec: GridSpec, x_p, area_p) -> tuple[bool, bool, bool, bool]:
    """(left, right, bottom, top): the mechanically free, impermeable walls that no material point's
    domain (the square of area `area_p` [m2] about its point x_p [m]) touches at the start (a drained
    wall drains the cells next to it already).  Beyond such a wall
    there is no material, only the space the body may move into: where material reaches the wall's
    cells, its face there is a free surface, drained as a face to an empty cell is
    (`jmpm.solvers.pressure.transmissibilities`), not sealed by the wall; a wall a body rests on
    keeps its `Drainage` (an impermeable plate at the top wall)."""
    half = 0.5 * np.sqrt(np.maximum(area_p, 0.0))
    tol = 1e-6 * spec.h
    x_hi, y_hi = spec.x0 + spec.nx * spec.h, spec.y0 + spec.ny * spec.h
    touches = (np.any(x_p[:, 0] - half <= spec.x0 + tol), np.any(x_p[:, 0] + half >= x_hi - tol),
               np.any(x_p[:, 1] - half <= spec.y0 + tol), np.any(x_p[:, 1] + half >= y_hi - tol))
    drained = drained_tuple(scene.drainage)
    return tuple(bool(getattr(scene.walls, side) == "free" and not touches[k] and not drained[k])
                 for k, side in enumerate(WALLS))


def _jump_coefficients(scene: Scene, h: float) -> dict:
    """The implicit step's pressure-jump stabilisation `Implicit.pressure_jump` x h^2 / M, the
    scale of the Schur complement G^T K^-1 G of the Q1-P0 pair (M the softest material's drained
    constrained modulus); with implicit Newmark the displacement block is K + M_mass / (beta dt^2)
    and the scale h^2 / (M + rho h^2 / (beta dt^2)): the coefficient is divided by 1 + jump_inertia /
    dt^2, jump_inertia = rho h^2 / (beta M) (a resolved dynamic step needs far less).  Both 0 for
    the explicit integrator (its pressure is not the Q1-P0 pair's)."""
    soft = min(scene.materials, key=lambda m: m.constrained_modulus)
    M = soft.constrained_modulus
    if not scene.integrator.implicit:
        return dict(jump_coefficient=0.0, jump_inertia=0.0)
    integrator = scene.integrator
    return dict(jump_coefficient=float(integrator.pressure_jump * h**2 / M),
                jump_inertia=float(soft.rho * h**2 / (integrator.beta * M)) if integrator.dynamic else 0.0)


def discretize(scene: Scene, dtype=None) -> Model:
    """The compiled solver's view of `scene` (host work cached per scene).

    Args:
        scene: the scene.
        dtype: float dtype of the arrays (default float64).
    """
    static_fields, arrays, (boundary, activation) = _discretize_host(scene)
    dtype = dtype or jnp.float64

    conv = {
        k: jnp.asarray(v, dtype=jnp.int32 if v.dtype.kind in "iu" else dtype) for k, v in arrays.items()
    }

    def cast(v):  # a contribution's leaves: integers int32, booleans kept, every other number `dtype`
        kind = np.asarray(v).dtype.kind
        return jnp.asarray(v, dtype=jnp.int32 if kind in "iu" else jnp.bool_ if kind == "b" else dtype)

    if activation is not None:
        activation = Activation(**{k: cast(v) for k, v in activation.items()})
    return Model(**static_fields, **conv, boundary=tuple(jax.tree_util.tree_map(cast, c) for c in boundary),
                 activation=activation)


def radii(model: Model, x_p):
    """(n_p,) the radius r = x [m] of points at x_p (n_p, 2) [m] in an axisymmetric model (the
    weight of every per-radian quantity); None in plane strain."""
    return x_p[:, 0] if model.axisymmetric else None


def gimp_volumes(model: Model, x_p, vol_p):
    """(initial, current) in-plane areas [m2] of the points, (n_p,) each, that their GIMP domains
    are built from (`jmpm.kernels.shape.support`): `Model.vol0_p` and vol_p themselves in plane
    strain; in axisymmetry the per-radian volumes [m3/rad] divided by the point's initial and
    current radius r [m] (the domain is integrated with the point's own radius as its weight)."""
    if not model.axisymmetric:
        return model.vol0_p, vol_p
    return model.vol0_p / model.x0_p[:, 0], vol_p / x_p[:, 0]


def activation_weights(model: Model, t):
    """(n_p,) the activation weight of each material point at time t [s] (`jmpm.problem.stages`:
    0 inactive, 1 in place, between while its stage ramps), or None for a scene without stages."""
    a = model.activation
    if a is None:
        return None
    return table_at(a.times, a.values, jnp.asarray(t, a.times.dtype))[a.body_p]


def presence(w_p):
    """(n_p,) 1 where a point's body is in place (activation weight > 0: from its stage's start, until
    its removal has ended), else 0; None for a scene without stages.  A placed body's mass and pore
    space are there from the start of its stage, its weight and stiffness ramp in with w_p."""
    return None if w_p is None else (w_p > 0).astype(w_p.dtype)


def with_weights(x, w_p):
    """x (n_p, ...) scaled by the activation weights w_p (n_p,) along its first axis; x itself where
    w_p is None (no stages) or x is None."""
    if w_p is None or x is None:
        return x
    return x * w_p.reshape(w_p.shape + (1,) * (x.ndim - 1))


def per_particle(params: Params, model: Model) -> Params:
    """The parameter values of each particle's material, fields (n_p,), for a layered model (resolved
    `params` hold (n_materials,) arrays); the resolved scalars otherwise.  The fluid's Kf and rho_w
    stay scalars."""
    if not model.layered:
        return params
    return Params._of({n: (v if n in Params.FLUID else v[model.material_p]) for n, v in params.items().items()})


def material_values(params: Params, model: Model, m: int) -> Params:
    """The resolved values of material m (scalars)."""
    if not model.layered:
        return params
    return Params._of({n: (v if n in Params.FLUID else v[m]) for n, v in params.items().items()})
