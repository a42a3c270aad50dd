"""The project's independent FEM reference (quasi-static Biot u-p, Taylor-Hood, scikit-fem).

Needs the optional extra: ``pip install 'jmpm[fem]'``.  Same call as the MPM solver:

    ref = jmpm.fem.simulate(params, scene)     # ref.times, ref.settlement, ref.pore_pressure
"""

from jmpm.fem.biot import FEMResult, simulate

__all__ = ["simulate", "FEMResult"]
