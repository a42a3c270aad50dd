"""The project's independent FEM references (scikit-fem).

Needs the optional extra: ``pip install 'jmpm[fem]'``.

* `jmpm.fem.biot`: quasi-static Biot u-p (Taylor-Hood), a saturated linear elastic body under
  surface loads; same call as the MPM solver: ``ref = jmpm.fem.simulate(params, scene)``.
* `jmpm.fem.plastic`, `jmpm.fem.footing`, `jmpm.fem.slope`: small-strain elasto-plastic P2
  triangles (Mohr-Coulomb / Tresca): a rigid strip footing's collapse load, a slope's factor of
  safety by strength reduction; `jmpm.fem.updated`: their updated-Lagrangian (large-deformation)
  twin, the footings' ``updated=`` path.
* `reference(params, scene)`: the reference of a scene, whichever of the two models it
  (`jmpm.fem.plastic_scene` for a rigid footing on dry soil, the Biot FEM otherwise); a scene part
  neither models is refused (`check_scene`) with the reason.
"""

from jmpm.fem import biot, plastic_scene
from jmpm.fem.biot import FEMResult, simulate


def check_scene(scene) -> None:
    """Refuse (`jmpm.ConfigError`, with the reason) a scene no FEM reference models: a scene with
    footings goes to the elasto-plastic reference's rules, any other to the Biot reference's."""
    (plastic_scene if scene.footings else biot).check_scene(scene)


def reference(params, scene, *, refine: int = 1, dt: float | None = None) -> FEMResult:
    """The FEM reference of `scene`: `plastic_scene.simulate` (refine: the graded mesh's
    refinement) for a footing scene, else `biot.simulate` (refine: elements per grid cell; dt: its
    largest time step [s], unused by the quasi-static footing)."""
    check_scene(scene)
    if scene.footings:
        return plastic_scene.simulate(params, scene, refine=refine)
    return simulate(params, scene, refine=refine, dt=dt)


__all__ = ["simulate", "reference", "check_scene", "FEMResult"]
