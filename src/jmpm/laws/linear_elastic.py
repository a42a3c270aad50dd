"""Linear elasticity of the soil skeleton (plane strain, rate form): the law `LinearElastic`, its
material `Material` (parameters E, nu and the mixture's), registered as ``"linear_elastic"``, the
default model of scene files."""

from __future__ import annotations

from dataclasses import dataclass

from jmpm.laws import kinematics as elastic
from jmpm.laws.registry import Soil, parameter, register


@dataclass(frozen=True)
class LinearElastic:
    """Linear elasticity in rate form: d sigma = lambda tr(d eps) I + 2 mu d eps, with d eps the
    symmetric part of ``grad_du`` (plane strain, or axisymmetric with the hoop strain; the step adds
    the Jaumann rotation).  Parameters E
    [kPa] and nu [-]; no internal state.

    At finite strain this is the Jaumann rate of the Cauchy effective stress linear in the rate of
    deformation; the step passes the increment's gradient on the mid-step configuration, so in
    one-dimensional (oedometric) compression it integrates to sigma'_zz = M ln(stretch), M the
    constrained modulus (the law of `jmpm.analytic.LargeStrainConsolidation`)."""

    param_names = ("E", "nu")
    state_variables = ()
    geometries = ("plane_strain", "axisymmetric")  # the hoop strain through `elastic_increment`

    def init_state(self, params, n_p: int, dtype) -> dict:
        return {}

    def update(self, params, state, sigma, grad_du, dt):
        return state, sigma + elastic.elastic_increment(params.E, params.nu, grad_du)


@register("linear_elastic", law=LinearElastic)
@dataclass(frozen=True)
class Material(Soil):
    """Linear elastic, plane-strain soil skeleton saturated with water.

    Args:
        E: Young's modulus of the skeleton [kPa], > 0.
        nu: Poisson's ratio of the skeleton [-], 0 <= nu < 0.5.
        rho [Mg/m3], k [m/s], porosity [-], Kf [kPa], rho_w [Mg/m3]: the mixture's values (`jmpm.laws.Soil`;
            keyword-only).

    Defaults other than E, nu, rho and k are the project's choices (the paper does not give them).
    """

    E: float = parameter(4350.0, "kPa", "Young's modulus", lower=0.0, lower_open=True, label=True)
    nu: float = parameter(0.45, "-", "Poisson's ratio", lower=0.0, upper=0.5, label=True)

    @classmethod
    def time_step_stiffness(cls, values: dict) -> tuple[float, float]:
        """(E, nu) of the material: its only stiffness."""
        return values["E"], values["nu"]

    @property
    def law(self):
        """`LinearElastic`."""
        return LinearElastic()


__all__ = ["LinearElastic", "Material"]
