"""A fluid pressure on the whole surface of the soil: the cell pressure of a triaxial test.

`CellPressure` puts a pressure p(t) [kPa] on every surface of the material, the faces that rest on
walls, footings and rigid bodies included (a triaxial cell's water pushes on the sample through
its membrane, and on its top cap).  The traction -p n over the closed surface of the material is,
by the divergence theorem, the force of the uniform stress -p I over its volume: on each node
sum_p V_p p grad S_Ip, and in axisymmetry the hoop term p V_p S_Ip / r_p in the radial row.  Both
steps take it so: the stress whose forces they take is the points' effective stress plus p(t^{n+1})
on its normal components (`jmpm.integrators.explicit.with_surface_pressure`), on the configuration
the step's forces are taken in.  The load therefore follows the material's surface as it deforms,
without surface points of its own.  What a footing or rigid body reports is then what it adds to
the cell pressure on its face: a triaxial test's deviator load, (sigma_a - p) times the platen's
area.

The start is the sample consolidated under p(0): every point at the effective stress -p(0) I with
zero excess pore pressure, the law's state at rest there (`jmpm.integrators.explicit.initial_stress`;
Cam-Clay's p_c from its OCR).  A change of p later loads the sample, drained or not as its
drainage allows.

The membrane (``membrane=True``, the default) keeps the cell's water out: every face of the soil to
an empty cell is impermeable (`sealed_cells`), so the sample drains only where the scene's
drainage says (the pedestal: a drained bottom wall; the top cap: a ``RigidFooting(drained=True)``);
``membrane=False`` leaves those faces the drained free surface (a cell fluid at p on the pore water
too would then be an excess pressure of p there: not modelled).
"""

from __future__ import annotations

import jax.numpy as jnp

from jmpm.boundary.base import Boundary
from jmpm.boundary.footing import padded_tables, table_at, table_kinks
from jmpm.kernels.pytree import pytree, static
from jmpm.problem.checks import ConfigError, finite_value
from jmpm.problem.scene import Ramp, Step, Table


@pytree
class CellPressure(Boundary):
    """A pressure p(t) [kPa] on the soil's whole surface, the sample consolidated under p(0) at the
    start (module docstring).

    Args:
        pressure: the cell pressure [kPa, compression positive]: a number (held from t = 0) or a
            `jmpm.Step`, `jmpm.Ramp` or `jmpm.Table` time function of it.
        membrane: seal the soil's free surface (True, the default): it drains only through the drained
            walls and drained footings.
        name: the key of its (empty) state and outputs.

    Scenes with gravity or stages are refused (the start is the consolidated sample's, not a
    geostatic one).
    """

    pressure: object = static(default=0.0)
    membrane: bool = static(default=True)
    name: str = static(default="cell")
    times: object = None
    values: object = None

    def __post_init__(self):
        if not isinstance(self.pressure, (Step, Ramp, Table)):  # a number [kPa], held from t = 0
            object.__setattr__(self, "pressure", Step(finite_value("CellPressure.pressure", self.pressure)))
        if not isinstance(self.membrane, bool):
            raise ConfigError(f"CellPressure.membrane must be True or False, got {self.membrane!r}")

    # -- on the host --------------------------------------------------------------------------

    def validate(self, scene) -> None:
        if scene.gravity:
            raise ConfigError(f"CellPressure {self.name!r}: a scene with gravity starts from its geostatic stress, "
                              "not from a sample consolidated under the cell pressure: use gravity=False")
        if scene.stages:
            raise ConfigError(f"CellPressure {self.name!r}: a scene with stages is not modelled under a cell pressure")

    def discretise(self, scene, spec) -> CellPressure:
        times, values = padded_tables([self.pressure.table()])
        return CellPressure(pressure=self.pressure, membrane=self.membrane, name=self.name, times=times, values=values)

    def kinks(self, scene) -> tuple[float, ...]:
        # graded implicit steps restart where the pressure's history bends
        return tuple(table_kinks(self.pressure.table()))

    # -- both steps -----------------------------------------------------------------------------

    def surface_pressure(self, model, t):
        return table_at(self.times, self.values, t)[0]

    def sealed_cells(self, model, s, t):
        if not self.membrane:
            return None
        return jnp.ones((model.spec.n_cells,), bool)
