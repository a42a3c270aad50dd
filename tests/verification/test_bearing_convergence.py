"""Prandtl's bearing capacity (2 + pi) c of a smooth rigid strip on weightless Tresca soil on a soft
(E = 300 c) and a stiff (3000 c) soil (docs/theory/footings.md, "Reading a collapse load"): the
half model (B = 1 m, h = B/10, edge on a node), explicit with pure FLIP, pushed at the quasi-static
rate (`quasi_static_velocity`: an impedance stress of c/4), the curve each frame's mean pressure
over the loaded width at the frame's mean settlement (`footing_curve`), read by the settlement
criterion (largest pressure up to s = 0.05 B, `load_at_settlement`) and by the tangent rule
(`collapse_load`).
"""

import math

import pytest
from test_footing import n_c

import jmpm
from jmpm.analysis.bearing import collapse_load, footing_curve, load_at_settlement, quasi_static_velocity

C = 10.0  # [kPa]
PRANDTL = 2 + math.pi


def strip(n, stiffness, settlement, frame, impedance=0.25, rough=False, phi=0.0, geometry="plane_strain",
          anti_locking="bbar"):
    """The half model at h = B / n on soil of Young's modulus `stiffness` x c, pushed to `settlement`
    [m] with a frame every `frame` [m] of settlement (``geometry = "axisymmetric"``: a circular
    footing of diameter B); the layer 2.5 m wide and 2 m deep, 4 m by 2.5 m for c-phi soil, whose
    mechanism reaches further."""
    B, h = 1.0, 1.0 / n
    W, D = (2.5, 2.0) if phi == 0 else (4.0, 2.5)
    W, D = h * round(W / h), h * round(D / h)
    E, nu, rho = stiffness * C, 0.3, 1.8
    mat = jmpm.MohrCoulomb(E=E, nu=nu, rho=rho, cohesion=C, friction_angle=phi, dilation_angle=phi)
    v = quasi_static_velocity(E, nu, rho, C, impedance)
    t_end = settlement * B / v
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round(W / h), round(D / h) + math.ceil(0.3 / h))),
                      bodies=(jmpm.Rectangle(0, 0, W, D),), material=mat, water=False,
                      walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                      footings=(jmpm.RigidFooting(0.0, B / 2, velocity=v, rough=rough),),
                      anti_locking=anti_locking, integrator=jmpm.Explicit(flip=1.0), t_end=t_end,
                      output_interval=t_end / round(settlement / frame), geometry=geometry)


def curve(scene):
    return footing_curve(jmpm.simulate(jmpm.Params(), scene))


@pytest.fixture(scope="module")
def b10():
    """q/c at B/10: the soft soil pushed past its knee (near 0.06 B) and read by both rules, the
    stiff one pushed past its own (near 0.006 B) and read by the tangent rule (the settlement
    criterion would need ten times the steps)."""
    s, q = curve(strip(10, 300.0, 0.075, 0.0025))
    soft = dict(criterion=load_at_settlement(s, q, 0.05) / C, tangent=collapse_load(s, q) / C)
    s, q = curve(strip(10, 3000.0, 0.015, 0.001))
    return {300.0: soft, 3000.0: dict(tangent=collapse_load(s, q) / C)}


def test_prandtl_within_5_percent_at_b10_on_a_soft_and_a_stiff_soil(b10):
    for E, qs in b10.items():
        for rule, q in qs.items():
            assert abs(q / PRANDTL - 1) < 0.05, (E, rule, q)


def test_the_tangent_rule_reads_a_soft_and_a_stiff_soil_within_4_percent(b10):
    """The reading rule does not depend on the soil's stiffness: the two soils read alike."""
    assert abs(b10[300.0]["tangent"] - b10[3000.0]["tangent"]) < 0.04 * PRANDTL, b10


def test_without_anti_locking_the_isochoric_flow_locks(b10):
    """Without B-bar the plastic flow (isochoric on Tresca soil) locks on the GIMP points: the stiff
    soil's collapse load at B/10 comes out more than 5% above (2 + pi) c, and above the B-bar one by
    more than 5%, read by the same rule."""
    locked = collapse_load(*curve(strip(10, 3000.0, 0.015, 0.001, anti_locking="none"))) / C
    assert locked / PRANDTL - 1 > 0.05 and locked > 1.05 * b10[3000.0]["tangent"], (locked, b10)


def test_c_phi_within_5_percent_of_c_nc_at_b10():
    """phi = 20 degrees, associated flow, the stiff soil: c N_c with N_c = (N_q - 1) cot phi = 14.83
    (Prandtl-Reissner), read by the tangent rule."""
    q = collapse_load(*curve(strip(10, 3000.0, 0.03, 0.001, phi=20.0))) / C
    assert abs(q / n_c(20.0) - 1) < 0.05, (q, n_c(20.0))


@pytest.mark.slow
def test_prandtl_within_3_percent_at_b20_on_a_soft_and_a_stiff_soil_by_both_rules():
    """B/20 as benchmarks/bearing_capacity.py runs it: both soils within 3% by both rules, the
    criterion's readings within 3% of each other."""
    read = {}
    for E, settlement, frame in ((300.0, 0.15, 0.0025), (3000.0, 0.06, 0.001)):
        s, q = curve(strip(20, E, settlement, frame))
        read[E] = (load_at_settlement(s, q, 0.05) / C, collapse_load(s, q) / C)
    for E, qs in read.items():
        for q in qs:
            assert abs(q / PRANDTL - 1) < 0.03, (E, read)
    assert abs(read[300.0][0] - read[3000.0][0]) < 0.03 * PRANDTL, read


EASON_SHIELD = {False: 5.69, True: 6.05}  # a rigid circular footing on Tresca soil, smooth and rough


@pytest.mark.slow
@pytest.mark.parametrize("rough", [False, True], ids=["smooth", "rough"])
def test_a_circular_footing_converges_to_eason_and_shield(rough):
    """A rigid circular footing of diameter B (axisymmetric, B-bar with the hoop strain) on the stiff
    soil, read by the strip's tangent rule: closer to Eason and Shield's N_c at B/20 than at B/10,
    and the smooth one within 5% at B/20.  The circle's curve bends into collapse more gradually than
    the small-strain FEM's (`jmpm.fem.footing.circular_footing`), a rounding that shrinks with the
    cells: the tangent rule reads it low, the rough footing's more so."""
    q = {n: collapse_load(*curve(strip(n, 3000.0, 0.02, 0.001, rough=rough, geometry="axisymmetric"))) / C
         for n in (10, 20)}
    err = {n: v / EASON_SHIELD[rough] - 1 for n, v in q.items()}
    assert abs(err[20]) < abs(err[10]), q
    if not rough:
        assert abs(err[20]) < 0.05, q
