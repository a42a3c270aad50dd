"""A dry granular column collapsing on a rough floor (`jmpm.scenes.granular_collapse`: cohesionless
Mohr-Coulomb, phi = 30 degrees, no dilation) against the scaling of the published two-dimensional
experiments.

References (written here from the papers, not computed by jmpm):
* Lube, Huppert, Sparks and Freundt 2005 (Phys. Rev. E 72, 041301), quasi-2D channel, four
  granular media: runout Delta L / L0 = 1.2 a for a < 1.8 and 1.9 a^(2/3) for a > 2.8 (a = H0 / L0);
  final height H_inf = H0 for a < 1.15 (the top is left in place), H_inf / L0 = a^0.4 above.
* Balmforth and Kerswell 2005 (J. Fluid Mech. 538), wide channels: Delta L / L0 ~ a^(0.9 +- 0.1),
  H0 / H_inf ~ a^0.6, prefactors that depend on the material.
* Rods (true 2D, arXiv:1512.05180): H_inf = H0 for a < 0.65, H0 / H_inf = 1.42 a^(2/3) above: at
  a = 2 the two series' final heights span 0.89 .. 1.32 L0.
"""

import math
import types

import pytest

import jmpm
from jmpm.problem.scenes import deposit_extent, granular_collapse

L0 = 0.2


def collapse(a):
    scene = granular_collapse(a, cell_size=0.02, width=L0, output=jmpm.OutputOptions(save_fields=True))
    r = jmpm.simulate(jmpm.Params(), scene)
    runout, height = deposit_extent(r, scene)
    frames_per_02s = round(0.2 / scene.output_interval)
    return (runout[-1] - L0) / L0, height[-1] / L0, (runout[-1] - runout[-1 - frames_per_02s]) / L0, r


@pytest.fixture(scope="module")
def low_and_high():
    return {a: collapse(a) for a in (0.5, 2.0)}


def test_low_column_runs_out_as_lubes_linear_law_and_keeps_its_top(low_and_high):
    spread, height, creep, r = low_and_high[0.5]
    assert abs(spread / (1.2 * 0.5) - 1) < 0.10, spread  # -1.3% here
    assert height > 0.98 * 0.5, height  # H_inf = H0 (to a point spacing)
    assert abs(creep) < 0.01 * spread, creep  # at rest at the end
    assert float(r.settlement[-1]) < 0.01 * 0.5 * L0  # the gauge on the top by the back wall stays put


def test_high_column_spreads_between_the_fits_and_settles_within_the_experiments_heights(low_and_high):
    a = 2.0
    spread, height, creep, r = low_and_high[a]
    # a = 2 lies between Lube's two regimes; his data there lie between the two fits
    assert 0.9 * 1.2 * a < spread < 1.1 * 1.9 * a ** (2 / 3), spread  # 2.70 here (fits: 2.40 .. 3.02)
    assert a ** (1 / 3) / 1.42 < height < a ** 0.4, height  # 1.15 here (0.89 .. 1.32)
    assert abs(creep) < 0.01 * spread, creep
    assert float(r.settlement[-1]) > 0.1 * a * L0  # the top came down


def test_runout_grows_with_the_aspect_ratio_as_the_experiments_scale(low_and_high):
    exponent = math.log(low_and_high[2.0][0] / low_and_high[0.5][0]) / math.log(4.0)
    # Lube's fits give 1.0 .. 1.16 from a = 0.5 to 2; Balmforth and Kerswell 0.9 +- 0.1
    assert 0.8 < exponent < 1.16, exponent  # 1.09 here


def test_collapse_inputs_are_checked():
    with pytest.raises(jmpm.ConfigError, match="column width"):
        granular_collapse(0.5, cell_size=0.03)
    with pytest.raises(jmpm.ConfigError, match="> 0"):
        granular_collapse(-1.0)
    scene = granular_collapse(0.5)
    with pytest.raises(jmpm.ConfigError, match="save_fields"):
        deposit_extent(types.SimpleNamespace(fields={}), scene)
