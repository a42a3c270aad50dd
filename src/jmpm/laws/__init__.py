"""Constitutive laws of the soil skeleton, one file each: linear elasticity
(`jmpm.laws.linear_elastic`), Mohr-Coulomb / Tresca (`jmpm.laws.mohr_coulomb`) and Modified
Cam-Clay (`jmpm.laws.cam_clay`); the law interface and the particle update (`jmpm.laws.base`),
small-strain kinematics (`jmpm.laws.kinematics`), and the registry every law enters under its
name in scene files (`jmpm.laws.registry`: `register`, `parameter`, `StateVariable`, `Soil`).

Importing this package registers the built-in laws (in this order, which is the order of
`jmpm.Params`' fields); a law of the user's own registers itself when its module is imported.
"""

# isort: off
# the built-in laws register themselves on import, in this order (the order of jmpm.Params' fields)
from jmpm.laws import linear_elastic, mohr_coulomb, cam_clay  # noqa: F401
# isort: on
from jmpm.laws.registry import Parameter, Soil, StateVariable, parameter, register

__all__ = ["Parameter", "Soil", "StateVariable", "parameter", "register"]
