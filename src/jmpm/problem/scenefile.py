"""Scene files in TOML (read with the standard library's tomllib; written by `dump_scene`).

Every part of a `jmpm.Scene` has a key; units are those of the package (m, s, kPa, Mg/m3, m/s).
Example (the built-in scenes are in examples/*.toml)::

    name = "levee"
    dt = "auto"                  # s, or "auto"
    t_end = 1000.0               # s
    output_interval = 10.0       # s
    points_per_cell = 2
    gravity = false
    # water_table = 4.0          # m, y of the phreatic surface (with gravity; default: above the ground)
    sensors = [[0.0, 7.0], [0.0, 4.0]]          # m

    # shape_functions = "gimp"   # gimp | linear
    # anti_locking = "bbar"      # none | bbar
    # geometry = "axisymmetric"  # plane_strain | axisymmetric (x = radius r >= 0; per radian: kN/rad, m3/s/rad)

    [integrator]                 # optional: jmpm.Explicit (kind = "explicit", the default) or
    kind = "implicit"            # jmpm.Implicit; every other key optional, named as the fields
    scheme = "bdf2"
    [integrator.newton]          # jmpm.Newton
    tol = 1e-8
    linear = "auto"              # auto | direct | gmres, or a table [integrator.newton.linear]
    [integrator.steps]           # jmpm.Uniform (kind = "uniform", the default) or jmpm.Graded
    kind = "graded"
    growth = 1.3

    [pressure_solver]            # optional: jmpm.CG (the explicit step's pressure solve)
    tol = 1e-6
    preconditioner = "auto"      # auto | jacobi | multigrid, or a table [pressure_solver.preconditioner]

    [adjoint]                    # optional: jmpm.Checkpoint (reverse mode)
    plan = "auto"                # auto | steps | frames

    [output]                     # optional: jmpm.OutputOptions
    save_fields = true

    [grid]
    cell_size = 0.5              # m
    shape = [50, 20]             # cells (nx, ny)
    origin = [0.0, 0.0]          # m

    [[bodies]]
    rectangle = [0.0, 0.0, 25.0, 5.0]           # x0, y0, x1, y1 [m]
    [[bodies]]
    polygon = [[0.0, 5.0], [10.0, 5.0], [2.0, 9.0], [0.0, 9.0]]   # m
    [bodies.material]            # optional: this body's own material (a layer; keys as [material])
    E = 20000.0
    # name = "lift 1"            # optional: the label [[stages]] place or remove the body by

    [material]                   # E kPa, nu -, rho Mg/m3, k m/s, porosity -, Kf kPa, rho_w Mg/m3
    E = 4350.0
    # model = "mohr_coulomb"     # elasto-plastic: cohesion kPa, friction_angle deg, dilation_angle deg,
    # cohesion = 10.0            # tension_cutoff kPa (optional); the default model is "linear_elastic";
    #                            # model = "cam_clay": lambda_, kappa, M, OCR, preconsolidation kPa
    #                            # (model: any registered law's name, its keys those it declares:
    #                            # jmpm.laws.registry)

    [walls]                      # fixed | roller | free
    left = "roller"
    [drainage]                   # true = drained
    top = true

    [[loads]]                    # pressure on the top surface over x0..x1 [m]
    x0 = 0.0
    x1 = 2.0
    ramp = { q = 30.0, t_ramp = 100.0 }          # or step = { q = 50.0 }, or table = { times = [..], values = [..] }

    [[gauges]]
    name = "crest"
    x0 = 0.0
    x1 = 2.0

    [[footings]]                 # rigid strip on the surface over x0..x1 [m], pushed down at velocity m/s
    x0 = 0.0
    x1 = 0.5
    velocity = 0.01              # or ramp = { q = 0.01, t_ramp = 1.0 } (m/s), table = {...}
    rough = false
    # force = 50.0               # instead: force control [kN/m]; or control = "force" with step/ramp/table

    [[rigid_bodies]]             # jmpm.RigidBody: a polygonal rigid body in contact with the soil
    name = "cone"
    polygon = [[0.0, 5.0], [0.2, 5.3], [0.2, 6.0], [-0.1, 6.0], [-0.1, 5.0]]   # its outline at t = 0 [m]
    velocity = [0.0, -0.02]      # [vx, vy] m/s, y up; each a number or { step = .. } / { ramp = .. } / { table = .. }
    rough = false

    [cell_pressure]              # jmpm.CellPressure: a triaxial cell's pressure on the soil's whole surface
    pressure = 100.0             # kPa (or step / ramp / table = {...}); the sample starts consolidated under it
    membrane = true              # its free surface impermeable (drains through drained walls and footings)

    [[stages]]                   # staged construction (jmpm.Stage): bodies placed or removed by name
    start = 0.0                  # s
    duration = 864000.0          # s, the ramp of their weight
    activate = ["lift 1"]        # or deactivate = [...] (an excavation); a name or a list of names
    name = "first lift"

A table of a component has the component's fields as keys and, where the field takes more than
one kind of component, ``kind`` (the component's `kind`: "explicit", "implicit", "graded", ...);
a field that takes a component is a nested table, or the kind's name for its defaults
(``linear = "gmres"``).  Errors name the file, the key and what was expected, as `ConfigError`.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from typing import NamedTuple

from jmpm.boundary.cell_pressure import CellPressure
from jmpm.boundary.rigid_body import RigidBody
from jmpm.kernels.grid import WALLS
from jmpm.laws.registry import LAWS, declaration, law_name, material_class, ordered, owners, parameter_names, parameters_of
from jmpm.problem.scene import (
    ConfigError,
    Drainage,
    Grid,
    Polygon,
    Ramp,
    Rectangle,
    RigidFooting,
    Scene,
    SettlementGauge,
    Stage,
    Step,
    SurfaceLoad,
    Table,
    Walls,
)

_TOP = {
    "name": (str, "a label"),
    "dt": ((int, float, str), "time step in s, or \"auto\""),
    "t_end": ((int, float), "end time in s"),
    "output_interval": ((int, float), "time between frames in s"),
    "points_per_cell": (int, "an integer 1..8"),
    "gravity": (bool, "true or false"),
    "water": (bool, "true (saturated) or false (dry)"),
    "g": ((int, float), "m/s2"),
    "water_table": ((int, float), "y of the phreatic surface in m"),
    "initial_state": (str, "\"k0\", \"k0_far_field\" or \"settled\""),
    "sensors": (list, "a list of [x, y] points in m"),
    "shape_functions": (str, "\"gimp\" or \"linear\""),
    "anti_locking": (str, "\"none\" or \"bbar\""),
    "geometry": (str, "\"plane_strain\" or \"axisymmetric\" (x the radius r >= 0; forces in kN/rad)"),
    "integrator": ((dict, str), "a table [integrator] (kind = \"explicit\" or \"implicit\")"),
    "pressure_solver": ((dict, str), "a table [pressure_solver]"),
    "adjoint": ((dict, str), "a table [adjoint]"),
    "output": ((dict, str), "a table [output]"),
    "grid": (dict, "a table"),
    "bodies": (list, "an array of tables [[bodies]]"),
    "material": (dict, "a table"),
    "walls": (dict, "a table"),
    "drainage": (dict, "a table"),
    "loads": (list, "an array of tables [[loads]]"),
    "gauges": (list, "an array of tables [[gauges]]"),
    "footings": (list, "an array of tables [[footings]]"),
    "rigid_bodies": (list, "an array of tables [[rigid_bodies]]"),
    "cell_pressure": (dict, "a table [cell_pressure]"),
    "stages": (list, "an array of tables [[stages]]"),
}
_GRID = {"cell_size": ((int, float), "m"), "shape": (list, "[nx, ny] cells"), "origin": (list, "[x0, y0] in m")}
def _material_schema() -> dict:
    """The keys of a [material] table: ``model`` (a registered law's name) and every parameter a
    registered law declares (a number, in the unit of its declaration)."""
    schema = {"model": (str, " or ".join(f'"{n}"' for n in LAWS))}
    for n in parameter_names():
        decl = declaration(n)
        schema[n] = ((int, float), decl.unit if decl is not None else "a number")
    return schema


_WALLS = {s: (str, "\"fixed\", \"roller\" or \"free\"") for s in WALLS}
_DRAINAGE = {s: (bool, "true (drained) or false (impermeable)") for s in WALLS}
_BODY = {"rectangle": (list, "[x0, y0, x1, y1] in m"), "polygon": (list, "[[x, y], ...] in m"),
         "material": (dict, "a table [bodies.material] (keys as [material])"),
         "name": (str, "a label that [[stages]] activate or deactivate the body by")}
_STAGE = {"start": ((int, float), "a time in s >= 0 (when the stage begins)"),
          "duration": ((int, float), "a time in s > 0 (how long its bodies' weight ramps in or out)"),
          "activate": ((list, str), "a body name or a list of body names (bodies.name) to place"),
          "deactivate": ((list, str), "a body name or a list of body names (bodies.name) to remove"),
          "name": (str, "a label")}
_LOAD = {"x0": ((int, float), "m"), "x1": ((int, float), "m"), "step": (dict, "{ q = kPa }"),
         "ramp": (dict, "{ q = kPa, t_ramp = s }"), "table": (dict, "{ times = [s], values = [kPa] }")}
_GAUGE = {"name": (str, "a label"), "x0": ((int, float), "m"), "x1": ((int, float), "m")}


_FOOTING = {"name": (str, "a label"), "x0": ((int, float), "m"), "x1": ((int, float), "m"),
            "velocity": ((int, float), "m/s, positive downward"), "step": (dict, "{ q = m/s }"),
            "ramp": (dict, "{ q = m/s, t_ramp = s }"), "table": (dict, "{ times = [s], values = [m/s] }"),
            "rough": (bool, "true or false"), "force": ((int, float), "kN/m, compression positive (force control)"),
            "control": (str, "\"velocity\" (step/ramp/table in m/s, the default) or \"force\" (in kN/m)"),
            "drained": (bool, "true (its base drains) or false (impermeable, the default)")}

_RIGID_BODY = {"name": (str, "a label"), "polygon": (list, "[[x, y], ...]: the outline at t = 0 in m"),
               "velocity": (list, "[vx, vy] in m/s (y up), each a number or an inline table { step = {...} }, "
                                  "{ ramp = {...} } or { table = {...} } (their keys as a footing's)"),
               "rough": (bool, "true or false"),
               "drained": (bool, "true (water passes through it) or false (impermeable, the default)"),
               "sensors": (list, "[[x, y], ...]: pore-pressure sensors on its outline at t = 0 in m")}

_CELL_PRESSURE = {"name": (str, "a label"), "pressure": ((int, float), "kPa, compression positive (held from t = 0)"),
                  "step": (dict, "{ q = kPa }"), "ramp": (dict, "{ q = kPa, t_ramp = s }"),
                  "table": (dict, "{ times = [s], values = [kPa] }"),
                  "membrane": (bool, "true (the free surface impermeable, the default) or false")}

_TIME_FUNCTION_KEYS = {"step": ("q",), "ramp": ("q", "t_ramp"), "table": ("times", "values")}


def _time_function(where: str, kind: str, spec: dict):
    """A Step, Ramp or Table from its inline table in a scene file (``ramp = { q = 10, t_ramp = 5 }``);
    an unknown or missing key is refused naming the table, the key and the valid keys."""
    valid = _TIME_FUNCTION_KEYS[kind]
    for key in spec:
        if key not in valid:
            raise ConfigError(f"unknown key '{key}' in {where}.{kind}; expected {', '.join(valid)}")
    missing = [key for key in valid if key not in spec]
    if missing:
        raise ConfigError(f"{where}.{kind} needs {', '.join(missing)} (keys: {', '.join(valid)})")
    try:
        if kind == "table":
            return Table(tuple(spec["times"]), tuple(spec["values"]))
        return {"step": Step, "ramp": Ramp}[kind](**spec)
    except TypeError as e:
        raise ConfigError(f"{where}.{kind}: {e}") from None


def _material(values: dict, where: str = "material"):
    """A material table: the material of the law named by ``model`` (`jmpm.laws.registry`;
    "linear_elastic", `Material`, is the default) with the table's values."""
    values = dict(values)
    model = values.pop("model", "linear_elastic")
    try:
        cls = material_class(model)
    except ConfigError as e:
        raise ConfigError(f"{where}.{e}") from None
    own = {n for n, _ in parameters_of(cls)}
    for key in values:
        if key not in own:
            others = [o for o in owners(key) if o != model]
            need = f'needs model = "{others[0]}"' if others else f'is not a parameter of model = "{model}"'
            raise ConfigError(f"{where}.{key} {need}")
    try:
        return cls(**values)
    except ConfigError as e:
        raise ConfigError(str(e).replace("material.", f"{where}.", 1)) from None


def _check(where: str, table: dict, schema: dict, origin: str) -> dict:
    if not isinstance(table, dict):
        raise ConfigError(f"{origin}: {where} must be a table")
    for key, value in table.items():
        if not where and key not in schema and key in _RENAMED:
            raise ConfigError(f"{origin}: {_RENAMED[key]}")
        if key not in schema:
            raise ConfigError(f"{origin}: unknown key '{where + '.' if where else ''}{key}'; "
                              f"expected one of {', '.join(sorted(schema))}")
        types, what = schema[key]
        bad = not isinstance(value, types) or (isinstance(value, bool) and bool not in
                                               (types if isinstance(types, tuple) else (types,)))
        if bad:
            raise ConfigError(f"{origin}: {where + '.' if where else ''}{key} must be {what}, got {value!r}")
    return table


# keys of the scene files of version 0.1, with where their settings went
_RENAMED = {
    "solver": "[solver] is split into the tables of the scene's components: [integrator] (beta, gamma, flip, "
              "damping, safety, unroll; implicit: kind = \"implicit\", scheme, dynamics, [integrator.newton], "
              "[integrator.steps]), [pressure_solver] (tol, maxiter, preconditioner), [adjoint] (plan, memory_mib), "
              "and shape_functions, anti_locking at the top (the scene-file docs, jmpm.problem.scenefile)",
    "time_integration": "time_integration is [integrator] kind = \"explicit\" or \"implicit\"",
    **{k: f"{k} belongs to the table [integrator]" for k in ("beta", "gamma", "flip")},
    "cg_tol": "cg_tol is tol in the table [pressure_solver]",
    "cg_maxiter": "cg_maxiter is maxiter in the table [pressure_solver]",
    "preconditioner": "preconditioner belongs to the table [pressure_solver]",
    "save_fields": "save_fields belongs to the table [output]",
}


def _component(where: str, table, kinds: tuple):
    """The component of TOML table `table` at `where`: ``kind`` picks one of the types `kinds` (the
    first where it is missing), the other keys are its fields; a field that takes components
    (the type's `parts`) may be a nested table.  A string is passed on as it is (a kind's name, for
    its defaults; the component's field checks it)."""
    if isinstance(table, str):
        return table
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table")
    by_kind = {k.kind: k for k in kinds}
    kind = table.get("kind", kinds[0].kind)
    if kind not in by_kind:
        raise ConfigError(f"{where}.kind must be one of {', '.join(repr(k) for k in by_kind)}, got {kind!r}")
    cls = by_kind[kind]
    names = [f.name for f in dataclasses.fields(cls)]
    values = {}
    for key, value in table.items():
        if key == "kind":
            continue
        if key not in names:
            raise ConfigError(f"unknown key '{where}.{key}' for {cls.__name__}; expected one of "
                              f"{', '.join(['kind'] + names if len(kinds) > 1 else names)}")
        if key in cls.parts and isinstance(value, dict):
            value = _component(f"{where}.{key}", value, cls.parts[key][0])
        values[key] = value
    try:
        return cls(**values)
    except ConfigError as e:
        raise ConfigError(f"[{where}] {e}") from None


def _component_lines(where: str, obj, kinds: tuple) -> list[str]:
    """The TOML table of component `obj` at `where` (its `kind` where `kinds` has several), nested
    components as sub-tables after its own keys (TOML keeps a table's keys before its sub-tables)."""
    lines = ["", f"[{where}]"] + ([f"kind = {_fmt(obj.kind)}"] if len(kinds) > 1 else [])
    nested = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.name in obj.parts and not isinstance(value, str):
            nested += _component_lines(f"{where}.{f.name}", value, obj.parts[f.name][0])
        elif value is not None:
            lines.append(f"{f.name} = {_fmt(value)}")
    return lines + nested


def load_scene(path) -> Scene:
    """Read and validate a TOML scene file.

    Raises:
        ConfigError: unreadable file, TOML syntax, unknown key, wrong type, or any value the
            scene rejects (the message names the file and the field).
    """
    origin = str(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except OSError as e:
        raise ConfigError(f"{origin}: cannot read the scene file ({e.strerror or e})") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{origin}: not valid TOML ({e})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{origin}: not a TOML scene file (not UTF-8 text: a binary file?)") from None
    return scene_from_dict(data, origin)


def scene_from_text(text: str, origin: str = "<scene>") -> Scene:
    """Parse and validate the TOML text of a scene (as `dump_scene` writes it)."""
    if not isinstance(text, str):
        raise ConfigError(f"{origin}: the scene must be TOML text")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{origin}: not valid TOML ({e})") from None
    return scene_from_dict(data, origin)


def scene_from_dict(data: dict, origin: str = "<scene>") -> Scene:
    """Build a `Scene` from the parsed TOML structure (see the module docstring)."""
    _check("", data, _TOP, origin)
    for key in ("grid", "bodies"):
        if key not in data:
            raise ConfigError(f"{origin}: missing [{key}]")
    try:
        g = _check("grid", data["grid"], _GRID, origin)
        if "cell_size" not in g or "shape" not in g:
            raise ConfigError("grid needs cell_size (m) and shape ([nx, ny])")
        grid = Grid(cell_size=g["cell_size"], shape=tuple(g["shape"]), origin=tuple(g.get("origin", (0.0, 0.0))))
        bodies = []
        for i, b in enumerate(data["bodies"]):
            _check(f"bodies[{i}]", b, _BODY, origin)
            if len([k for k in b if k not in ("material", "name")]) != 1:
                raise ConfigError(f"bodies[{i}] needs exactly one of rectangle, polygon")
            own = None
            if "material" in b:
                own = _material(_check(f"bodies[{i}].material", b["material"], _material_schema(), origin),
                                f"bodies[{i}].material")
            if "rectangle" in b:
                r = b["rectangle"]
                if len(r) != 4:
                    raise ConfigError(f"bodies[{i}].rectangle must be [x0, y0, x1, y1] in m")
                bodies.append(Rectangle(*r, material=own, name=b.get("name", "")))
            else:
                bodies.append(Polygon(b["polygon"], material=own, name=b.get("name", "")))
        material = _material(_check("material", data.get("material", {}), _material_schema(), origin))
        walls = Walls(**_check("walls", data.get("walls", {}), _WALLS, origin))
        drainage = Drainage(**_check("drainage", data.get("drainage", {}), _DRAINAGE, origin))
        loads = []
        for i, ld in enumerate(data.get("loads", [])):
            _check(f"loads[{i}]", ld, _LOAD, origin)
            kinds = [k for k in ("step", "ramp", "table") if k in ld]
            if len(kinds) != 1 or "x0" not in ld or "x1" not in ld:
                raise ConfigError(f"loads[{i}] needs x0, x1 (m) and exactly one of step, ramp, table")
            loads.append(SurfaceLoad(ld["x0"], ld["x1"], _time_function(f"loads[{i}]", kinds[0], ld[kinds[0]])))
        gauges = []
        for i, gg in enumerate(data.get("gauges", [])):
            _check(f"gauges[{i}]", gg, _GAUGE, origin)
            if "x0" not in gg:
                raise ConfigError(f"gauges[{i}] needs x0 (m)")
            gauges.append(SettlementGauge(gg["x0"], gg.get("x1"), gg.get("name", "")))
        footings = []
        for i, ft in enumerate(data.get("footings", [])):
            _check(f"footings[{i}]", ft, _FOOTING, origin)
            kinds = [k for k in ("velocity", "force", "step", "ramp", "table") if k in ft]
            if len(kinds) != 1 or "x0" not in ft or "x1" not in ft:
                raise ConfigError(f"footings[{i}] needs x0, x1 (m) and exactly one of velocity (m/s), force (kN/m), "
                                  "step, ramp, table")
            control = ft.get("control", "force" if kinds[0] == "force" else "velocity")
            if control not in ("velocity", "force") or (kinds[0] in ("velocity", "force") and control != kinds[0]):
                raise ConfigError(f"footings[{i}].control must be \"velocity\" or \"force\" (and match a "
                                  f"velocity/force key), got {control!r}")
            v = ft[kinds[0]] if kinds[0] in ("velocity", "force") else _time_function(f"footings[{i}]", kinds[0],
                                                                                      ft[kinds[0]])
            footings.append(RigidFooting(ft["x0"], ft["x1"], rough=ft.get("rough", False), name=ft.get("name", ""),
                                         drained=ft.get("drained", False), **{control: v}))
        kw = {k: data[k] for k in _TOP if k in data and k not in
              ("grid", "bodies", "material", "walls", "drainage", "loads", "gauges", "sensors", "footings", "stages",
               "rigid_bodies", "cell_pressure") and k not in Scene.parts}
        boundary = tuple(_rigid_body(i, rb, origin) for i, rb in enumerate(data.get("rigid_bodies", ())))
        if "cell_pressure" in data:
            boundary += (_cell_pressure(data["cell_pressure"], origin),)
        if boundary:
            kw["boundary"] = boundary
        if "stages" in data:
            kw["stages"] = _stages(data["stages"], origin)
        for key, (kinds, _) in Scene.parts.items():
            if key in data:
                kw[key] = _component(key, data[key], kinds)
        sensors = data.get("sensors", [])
        return Scene(grid=grid, bodies=tuple(bodies), material=material, walls=walls, drainage=drainage,
                     loads=tuple(loads), gauges=tuple(gauges), sensors=sensors, footings=tuple(footings), **kw)
    except ConfigError as e:
        msg = str(e)
        raise ConfigError(msg if msg.startswith(origin) else f"{origin}: {msg}") from None


def _rigid_body(i: int, table: dict, origin: str) -> RigidBody:
    """A [[rigid_bodies]] table as a `RigidBody`: ``polygon`` its outline, ``velocity`` [vx, vy] with
    each component a number [m/s] or an inline table ``{ step = {...} }``, ``{ ramp = {...} }`` or
    ``{ table = {...} }`` (a time function, as a footing's)."""
    where = f"rigid_bodies[{i}]"
    _check(where, table, _RIGID_BODY, origin)
    if "polygon" not in table or "velocity" not in table:
        raise ConfigError(f"{where} needs polygon ([[x, y], ...] in m) and velocity ([vx, vy] in m/s)")
    velocity = table["velocity"]
    if len(velocity) != 2:
        raise ConfigError(f"{where}.velocity must be [vx, vy] in m/s, got {velocity!r}")
    components = []
    for axis, v in zip("xy", velocity):
        if isinstance(v, dict):
            if len(v) != 1 or next(iter(v)) not in _TIME_FUNCTION_KEYS:
                raise ConfigError(f"{where}.velocity's {axis} component must be a number (m/s) or an inline table "
                                  f"with one of step, ramp, table, got {v!r}")
            kind = next(iter(v))
            v = _time_function(f"{where}.velocity", kind, v[kind])
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{where}.velocity's {axis} component must be a number (m/s) or an inline table "
                              f"step, ramp or table, got {v!r}")
        components.append(v)
    return RigidBody(Polygon(table["polygon"]), velocity=tuple(components), rough=table.get("rough", False),
                     drained=table.get("drained", False), sensors=tuple(table.get("sensors", ())),
                     name=table.get("name", "rigid_body"))


def _cell_pressure(table: dict, origin: str) -> CellPressure:
    """The [cell_pressure] table as a `CellPressure`: exactly one of ``pressure`` [kPa] or a time function
    ``step``, ``ramp``, ``table`` of it; ``membrane``; ``name``."""
    _check("cell_pressure", table, _CELL_PRESSURE, origin)
    kinds = [k for k in ("pressure", "step", "ramp", "table") if k in table]
    if len(kinds) != 1:
        raise ConfigError("cell_pressure needs exactly one of pressure (kPa), step, ramp, table")
    p = table["pressure"] if kinds[0] == "pressure" else _time_function("cell_pressure", kinds[0], table[kinds[0]])
    return CellPressure(p, membrane=table.get("membrane", True), name=table.get("name", "cell"))


def _velocity_text(q) -> str:
    """A rigid body's velocity component as its scene file writes it: a number for a constant (a
    `Step`), else the inline table of its time function."""
    if isinstance(q, Step):
        return _fmt(float(q.q))
    return "{ " + _time_function_line(q) + " }"


def _stages(tables: list, origin: str) -> tuple:
    """The [[stages]] of a scene file as `Stage`s (their names checked against the bodies' by `Scene`:
    its message names the stage, ``stages[i].activate``)."""
    stages = []
    for i, st in enumerate(tables):
        _check(f"stages[{i}]", st, _STAGE, origin)
        missing = [k for k in ("start", "duration") if k not in st]
        if missing:
            raise ConfigError(f"stages[{i}] needs {' and '.join(missing)} (s): e.g. start = 0.0, duration = 86400.0")
        try:
            stages.append(Stage(**st))
        except ConfigError as e:
            raise ConfigError(str(e).replace("stage.", f"stages[{i}].", 1) if str(e).startswith("stage.")
                              else f"stages[{i}]: {e}") from None
    return tuple(stages)


def _fmt(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def dump_scene(scene: Scene) -> str:
    """The TOML text of a scene (`load_scene` reads it back to an equal scene).  Of the contributions
    of `Scene.boundary`, the rigid bodies ([[rigid_bodies]]) and a cell pressure ([cell_pressure]) are
    written; the others are Python objects a scene file cannot name: they are not in the text."""
    lines = ["# jmpm scene file (units: m, s, kPa, Mg/m3, m/s)", f"name = {_fmt(scene.name)}"]
    for k in ("dt", "t_end", "output_interval", "points_per_cell", "gravity", "water", "g"):
        lines.append(f"{k} = {_fmt(getattr(scene, k))}")
    if scene.water_table is not None:
        lines.append(f"water_table = {_fmt(scene.water_table)}")
    if scene.initial_state != "k0":
        lines.append(f"initial_state = {_fmt(scene.initial_state)}")
    lines.append(f"sensors = {_fmt([list(s) for s in scene.sensors])}")
    lines += [f"{k} = {_fmt(getattr(scene, k))}" for k in ("shape_functions", "anti_locking")]
    if scene.geometry != "plane_strain":
        lines.append(f"geometry = {_fmt(scene.geometry)}")
    for key, (kinds, _) in Scene.parts.items():
        lines += _component_lines(key, getattr(scene, key), kinds)
    gr = scene.grid
    lines += ["", "[grid]", f"cell_size = {_fmt(gr.cell_size)}", f"shape = {_fmt(list(gr.shape))}",
              f"origin = {_fmt(list(gr.origin))}"]
    for b in scene.bodies:
        lines += ["", "[[bodies]]"]
        if isinstance(b, Rectangle):
            lines.append(f"rectangle = {_fmt([b.x0, b.y0, b.x1, b.y1])}")
        else:
            lines.append(f"polygon = {_fmt([list(p) for p in b.vertices])}")
        if b.name:
            lines.append(f"name = {_fmt(b.name)}")
        if b.material is not None:
            lines += ["[bodies.material]"] + _material_lines(b.material)
    lines += ["", "[material]"] + _material_lines(scene.material)
    lines += ["", "[walls]"] + [f"{k} = {_fmt(getattr(scene.walls, k))}" for k in _WALLS]
    lines += ["", "[drainage]"] + [f"{k} = {_fmt(getattr(scene.drainage, k))}" for k in _DRAINAGE]
    for ld in scene.loads:
        lines += ["", "[[loads]]", f"x0 = {_fmt(ld.x0)}", f"x1 = {_fmt(ld.x1)}"]
        lines.append(_time_function_line(ld.q))
    for gg in scene.gauges:
        lines += ["", "[[gauges]]", f"name = {_fmt(gg.name)}", f"x0 = {_fmt(gg.x0)}", f"x1 = {_fmt(gg.x1)}"]
    for ft in scene.footings:
        lines += ["", "[[footings]]", f"name = {_fmt(ft.name)}", f"x0 = {_fmt(ft.x0)}", f"x1 = {_fmt(ft.x1)}",
                  f"rough = {_fmt(ft.rough)}", f"drained = {_fmt(ft.drained)}",
                  f"control = {_fmt('force' if ft.force_controlled else 'velocity')}", _time_function_line(ft.program)]
    for rb in (c for c in scene.boundary if isinstance(c, RigidBody)):
        lines += ["", "[[rigid_bodies]]", f"name = {_fmt(rb.name)}",
                  f"polygon = {_fmt([list(p) for p in rb.outline.vertices])}",
                  f"velocity = [{', '.join(_velocity_text(q) for q in rb.velocity)}]", f"rough = {_fmt(rb.rough)}",
                  f"drained = {_fmt(rb.drained)}"] + ([f"sensors = {_fmt([list(p) for p in rb.sensors])}"] if rb.sensors else [])
    for cp in (c for c in scene.boundary if isinstance(c, CellPressure)):
        lines += ["", "[cell_pressure]", f"name = {_fmt(cp.name)}", _time_function_line(cp.pressure),
                  f"membrane = {_fmt(cp.membrane)}"]
    for st in scene.stages:
        lines += ["", "[[stages]]", f"start = {_fmt(st.start)}", f"duration = {_fmt(st.duration)}"]
        lines += [f"{k} = {_fmt(list(getattr(st, k)))}" for k in ("activate", "deactivate") if getattr(st, k)]
        lines += [f"name = {_fmt(st.name)}"] if st.name else []
    return "\n".join(lines) + "\n"


def _material_lines(mat) -> list[str]:
    """The lines of a [material] table: ``model`` (but for the default "linear_elastic") and the
    material's parameters that are set, in the registry's order (an unset one whose None is inf,
    `jmpm.laws.registry.Parameter.infinite`, as inf)."""
    name = law_name(mat)
    lines = [f"model = {_fmt(name)}"] if name not in (None, "linear_elastic") else []
    decls = dict(parameters_of(type(mat)))
    values = {k: math.inf if v is None and decls[k].infinite else v for k, v in mat.values().items()}
    return lines + [f"{k} = {_fmt(values[k])}" for k in ordered(values) if values[k] is not None]


def _time_function_line(q) -> str:
    if isinstance(q, Step):
        return f"step = {{ q = {_fmt(float(q.q))} }}"
    if isinstance(q, Ramp):
        return f"ramp = {{ q = {_fmt(float(q.q))}, t_ramp = {_fmt(float(q.t_ramp))} }}"
    return f"table = {{ times = {_fmt(list(q.times))}, values = {_fmt(list(q.values))} }}"


# ----------------------------------------------------------------------------------------------
# The schema as rows (the scene-file reference of the docs is rendered from them)
# ----------------------------------------------------------------------------------------------


class SchemaRow(NamedTuple):
    """One key a scene file may give: `table` its table's path ("" at the top level, "grid",
    "bodies.material", "loads.ramp" for the inline table ``ramp = {...}`` of a load,
    "integrator.newton", ...), `kind` the component kind the table is read as where it is a
    component's table ("" elsewhere), `key`, its TOML `type`, its `meaning` (with the unit), its
    `default` ("required" where the loader needs it, "" where there is none to state) and its
    `bounds` (where the code declares them: the laws' parameters, the choices of a string)."""

    table: str
    kind: str
    key: str
    type: str
    meaning: str
    default: str
    bounds: str


_TYPE_NAMES = {str: "string", int: "integer", float: "number", bool: "boolean", list: "array", dict: "table"}


def _type_text(types) -> str:
    types = types if isinstance(types, tuple) else (types,)
    if set(types) >= {int, float}:
        types = tuple(t for t in types if t is not int)
    return " or ".join(_TYPE_NAMES[t] for t in types)


def _value_text(value) -> str:
    """A default as TOML writes it ("unset" for None, a component by its kind)."""
    if value is None:
        return "unset"
    if isinstance(value, (Step, Ramp, Table)):
        return _time_function_line(value).split(" = ", 1)[1]
    if hasattr(value, "kind") and dataclasses.is_dataclass(value):
        return _fmt(value.kind)
    if dataclasses.is_dataclass(value):
        return "the table's defaults"
    return _fmt(list(value) if isinstance(value, tuple) else value)


def _field_defaults(cls) -> dict:
    """{field name: default text} of a dataclass ("required" for a field without a default)."""
    out = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            out[f.name] = _value_text(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = _value_text(f.default_factory())
        else:
            out[f.name] = "required"
    return out


def _docstring_args(cls) -> dict:
    """{name: text} of the ``Args:`` section of a class's Google-style docstring (``a, b: text``
    gives both names the text)."""
    lines = (cls.__doc__ or "").splitlines()
    out, names, indent = {}, None, None
    for i, line in enumerate(lines):
        if line.strip() == "Args:":
            start = i + 1
            break
    else:
        return out
    for line in lines[start:]:
        if not line.strip():
            break
        depth = len(line) - len(line.lstrip())
        indent = depth if indent is None else indent
        if depth == indent and ":" in line:
            head, text = line.strip().split(":", 1)
            names = [n.strip() for n in head.split(",")]
            for n in names:
                out[n] = text.strip()
        elif depth > indent and names:
            for n in names:
                out[n] += " " + line.strip()
        else:
            break
    return out


def _rows(table: str, schema: dict, cls=None, defaults: dict | None = None) -> list[SchemaRow]:
    """The rows of a table validated against `schema` (key -> (types, what)), defaults from the
    dataclass `cls`'s fields of the same names, or from `defaults`."""
    known = dict(_field_defaults(cls)) if cls is not None else {}
    known.update(defaults or {})
    doc = _docstring_args(cls) if cls is not None else {}
    rows = []
    for key, (types, what) in schema.items():
        # the meaning is the field's docstring text where it has one; what the loader expects is then
        # the value's bounds (unless it only restates the type)
        meaning = doc.get(key) or what
        said = not doc.get(key) or what.startswith(("a table", "an array of tables", "true or false", "a label"))
        rows.append(SchemaRow(table, "", key, _type_text(types), meaning, known.get(key, ""), "" if said else what))
    return rows


def _material_rows(table: str) -> list[SchemaRow]:
    """model and every registered law's parameter, with the unit, bounds and default of its
    declaration (a default that differs between laws is given per law)."""
    rows = [SchemaRow(table, "", "model", "string", "the constitutive law (jmpm.laws.registry)",
                      _fmt("linear_elastic"), "one of " + ", ".join(_fmt(n) for n in LAWS))]
    for name in parameter_names():
        decl = declaration(name)
        laws = owners(name)
        defaults = {}
        for law in laws:
            f = {f.name: f for f in dataclasses.fields(LAWS[law].material)}[name]
            defaults.setdefault(_value_text(f.default), []).append(law)
        default = "; ".join(d if len(defaults) == 1 else f"{d} ({', '.join(ls)})" for d, ls in defaults.items())
        unit = "" if decl.unit in ("", "-") else f" [{decl.unit}]"
        models = "every model" if len(laws) == len(LAWS) else "model = " + " or ".join(_fmt(n) for n in laws)
        rows.append(SchemaRow(table, "", name, "number", f"{decl.description}{unit}; {models}", default,
                              decl.bounds_text()))
    return rows


_TIME_FUNCTIONS = {"step": Step, "ramp": Ramp, "table": Table}


def _time_function_rows(table: str, unit: str) -> list[SchemaRow]:
    """The keys of the inline tables step, ramp, table of a load or footing (values in `unit`)."""
    meaning = {"q": f"the value [{unit}]", "t_ramp": "the time at which the ramp reaches q [s]",
               "times": "the times of the points [s], increasing", "values": f"the values at the times [{unit}]"}
    types = {"q": "number", "t_ramp": "number", "times": "array", "values": "array"}
    return [SchemaRow(f"{table}.{kind}", "", key, types[key], meaning[key], "required", "")
            for kind, keys in _TIME_FUNCTION_KEYS.items() for key in keys]


def _component_rows(table: str, kinds: tuple) -> list[SchemaRow]:
    """The rows of a component table and of its nested ones: ``kind`` and the fields of each kind
    (defaults from the fields, meanings from the class's docstring); a field that takes a component
    is a table or a kind's name."""
    rows, nested = [], []
    for cls in kinds:
        doc, defaults = _docstring_args(cls), _field_defaults(cls)
        rows.append(SchemaRow(table, cls.kind, "kind", "string", f"the component `jmpm.{cls.__name__}`",
                              _fmt(kinds[0].kind), "one of " + ", ".join(_fmt(k.kind) for k in kinds)))
        for f in dataclasses.fields(cls):
            if f.name in cls.parts:
                sub, strings = cls.parts[f.name]
                choices = [_fmt(s) for s in strings] + [_fmt(k.kind) for k in sub]
                rows.append(SchemaRow(table, cls.kind, f.name, "table or string", doc.get(f.name, ""),
                                      defaults[f.name], "one of " + ", ".join(choices) + f", or a table [{table}.{f.name}]"))
                if f"{table}.{f.name}" not in {r.table for r in nested}:
                    nested += _component_rows(f"{table}.{f.name}", sub)
            else:
                rows.append(SchemaRow(table, cls.kind, f.name, _annotation_text(f.type), doc.get(f.name, ""),
                                      defaults[f.name], ""))
    return rows + nested


def _annotation_text(annotation) -> str:
    names = {"float": "number", "int": "integer", "str": "string", "bool": "boolean", "None": "unset"}
    parts = [p.strip() for p in str(annotation).split("|")]
    return " or ".join(names.get(p, p) for p in parts if p != "None")


def schema() -> list[SchemaRow]:
    """Every key a scene file may give, as `SchemaRow`s, from the tables the loader checks against
    (`scene_from_dict`) and the fields of the scene's components: the top level, [grid],
    [[bodies]] and [bodies.material], [material], [walls], [drainage], [[loads]] (with their inline
    step, ramp, table), [[gauges]], [[footings]] (likewise), [[rigid_bodies]], [cell_pressure], [[stages]], then the component tables
    ([integrator] and its nested tables, [pressure_solver], [adjoint], [output])."""
    rows = _rows("", _TOP, Scene, {"grid": "required", "bodies": "required"})
    rows += _rows("grid", _GRID, Grid)
    rows += _rows("bodies", _BODY, defaults={"material": "the scene's [material]", "name": '"" (no stage names it)'})
    rows += _material_rows("bodies.material")
    rows += _material_rows("material")
    rows += _rows("walls", _WALLS, Walls)
    rows += _rows("drainage", _DRAINAGE, Drainage)
    rows += _rows("loads", _LOAD, SurfaceLoad)
    rows += _time_function_rows("loads", "kPa")
    rows += _rows("gauges", _GAUGE, SettlementGauge, {"x1": "x0 (a point)"})
    rows += _rows("footings", _FOOTING, RigidFooting, {"control": _fmt("velocity"), "velocity": "0 (held in place)"})
    rows += _time_function_rows("footings", "m/s or kN/m")
    rows += _rows("rigid_bodies", _RIGID_BODY, RigidBody, {"polygon": "required", "velocity": "required"})
    rows += _rows("cell_pressure", _CELL_PRESSURE, CellPressure, {"pressure": "required (or step, ramp, table)"})
    rows += _time_function_rows("cell_pressure", "kPa")
    rows += _rows("stages", _STAGE, Stage)
    for key, (kinds, _) in Scene.parts.items():
        rows += _component_rows(key, kinds)
    return rows


__all__ = ["load_scene", "scene_from_dict", "scene_from_text", "dump_scene", "schema", "SchemaRow"]
