"""A triaxial cell's pressure on the soil's whole surface (`jmpm.CellPressure`).

References independent of the solver: linear elasticity's uniform strain of a sample under an
isotropic (axisymmetric) or in-plane (plane strain) pressure change, and Modified Cam-Clay's
closed-form undrained path in conventional triaxial compression (`jmpm.analysis.triaxial`, the
law's own rate equations integrated independently of its return mapping).
"""

import pathlib
import tomllib

import numpy as np
import pytest

import jmpm
from jmpm.analysis.triaxial import CamClayTriaxial
from jmpm.problem.scenefile import dump_scene, scene_from_dict, scene_from_text

EXAMPLES = pathlib.Path(__file__).resolve().parents[2] / "examples"

E, NU = 1.0e4, 0.3
R, H = 0.5, 1.0  # the sample's radius (half-width) and height [m]


def elastic_sample(geometry, integrator, p0=50.0, dp=10.0):
    """A dry elastic sample R x H on a smooth pedestal and axis (rollers), free on its side and top,
    consolidated under p0 [kPa], held there 1 s, and the cell pressure raised by dp over the next 1 s."""
    sc = jmpm.Scene(grid=jmpm.Grid(cell_size=0.25, shape=(4, 6)), bodies=(jmpm.Rectangle(0, 0, R, H),),
                    material=jmpm.Material(E=E, nu=NU, rho=2.0), water=False,
                    walls=jmpm.Walls(left="roller", right="free", bottom="roller", top="free"),
                    boundary=(jmpm.CellPressure(jmpm.Table((0.0, 1.0, 2.0), (p0, p0, p0 + dp))),),
                    gauges=(jmpm.SettlementGauge(0.0, R),), t_end=3.0, output_interval=0.5, geometry=geometry,
                    output=jmpm.OutputOptions(save_fields=True))
    return sc.replace(integrator=jmpm.Implicit(), dt=0.1) if integrator == "implicit" else sc


@pytest.mark.parametrize("geometry, integrator", [("axisymmetric", "explicit"), ("plane_strain", "implicit")])
def test_a_rise_of_the_cell_pressure_strains_the_sample_as_elasticity(geometry, integrator):
    """Consolidated under p0 the sample does not move (the cell pressure's forces and the start's
    stress cancel: to rounding); the pressure raised by dp strains it uniformly by the closed form:
    axisymmetric, eps = dp / (3 K) in every direction; plane strain (eps_zz = 0), eps = dp (1 + nu)
    (1 - 2 nu) / E in the plane.  The settlement of the top and the radial (horizontal) strain of the
    outer points against it: the small-strain value, within 1e-3 of it (the large-strain kinematics
    differ by the order of the strain, 4e-4)."""
    dp = 10.0
    r = jmpm.simulate(jmpm.Params(), elastic_sample(geometry, integrator, dp=dp))
    eps = dp / (E / (1 - 2 * NU)) if geometry == "axisymmetric" else dp * (1 + NU) * (1 - 2 * NU) / E
    t = np.asarray(r.times)
    x = np.asarray(r.fields["x"])
    rest = t <= 1.0
    assert np.max(np.abs(x[rest] - x[0])) < 1e-12
    settled = t >= 2.0
    np.testing.assert_allclose(np.asarray(r.settlements[settled, 0]), eps * H, rtol=1e-3)
    outer = x[0][:, 0] > R - 0.1
    radial = (x[-1][outer, 0] - x[0][outer, 0]) / x[0][outer, 0]
    np.testing.assert_allclose(radial, -eps, rtol=1e-3)
    sigma = np.asarray(r.fields["sigma"])[-1]
    np.testing.assert_allclose(sigma[:, :2], -(50.0 + dp), rtol=1e-3)


def test_the_triaxial_example_reads_and_writes_its_cell_pressure():
    """examples/triaxial_undrained.toml: its [cell_pressure] table is the `CellPressure` the scene runs,
    and the scene written back (`dump_scene`) reads to an equal scene."""
    scene = jmpm.load_scene(EXAMPLES / "triaxial_undrained.toml")
    assert scene.boundary == (jmpm.CellPressure(100.0, membrane=True, name="cell"),)
    assert scene_from_dict(tomllib.loads(dump_scene(scene))) == scene
    text = dump_scene(scene.replace(boundary=(jmpm.CellPressure(jmpm.Ramp(50.0, 2.0), membrane=False),)))
    assert scene_from_dict(tomllib.loads(text)).boundary == (jmpm.CellPressure(jmpm.Ramp(50.0, 2.0), membrane=False),)
    with pytest.raises(jmpm.ConfigError, match="exactly one of pressure"):
        scene_from_text(text.replace("ramp = { q = 50.0, t_ramp = 2.0 }", "pressure = 1.0\nstep = { q = 2.0 }"))


def test_the_cell_pressure_is_refused_where_it_has_no_meaning():
    with pytest.raises(jmpm.ConfigError, match="must be finite"):
        jmpm.CellPressure(float("nan"))
    with pytest.raises(jmpm.ConfigError, match="must be a number"):
        jmpm.CellPressure("100 kPa")
    with pytest.raises(jmpm.ConfigError, match="membrane"):
        jmpm.CellPressure(100.0, membrane="yes")
    base = elastic_sample("axisymmetric", "explicit")
    with pytest.raises(jmpm.ConfigError, match="gravity"):
        base.replace(gravity=True)


LAM, KAP, M, N0, P0 = 0.2, 0.04, 1.2, 0.5, 100.0  # Cam-Clay, its porosity (v0 = 2) and the cell pressure [kPa]


