"""The one place constitutive laws are registered, and the vocabulary a law declares itself in.

A law is two classes in one file: a material class (a frozen dataclass deriving from `Soil`) whose fields are the law's
parameters, each declared with `parameter` (default, unit, bounds, description), and a law class
(the static per-particle update, `jmpm.laws.base`) whose ``state_variables`` declare what it
carries per particle, with units, and which of it is saved.  ``register(name, law=...)`` on the
material class enters both under the law's name in scene files (``model = "mohr_coulomb"``)::

    @jmpm.laws.register("toy_linear", law=ToyLaw)
    @dataclasses.dataclass(frozen=True)
    class ToySoil(jmpm.laws.Soil):
        stiffness_toy: float = jmpm.laws.parameter(1e4, "kPa", "Young's modulus", lower=0.0)

        @classmethod
        def time_step_stiffness(cls, values):
            return values["stiffness_toy"], 0.3

Everything else asks the registry: `jmpm.Params` which names exist (`parameter_names`) and which
belong to the one pore fluid (`fluid_names`); the scene files which law a name means
(`material_class`) and which name a material has (`law_name`); the run files which state variables
a run may write and their units (`saved_state`; a run saves those of its own law,
`jmpm.laws.base.saved_fields`); the checks of a run its
materials' rules (`Soil.check_values`); the time step a material's stiffness
(`Soil.time_step_stiffness`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from jmpm.laws.kinematics import constrained_modulus
from jmpm.problem.checks import ConfigError, finite_value, require

PARAMETER = "jmpm_parameter"  # the dataclass field metadata key of a declared parameter


@dataclass(frozen=True)
class Parameter:
    """A material parameter's declaration: unit ("-" for none), a description (shown in messages
    as ``name (description)`` when ``label``), bounds with their kind, and whether None is a
    value (an optional parameter, e.g. Mohr-Coulomb's tension cutoff; with ``infinite`` also, +inf
    is taken as None and scene files write None as inf: a limit never reached, where the default
    is finite, e.g. Mohr-Coulomb's opening strain) or whether the value belongs to the pore water
    (one value for every material of a scene: ``fluid``)."""

    unit: str
    description: str
    lower: float | None = None
    upper: float | None = None
    lower_open: bool = False  # lower < value (else lower <= value)
    upper_open: bool = True  # value < upper (else value <= upper)
    label: bool = False  # messages name it as "name (description)"
    optional: bool = False
    infinite: bool = False  # (optional only) +inf is None
    fluid: bool = False

    def bounds_text(self) -> str:
        """The admissible range as messages write it: "> 0", ">= 1", "in [0, 0.5)"."""
        if self.lower is not None and self.upper is not None:
            return (f"in {'(' if self.lower_open else '['}{self.lower:g}, {self.upper:g}"
                    f"{')' if self.upper_open else ']'}")
        if self.lower is not None:
            return f"{'>' if self.lower_open else '>='} {self.lower:g}"
        if self.upper is not None:
            return f"{'<' if self.upper_open else '<='} {self.upper:g}"
        return ""

    def check(self, name: str, value: float, prefix: str = "") -> None:
        """Raise `ConfigError` naming `prefix + name` when the float `value` is out of bounds."""
        lo_ok = self.lower is None or (value > self.lower if self.lower_open else value >= self.lower)
        hi_ok = self.upper is None or (value < self.upper if self.upper_open else value <= self.upper)
        if lo_ok and hi_ok:
            return
        what = f"{name} ({self.description})" if self.label else name
        unit = "" if self.unit in ("-", "") else f" {self.unit}"
        raise ConfigError(f"{prefix}{what} must be {self.bounds_text()}{unit}, got {value}")


def parameter(default, unit: str, description: str, **declaration) -> dataclasses.Field:
    """A material class's field that is a law parameter (`Parameter`'s keywords: lower, upper,
    lower_open, upper_open, label, optional, infinite, fluid)."""
    return dataclasses.field(default=default, metadata={PARAMETER: Parameter(unit, description, **declaration)})


@dataclass(frozen=True)
class StateVariable:
    """One per-particle state variable of a law: its name (the key in the law's state dict and,
    when ``saved``, in `Result.fields` and the run file's ``fields`` group), its unit, its shape per
    particle (() a scalar, (4,) a stored tensor xx, yy, xy, zz) and a description."""

    name: str
    unit: str
    shape: tuple = ()
    saved: bool = True
    description: str = ""


@dataclass(frozen=True, kw_only=True)
class Soil:
    """The values every material has, whatever its law: the saturated mixture and its pore water.
    A law's material class derives from it and adds its own parameters (`parameter` fields); the
    fields here are keyword-only, so a subclass's own parameters come first in its constructor.

    Args:
        k: permeability (hydraulic conductivity, Darcy) [m/s], >= 0.
        rho: density of the saturated mixture [Mg/m3].
        porosity: n [-], 0 < n < 1.
        Kf: bulk modulus of the pore water [kPa].
        rho_w: density of the pore water [Mg/m3].
    """

    k: float = parameter(5.52e-5, "m/s", "permeability", lower=0.0, label=True)
    rho: float = parameter(1.5, "Mg/m3", "mixture density", lower=0.0, lower_open=True, label=True)
    porosity: float = parameter(0.4, "-", "porosity n", lower=0.0, upper=1.0, lower_open=True)
    Kf: float = parameter(2.2e6, "kPa", "water bulk modulus", lower=0.0, lower_open=True, label=True, fluid=True)
    rho_w: float = parameter(1.0, "Mg/m3", "water density", lower=0.0, lower_open=True, label=True, fluid=True)

    def __post_init__(self):
        values = {}
        for name, decl in parameters_of(type(self)):
            v = getattr(self, name)
            if decl.infinite and isinstance(v, (int, float)) and not isinstance(v, bool) and v == math.inf:
                v = None  # a limit never reached
            values[name] = None if (v is None and decl.optional) else finite_value(f"material.{name}", v)
        type(self).check_values(values, "material.")
        for name, v in values.items():
            object.__setattr__(self, name, v)

    @classmethod
    def check_values(cls, values: dict, prefix: str = "") -> None:
        """Every rule on this material's values (floats by name, None for an unset optional one):
        each parameter's bounds, in declaration order, then `check_rules`.  The one rule for the
        material itself and for concrete `jmpm.Params`; messages name a field ``prefix + name``."""
        for name, decl in parameters_of(cls):
            if values.get(name) is not None:
                decl.check(name, values[name], prefix)
        cls.check_rules(values, prefix)

    @classmethod
    def check_rules(cls, values: dict, prefix: str = "") -> None:
        """Rules between parameters beyond their bounds (none here; e.g. Cam-Clay's lambda > kappa)."""

    @classmethod
    def time_step_stiffness(cls, values: dict) -> tuple[float, float]:
        """(E [kPa], nu [-]): the Young's modulus and Poisson's ratio of the stiffest elastic response
        of this material with `values` (floats by name), from which the explicit step's stability
        limit, dt = "auto", and the implicit step's scales are computed."""
        raise NotImplementedError(f"{cls.__name__} must declare time_step_stiffness(values) -> (E, nu)")

    def values(self) -> dict:
        """{name: value} of this material's parameters (`parameters_of`; optional ones unset: None)."""
        return {name: getattr(self, name) for name, _ in parameters_of(type(self))}

    @property
    def constrained_modulus(self) -> float:
        """Oedometric modulus M = E (1 - nu) / ((1 + nu)(1 - 2 nu)) [kPa] of `time_step_stiffness`."""
        return constrained_modulus(*type(self).time_step_stiffness(self.values()))

    @property
    def law(self):
        """The constitutive law of this material (a static value, `jmpm.laws.base`): by default an
        instance, without arguments, of the law class registered with the material's class."""
        entry = entry_of(self)
        if entry is None:
            raise NotImplementedError(f"{type(self).__name__} is not registered (jmpm.laws.register) and names no law")
        return entry.law()


@dataclass(frozen=True)
class LawEntry:
    """A registered law: its name in scene files, its material class and its law class."""

    name: str
    material: type
    law: type


LAWS: dict[str, LawEntry] = {}
_ORDER: list[str] = []  # every registered parameter name, in registration order (`parameter_names`)


def parameters_of(cls) -> tuple[tuple[str, Parameter], ...]:
    """(name, `Parameter`) of a material class: its own parameters first (in field order), then
    those of `Soil` (the order scene files and messages list them in)."""
    own, base = [], []
    soil = {f.name for f in dataclasses.fields(Soil)}
    for f in dataclasses.fields(cls):
        decl = f.metadata.get(PARAMETER)
        if decl is not None:
            (base if f.name in soil else own).append((f.name, decl))
    return tuple(own + base)


def register(name: str, *, law: type):
    """Class decorator: enter a material class (a `Soil` dataclass) and its law class under `name`,
    the value of ``model`` in scene files.  Registering the same classes again is a no-op; another
    class under a registered name, or a parameter name that clashes with `jmpm.Params`' own
    attributes, is refused."""

    def enter(cls):
        require(isinstance(cls, type) and issubclass(cls, Soil) and dataclasses.is_dataclass(cls),
                 f"register({name!r}): {cls!r} must be a dataclass deriving from jmpm.laws.Soil")
        entry = LawEntry(name, cls, law)
        old = LAWS.get(name)
        if old is not None and (old.material.__qualname__, old.law.__qualname__) != (cls.__qualname__, law.__qualname__):
            raise ConfigError(f"a law named {name!r} is registered already ({old.material.__name__})")
        for n, _ in parameters_of(cls):
            require(not n.startswith("_") and n not in _RESERVED,
                     f"register({name!r}): parameter name {n!r} is reserved (jmpm.Params uses it)")
            if n not in _ORDER:
                _ORDER.append(n)
        LAWS[name] = entry
        return cls

    return enter


_RESERVED = ("materials", "flat", "with_flat", "from_flat", "filled", "filled_all", "resolve", "names_for", "replace",
             "items", "values", "FLUID")


def parameter_names() -> tuple[str, ...]:
    """Every parameter name of the registered laws (and `Soil`'s), in registration order."""
    return tuple(_ORDER)


def fluid_names() -> tuple[str, ...]:
    """The parameters of the pore water (one value per scene): Kf, rho_w."""
    return tuple(n for n, d in parameters_of(Soil) if d.fluid)


def material_class(name: str) -> type:
    """The material class registered under `name`.

    Raises:
        ConfigError: no law of that name (the message lists the registered ones).
    """
    if name not in LAWS:
        raise ConfigError(f"model must be one of {', '.join(repr(n) for n in LAWS)}, got {name!r}")
    return LAWS[name].material


def entry_of(material) -> LawEntry | None:
    """The `LawEntry` of a material's class (or of its nearest registered base class), or None."""
    for cls in type(material).__mro__:
        for entry in LAWS.values():
            if entry.material is cls:
                return entry
    return None


def law_name(material) -> str | None:
    """The registered name of a material's class (or of its nearest registered base class)."""
    entry = entry_of(material)
    return None if entry is None else entry.name


def ordered(names) -> tuple[str, ...]:
    """`names` in the order of `parameter_names` (names no registered law has last, as given): the
    one order of `jmpm.Params`' fields, its flat names and the run files."""
    rank = {n: i for i, n in enumerate(_ORDER)}
    names = list(dict.fromkeys(names))
    return tuple(sorted(names, key=lambda n: (rank.get(n, len(rank)), names.index(n))))


def owners(parameter_name: str) -> tuple[str, ...]:
    """The names of the registered laws that have `parameter_name`."""
    return tuple(e.name for e in LAWS.values() if parameter_name in dict(parameters_of(e.material)))


def declaration(parameter_name: str) -> Parameter | None:
    """The first registered declaration of `parameter_name` (its unit, for scene-file messages)."""
    for e in LAWS.values():
        decl = dict(parameters_of(e.material)).get(parameter_name)
        if decl is not None:
            return decl
    return None


def saved_state() -> dict[str, StateVariable]:
    """{name: `StateVariable`} of every saved state variable of the registered laws (the fields a
    run may write beside the kinematic ones)."""
    out = {}
    for e in LAWS.values():
        for v in getattr(e.law, "state_variables", ()):
            if v.saved:
                out.setdefault(v.name, v)
    return out


__all__ = ["Parameter", "parameter", "StateVariable", "Soil", "LawEntry", "LAWS", "register", "parameters_of",
           "parameter_names", "fluid_names", "material_class", "entry_of", "law_name", "ordered", "owners", "declaration",
           "saved_state"]
