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

    [solver]                     # optional: jmpm.SolverOptions (numerics), every key optional
    cg_tol = 1e-6
    preconditioner = "auto"      # auto | jacobi | multigrid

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

Files of earlier versions, with beta, gamma, flip, cg_tol, cg_maxiter, preconditioner and
save_fields at the top level, are read the same.  Errors name the file, the key and what was
expected, as `ConfigError`.
"""

from __future__ import annotations

import math
import tomllib

from jmpm.kernels.grid import WALLS
from jmpm.laws.registry import LAWS, declaration, law_name, material_class, ordered, owners, parameter_names, parameters_of
from jmpm.problem.options import OUTPUT_KEYS, SOLVER_KEYS, OutputOptions, SolverOptions, split_legacy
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
    "initial_state": (str, "\"k0\" or \"settled\""),
    "time_integration": (str, "\"explicit\" or \"implicit\""),
    "sensors": (list, "a list of [x, y] points in m"),
    "beta": ((int, float), "Newmark beta"),
    "gamma": ((int, float), "Newmark gamma"),
    "flip": ((int, float), "FLIP fraction 0..1"),
    "cg_tol": ((int, float), "relative tolerance"),
    "cg_maxiter": (int, "an integer"),
    "preconditioner": (str, "\"auto\", \"jacobi\" or \"multigrid\""),
    "save_fields": (bool, "true or false"),
    "solver": (dict, "a table [solver]"),
    "output": (dict, "a table [output]"),
    "grid": (dict, "a table"),
    "bodies": (list, "an array of tables [[bodies]]"),
    "material": (dict, "a table"),
    "walls": (dict, "a table"),
    "drainage": (dict, "a table"),
    "loads": (list, "an array of tables [[loads]]"),
    "gauges": (list, "an array of tables [[gauges]]"),
    "footings": (list, "an array of tables [[footings]]"),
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
         "material": (dict, "a table [bodies.material] (keys as [material])")}
_LOAD = {"x0": ((int, float), "m"), "x1": ((int, float), "m"), "step": (dict, "{ q = kPa }"),
         "ramp": (dict, "{ q = kPa, t_ramp = s }"), "table": (dict, "{ times = [s], values = [kPa] }")}
_SOLVER = {
    "integrator": (str, "\"explicit\" or \"implicit\""), "shape_functions": (str, "\"gimp\" or \"linear\""),
    "anti_locking": (str, "\"none\" or \"bbar\""), "beta": ((int, float), "Newmark beta"), "gamma": ((int, float), "Newmark gamma"),
    "flip": ((int, float), "FLIP fraction 0..1"), "cg_tol": ((int, float), "relative tolerance"),
    "cg_maxiter": (int, "an integer"), "preconditioner": (str, "\"auto\", \"jacobi\" or \"multigrid\""),
    "auto_multigrid_cells": (int, "cells"), "multigrid_cycle": (str, "\"W\" or \"V\""),
    "multigrid_sweeps": (int, "an integer"), "multigrid_dense_max": (int, "unknowns"), "unroll": (int, "steps"),
    "unroll_max_points": (int, "material points"), "safety": ((int, float), "fraction of the stability limit"),
    "damping": ((int, float), "local damping 0..1"),
    "checkpoint": (str, "\"auto\", \"steps\" or \"frames\""), "checkpoint_memory_mib": ((int, float), "MiB"),
    "newton_tol": ((int, float), "relative residual"), "newton_maxiter": (int, "iterations"),
    "linear_solver": (str, "\"auto\", \"dense\" or \"sparse\""), "dense_max": (int, "unknowns"),
    "newton_linear": (str, "\"auto\", \"direct\" or \"gmres\""), "gmres_restart": (int, "iterations"),
    "steps_per_consolidation_time": ((int, float), "steps per H^2 / c_v"),
    "implicit_scheme": (str, "\"bdf2\" or \"euler\""),
    "implicit_dynamics": (str, "\"quasi_static\" or \"newmark\""),
    "pressure_jump": ((int, float), "stabilisation factor >= 0"),
    "dt_growth": ((int, float), "growth factor 1..2 of graded implicit steps"),
}
_OUTPUT = {"save_fields": (bool, "true or false")}
_GAUGE = {"name": (str, "a label"), "x0": ((int, float), "m"), "x1": ((int, float), "m")}


_FOOTING = {"name": (str, "a label"), "x0": ((int, float), "m"), "x1": ((int, float), "m"),
            "velocity": ((int, float), "m/s, positive downward"), "step": (dict, "{ q = m/s }"),
            "ramp": (dict, "{ q = m/s, t_ramp = s }"), "table": (dict, "{ times = [s], values = [m/s] }"),
            "rough": (bool, "true or false"), "force": ((int, float), "kN/m, compression positive (force control)"),
            "control": (str, "\"velocity\" (step/ramp/table in m/s, the default) or \"force\" (in kN/m)")}

def _time_function(where: str, kind: str, spec: dict):
    """A Step, Ramp or Table from its table in a scene file."""
    try:
        return {"step": lambda s: Step(**s), "ramp": lambda s: Ramp(**s),
                "table": lambda s: Table(tuple(s["times"]), tuple(s["values"]))}[kind](spec)
    except (TypeError, KeyError) as e:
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
        if key not in schema:
            raise ConfigError(f"{origin}: unknown key '{where + '.' if where else ''}{key}'; "
                              f"expected one of {', '.join(sorted(schema))}")
        types, what = schema[key]
        bad = not isinstance(value, types) or (isinstance(value, bool) and bool not in
                                               (types if isinstance(types, tuple) else (types,)))
        if bad:
            raise ConfigError(f"{origin}: {where + '.' if where else ''}{key} must be {what}, got {value!r}")
    return table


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
            if len([k for k in b if k != "material"]) != 1:
                raise ConfigError(f"bodies[{i}] needs exactly one of rectangle, polygon")
            own = None
            if "material" in b:
                own = _material(_check(f"bodies[{i}].material", b["material"], _material_schema(), origin),
                                f"bodies[{i}].material")
            if "rectangle" in b:
                r = b["rectangle"]
                if len(r) != 4:
                    raise ConfigError(f"bodies[{i}].rectangle must be [x0, y0, x1, y1] in m")
                bodies.append(Rectangle(*r, material=own))
            else:
                bodies.append(Polygon(b["polygon"], material=own))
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
                                         **{control: v}))
        kw = {k: data[k] for k in _TOP if k in data and k not in
              ("grid", "bodies", "material", "walls", "drainage", "loads", "gauges", "sensors", "solver", "output",
               "footings")}
        solver = _check("solver", data.get("solver", {}), _SOLVER, origin)
        output = _check("output", data.get("output", {}), _OUTPUT, origin)
        if "time_integration" in kw and "integrator" in data.get("solver", {}):
            raise ConfigError("time_integration (top) and [solver] integrator name the same thing: keep one")
        for key, table in (("solver", SOLVER_KEYS), ("output", OUTPUT_KEYS)):
            both = [k for k in table if k in kw and k in data.get(key, {})]
            if both:
                raise ConfigError(f"{both[0]} is given both at the top and in [{key}]: keep the one in [{key}]")
        if "time_integration" in kw:  # (before the options are checked: dt_growth etc. need the integrator)
            solver = dict(solver, integrator=kw.pop("time_integration"))
        kw["solver"], kw["output"] = SolverOptions(**solver), OutputOptions(**output)
        kw = split_legacy(kw)  # older files: beta, cg_tol, save_fields, ... at the top
        sensors = data.get("sensors", [])
        return Scene(grid=grid, bodies=tuple(bodies), material=material, walls=walls, drainage=drainage,
                     loads=tuple(loads), gauges=tuple(gauges), sensors=sensors, footings=tuple(footings), **kw)
    except ConfigError as e:
        msg = str(e)
        raise ConfigError(msg if msg.startswith(origin) else f"{origin}: {msg}") from None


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
    """The TOML text of a scene (`load_scene` reads it back to an equal scene)."""
    lines = ["# jmpm scene file (units: m, s, kPa, Mg/m3, m/s)", f"name = {_fmt(scene.name)}"]
    for k in ("dt", "t_end", "output_interval", "points_per_cell", "gravity", "water", "g"):
        lines.append(f"{k} = {_fmt(getattr(scene, k))}")
    if scene.water_table is not None:
        lines.append(f"water_table = {_fmt(scene.water_table)}")
    if scene.initial_state != "k0":
        lines.append(f"initial_state = {_fmt(scene.initial_state)}")
    lines.append(f"sensors = {_fmt([list(s) for s in scene.sensors])}")
    lines += ["", "[solver]"] + [f"{k} = {_fmt(getattr(scene.solver, k))}" for k in _SOLVER
                                 if getattr(scene.solver, k) is not None]
    lines += ["", "[output]"] + [f"{k} = {_fmt(getattr(scene.output, k))}" for k in _OUTPUT]
    gr = scene.grid
    lines += ["", "[grid]", f"cell_size = {_fmt(gr.cell_size)}", f"shape = {_fmt(list(gr.shape))}",
              f"origin = {_fmt(list(gr.origin))}"]
    for b in scene.bodies:
        lines += ["", "[[bodies]]"]
        if isinstance(b, Rectangle):
            lines.append(f"rectangle = {_fmt([b.x0, b.y0, b.x1, b.y1])}")
        else:
            lines.append(f"polygon = {_fmt([list(p) for p in b.vertices])}")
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
                  f"rough = {_fmt(ft.rough)}", f"control = {_fmt('force' if ft.force_controlled else 'velocity')}",
                  _time_function_line(ft.program)]
    return "\n".join(lines) + "\n"


def _material_lines(mat) -> list[str]:
    """The lines of a [material] table: ``model`` (but for the default "linear_elastic") and the
    material's parameters that are set, in the registry's order."""
    name = law_name(mat)
    lines = [f"model = {_fmt(name)}"] if name not in (None, "linear_elastic") else []
    values = mat.values()
    return lines + [f"{k} = {_fmt(values[k])}" for k in ordered(values) if values[k] is not None]


def _time_function_line(q) -> str:
    if isinstance(q, Step):
        return f"step = {{ q = {_fmt(float(q.q))} }}"
    if isinstance(q, Ramp):
        return f"ramp = {{ q = {_fmt(float(q.q))}, t_ramp = {_fmt(float(q.t_ramp))} }}"
    return f"table = {{ times = {_fmt(list(q.times))}, values = {_fmt(list(q.values))} }}"


__all__ = ["load_scene", "scene_from_dict", "scene_from_text", "dump_scene"]