def undrained_triaxial(h=0.125):
    """examples/triaxial_undrained.toml: a normally consolidated Modified Cam-Clay sample R x H
    (axisymmetric) consolidated under the cell pressure P0, sheared undrained by a smooth rigid top cap
    (an impermeable `RigidFooting`, on a smooth pedestal) to 10% axial strain in 40 implicit steps
    over 100 s: the membrane seals its side, no wall drains; k = 1e-5 m/s lets the pore pressure
    equalise inside the sample.  `h`: its cells [m] (the grid's extent kept)."""
    scene = jmpm.load_scene(EXAMPLES / "triaxial_undrained.toml")
    assert scene.material.lambda_ == LAM and scene.material.kappa == KAP and scene.material.M == M
    return scene.replace(grid=jmpm.Grid(cell_size=h, shape=(round(2 * R / h), round(1.5 * H / h))))


@pytest.mark.slow  # CI time: an implicit Cam-Clay run of 40 steps (~2 minutes); the elastic samples stay
def test_undrained_triaxial_compression_follows_cam_clay_s_path_to_its_critical_state():
    """The sample's stress path (the volume-weighted mean of its points' p' and q) lies within 1% of P0
    of the closed-form undrained path in the (p', q) plane, and ends (10% axial strain, examples/triaxial_undrained.toml) within 1% of
    the critical state (p'_f, q_f); the mean excess pore pressure is the total stress path's,
    u = P0 + q/3 - p' (the cell pressure holding the side, the cap adding q), within 1% of P0 at every
    frame and of u_f at the end.  The cap reports the deviator load: its force (the mean over each
    frame's interval) over the sample's current area (constant volume: A0 / (1 - eps_a)) is the frame's
    mean q (trapezoidal) within 1% once the sample yields."""
    r = jmpm.simulate(jmpm.Params(), undrained_triaxial())
    sig, vol = np.asarray(r.fields["sigma"]), np.asarray(r.fields["vol"])
    mean = np.sum(sig * vol[..., None], axis=1) / np.sum(vol, axis=1)[:, None]
    p = -(mean[:, 0] + mean[:, 1] + mean[:, 3]) / 3
    q = mean[:, 0] - mean[:, 1]  # radial minus axial (tension positive): compression's deviator
    u = np.sum(np.asarray(r.fields["p"]) * vol, axis=1) / np.sum(vol, axis=1)
    cc = CamClayTriaxial(lambda_=LAM, kappa=KAP, M=M, nu=NU, v0=1 / (1 - N0), p0=P0)
    p_f, q_f, u_f = cc.undrained_failure()
    curve_p = np.linspace(p_f, P0, 4001)
    curve = np.stack([curve_p, cc.undrained_q(curve_p)], axis=1)
    dist = np.min(np.hypot(p[:, None] - curve[None, :, 0], q[:, None] - curve[None, :, 1]), axis=1)
    assert np.max(dist) < 0.01 * P0, dist
    assert abs(p[-1] / p_f - 1) < 0.01 and abs(q[-1] / q_f - 1) < 0.01, (p[-1], p_f, q[-1], q_f)
    np.testing.assert_allclose(u, P0 + q / 3 - p, rtol=0, atol=0.01 * P0)
    assert abs(u[-1] - u_f) < 0.01 * P0, (u[-1], u_f)
    eps = np.asarray(r.footing_settlement[:, 0]) / H
    eps_mid = 0.5 * (eps[1:] + eps[:-1])
    q_cap = np.asarray(r.footing_force[1:, 0]) / (R**2 / 2) * (1 - eps_mid)
    yielded = eps_mid > 0.02
    np.testing.assert_allclose(q_cap[yielded], 0.5 * (q[1:] + q[:-1])[yielded], rtol=0.01)


@pytest.mark.slow  # CI time: an implicit Cam-Clay run of 60 steps (~3 minutes)
def test_drained_triaxial_compression_follows_cam_clay_s_drained_path():
    """The sample of `undrained_triaxial` dry (the effective stress is the total one: drained), sheared
    to 15% axial strain in 60 steps: its mean stress path is p' = P0 + q/3 (the cell pressure holding
    the side) within 1e-2 P0; its volumetric strain ln(V0/V) is the closed form's at its own q (exact
    in the law's integration, `CamClayTriaxial.drained_volumetric_strain`) within 1e-3; and q at the
    end within 1% of the law's rate equations integrated to the same logarithmic axial strain
    (backward-Euler steps of the return mapping lag the closed form early on, by 4% at the first frame
    at 60 steps)."""
    sc = undrained_triaxial()
    sc = sc.replace(water=False, sensors=(), dt=sc.t_end / 60,
                    footings=(jmpm.RigidFooting(0.0, R, velocity=0.15 * H / sc.t_end),))
    r = jmpm.simulate(jmpm.Params(), sc)
    sig, vol = np.asarray(r.fields["sigma"]), np.asarray(r.fields["vol"])
    mean = np.sum(sig * vol[..., None], axis=1) / np.sum(vol, axis=1)[:, None]
    p = -(mean[:, 0] + mean[:, 1] + mean[:, 3]) / 3
    q = mean[:, 0] - mean[:, 1]
    eps_v = np.log(vol[0].sum() / vol.sum(axis=1))
    eps_a = -np.log(1 - np.asarray(r.footing_settlement[:, 0]) / H)
    cc = CamClayTriaxial(lambda_=LAM, kappa=KAP, M=M, nu=NU, v0=1 / (1 - N0), p0=P0)
    np.testing.assert_allclose(p, P0 + q / 3, rtol=0, atol=0.01 * P0)
    np.testing.assert_allclose(eps_v, cc.drained_volumetric_strain(q), rtol=0, atol=1e-3)
    _, q_end, _ = cc.drained(eps_a[-1:])
    assert abs(q[-1] / q_end[0] - 1) < 0.01, (q[-1], q_end)
