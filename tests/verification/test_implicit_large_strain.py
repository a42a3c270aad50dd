"""The implicit mode at large strain, with one, two and three material points per cell: a
consolidating column under a ramp or a step load to 5, 12 and 20% final strain runs to the end and
follows the large-strain reference (`jmpm.analysis.analytic.LargeStrainConsolidation`, computed
independently by finite volumes in the Lagrangian coordinate).

The consolidation coefficient c_v = k M / gamma_w is held at one value (k scales with 1 / M), so
every strain shares the time scale, the step and the compiled program; the strain is set by E
through `jmpm.Params`.
"""

import dataclasses

import numpy as np
import pytest

import jmpm
from jmpm.analysis.analytic import LargeStrainConsolidation

HEIGHT, CELL, LOAD, NU = 5.0, 0.5, 50.0, 0.3
CV = 0.05  # consolidation coefficient [m2/s]
T = HEIGHT**2 / CV  # consolidation time scale [s]


def _material_for(strain):
    """E [kPa] and k [m/s] of the column whose final (engineering) strain 1 - exp(-q/M) is `strain`."""
    M = LOAD / -np.log1p(-strain)
    E = M * (1 + NU) * (1 - 2 * NU) / (1 - NU)
    return E, CV * 9.81 / M


def _column(points_per_cell, load):
    make = jmpm.scenes.seed_column if load == "ramp" else jmpm.scenes.terzaghi
    sc = make(cell_size=CELL, points_per_cell=points_per_cell, t_end=1.5 * T, output_interval=1.5 * T / 15,
              height=HEIGHT, dt=T / 200)
    if load == "ramp":
        sc = sc.replace(loads=(dataclasses.replace(sc.loads[0], q=jmpm.Ramp(LOAD, 0.2 * T)),))
    E, k = _material_for(0.05)
    sc = sc.replace(material=dataclasses.replace(sc.material, E=E, nu=NU, k=k))
    return sc.replace(integrator=jmpm.Implicit())


@pytest.mark.parametrize("points_per_cell", [1, 2, pytest.param(3, marks=pytest.mark.slow)])  # CI time
def test_implicit_columns_follow_the_large_strain_reference(points_per_cell):
    """Within 1% of the final settlement over the whole history, for every strain and load."""
    for load in ("ramp", "step"):
        sc = _column(points_per_cell, load)
        t = None
        for strain in (0.05, 0.12, 0.20):
            E, k = _material_for(strain)
            r = jmpm.simulate(jmpm.Params(E=E, k=k), sc)  # raises SimulationError on a failed step
            t, s = np.asarray(r.times), np.asarray(r.settlement)
            ref = LargeStrainConsolidation.for_scene(sc, jmpm.Params(E=E, k=k))
            s_ref = ref.settlement(t)
            assert s_ref[-1] > 0.9 * HEIGHT * strain  # consolidated: the comparison covers the large strain
            err = np.max(np.abs(s - s_ref)) / s_ref[-1]
            assert err < 0.01, (points_per_cell, load, strain, err)


def test_one_point_per_cell_at_the_default_step_past_half_a_cell():
    """The built-in column (10 m, 0.5 m cells) at one point per cell, M = 1000 kPa (about 5% final
    strain), k = 1e-4 m/s, dt = "auto".  One cell wide at one point per cell, the column has a mode no
    point sees (the node rows' vertical motions in opposite senses at the two walls, alternating from
    row to row), and the Newton matrix becomes exactly singular once the points have moved about half
    a cell; unregularised, the step went NaN there.  It runs to the end, with the large-strain
    reference's settlement within 1% and two points per cell's within 0.1%."""
    E = 1000.0 * (1 + NU) * (1 - 2 * NU) / (1 - NU)
    out = {}
    for ppc in (1, 2):
        sc = jmpm.scenes.seed_column(cell_size=0.5, points_per_cell=ppc, t_end=4000.0, output_interval=100.0,
                                     integrator="implicit")
        sc = sc.replace(material=dataclasses.replace(sc.material, E=E, nu=NU, k=1e-4))
        r = jmpm.simulate(jmpm.Params(), sc)
        out[ppc] = np.asarray(r.settlement)
    t = np.asarray(r.times)
    s_ref = LargeStrainConsolidation.for_scene(sc, jmpm.Params()).settlement(t)
    assert out[1][-1] > 0.6 * 0.5  # past where it stopped (0.56 of a cell)
    assert np.max(np.abs(out[1] - s_ref)) < 0.01 * s_ref[-1]
    assert np.max(np.abs(out[1] - out[2])) < 1e-3 * s_ref[-1]
