"""`jmpm fem` on every example scene: a correct reference or one `jmpm:` line and exit 2.

Each example has its expected outcome here (a new example needs one): the Biot reference
(saturated elastic body under surface loads: its file must equal `jmpm.fem.simulate` and list the
parameters that model reads), the elasto-plastic footing reference (a rigid footing on dry
soil: Prandtl's load on the plateau) or a refusal naming the part not modelled.  The FEM results
themselves are verified against theory in tests/verification/test_fem.py and test_fem_plastic.py.
"""

import glob
import json
import math
import os
import re
import warnings

import h5py
import numpy as np
import pytest

pytest.importorskip("skfem")

import jmpm  # noqa: E402
from jmpm import fem  # noqa: E402
from jmpm.cli import main  # noqa: E402

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
EXAMPLES = sorted(glob.glob(os.path.join(ROOT, "examples", "*.toml")))
BIOT = ("E", "nu", "k", "porosity", "Kf", "rho_w")

# scene name -> "biot", "footing", or the refusal's message (a regular expression)
EXPECTED = {
    "bank_load": "biot",
    "embankment_years": "biot",
    "seed_column": "biot",
    "strip_footing": "biot",
    "terzaghi": "biot",
    "prandtl_tresca": "footing",
    "circular_footing": "footing",
    "triaxial_undrained": r"elasto-plastic FEM reference is drained \(dry soil\).*'triaxial_undrained' has water",
    "footing_months": r"elasto-plastic FEM reference is drained \(dry soil\).*'footing_months' has water = true",
    "granular_collapse": r"the FEM reference solves the saturated \(u-p\) problem; scene 'granular_collapse' is dry",
    "levee": r"single rectangular body; scene 'levee' has 2 bodies \(Rectangle, Polygon\)",
    "levee_failure": r"single rectangular body; scene 'levee_failure' has 3 bodies",
    "vertical_drain": r"single rectangular body; scene 'vertical_drain' has 2 bodies",
    "staged_fill": r"does not model staged construction; scene 'staged_fill' has 2 \[\[stages\]\]",
    "trial_embankment": r"does not model staged construction; scene 'trial_embankment' has 2 \[\[stages\]\]",
    "embankment_failure": r"the FEM reference solves the saturated \(u-p\) problem; scene 'embankment_failure' is dry",
}


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jmpm: error: "), err
    return err[0]


def test_every_example_has_an_expected_outcome():
    assert {jmpm.load_scene(p).name for p in EXAMPLES} == set(EXPECTED)


@pytest.mark.parametrize("path", EXAMPLES, ids=[os.path.basename(p) for p in EXAMPLES])
def test_fem_on_the_example_gives_its_reference_or_refuses(path, tmp_path, capsys):
    scene = jmpm.load_scene(path)
    expected = EXPECTED[scene.name]
    out = str(tmp_path / "ref.h5")
    if expected == "footing":  # to a settlement of 2% of B: on the plateau
        t_end = 0.02 * 2 * (scene.footings[0].x1 - scene.footings[0].x0) / scene.footings[0].program(0.0)
        args = ["--t-end", f"{t_end:g}", "--output-interval", f"{t_end / 2:g}"]
    else:
        args = ["--t-end", str(scene.output_interval)]  # one frame after t = 0: quick
    rc = main(["fem", path, "--out", out, "--refine", "1"] + args)
    if expected not in ("biot", "footing"):
        assert rc == 2 and re.search(expected, _error_line(capsys))
        assert not os.path.exists(out)
        return
    assert rc == 0, capsys.readouterr()
    run = jmpm.io.load(out)
    with h5py.File(out) as f:
        listed = json.loads(f.attrs["params"])
    mat = scene.material
    if expected == "biot":
        ref = fem.simulate(None, scene.replace(t_end=scene.output_interval), refine=1)
        np.testing.assert_array_equal(run["settlements"], ref.settlements)
        np.testing.assert_array_equal(run["pore_pressure"], ref.pore_pressure)
        assert listed == {k: float(getattr(mat, k)) for k in BIOT}  # rho is not read (no self-weight)
        return
    b = scene.footings[0].x1 - scene.footings[0].x0
    # the mean pressure: force per unit width over the half width, or per radian over the disc's a^2 / 2
    q = run["footing_force"][-1, 0] / (b**2 / 2 if scene.axisymmetric else b)
    assert run["footing_settlement"][-1, 0] == pytest.approx(0.02 * 2 * b)
    n_c = 5.69 if scene.axisymmetric else 2 + math.pi  # smooth, weightless: Eason and Shield's circle, Prandtl's strip
    assert q / (n_c * mat.cohesion) == pytest.approx(1.0, abs=0.03)
    assert listed == {k: float(getattr(mat, k)) for k in ("E", "nu", "cohesion", "friction_angle", "dilation_angle")}


def _footing_scene(**changes):
    return jmpm.load_scene(os.path.join(ROOT, "examples", "prandtl_tresca.toml")).replace(**changes)


def test_footing_scene_parts_the_plastic_reference_does_not_model_are_refused():
    s = _footing_scene()
    foot = s.footings[0]
    mc = s.material
    cases = [
        (dict(material=jmpm.CamClay()), r"linear elastic and Mohr-Coulomb \(Tresca\) soil.*'cam_clay'"),
        (dict(material=jmpm.MohrCoulomb(E=mc.E, nu=mc.nu, cohesion=10.0, friction_angle=20.0, tension_cutoff=1.0)),
         "does not model a tension cutoff"),
        (dict(material=jmpm.MohrCoulomb(E=mc.E, nu=mc.nu, cohesion=0.0, friction_angle=30.0, opening_strain=0.0)),
         "does not model the opening of cohesionless points"),
        (dict(footings=(jmpm.RigidFooting(0.0, 0.5, force=10.0),)), "footing is force controlled"),
        (dict(footings=(jmpm.RigidFooting(0.5, 1.0, velocity=0.02),)), "footing spans 0.5..1"),
        (dict(footings=(foot, jmpm.RigidFooting(1.5, 2.0, velocity=0.02))), "models one rigid footing"),
        (dict(loads=(jmpm.SurfaceLoad(1.0, 2.0, jmpm.Step(5.0)),)), "does not model surface loads beside the footing"),
        (dict(walls=jmpm.Walls(left="roller", right="roller", bottom="roller", top="free")), "bottom 'roller'"),
        (dict(water=True), "a footing on saturated soil is not modelled"),
    ]
    for changes, message in cases:
        with pytest.raises(jmpm.ConfigError, match=message):
            fem.reference(None, s.replace(**changes))


def test_weight_leaves_the_tresca_footing_s_collapse_load_at_prandtl_s():
    """On Tresca soil the self-weight adds the same gamma z to every normal stress, so a surface
    footing still collapses at (2 + pi) s_u: the gravity stage and the push from it, checked."""
    s = _footing_scene(gravity=True, t_end=2.0, output_interval=1.0)
    r = fem.reference(None, s, refine=1)
    q = r.footing_force[-1, 0] / (s.footings[0].x1 - s.footings[0].x0)
    assert q / ((2 + math.pi) * s.material.cohesion) == pytest.approx(1.0, abs=0.03)
    assert r.parameters["rho"] == s.material.rho  # the weight's density is listed, as it is used
    assert r.settlements[-1, 0] == pytest.approx(r.footing_settlement[-1, 0])  # the gauge spans the footing


def test_an_elastic_layer_under_the_footing_answers_in_proportion_and_back():
    """Linear elastic soil: the force is proportional to the settlement (the same secant at every
    frame), and the footing moved down and back up (velocity 0.02 m/s for 1 s, then falling
    linearly to -0.06 m/s at 2 s: settlements 0, 0.01, 0.02, 0.02, 0 m) ends with no force."""
    v = jmpm.Table((0.0, 1.0, 2.0), (0.02, 0.02, -0.06))
    s = _footing_scene(material=jmpm.Material(E=1e4, nu=0.3), t_end=2.0, output_interval=0.5,
                       footings=(jmpm.RigidFooting(0.0, 0.5, velocity=v),))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow from the infinite strength
        r = fem.reference(None, s, refine=1)
    F, d = r.footing_force[:, 0], r.footing_settlement[:, 0]
    np.testing.assert_allclose(d, [0.0, 0.01, 0.02, 0.02, 0.0], atol=1e-15)
    assert np.all(F[1:4] > 0)
    np.testing.assert_allclose(F[1:4] / d[1:4], F[2] / d[2], rtol=1e-6)  # Newton stops at 1e-9 of the force
    assert abs(F[-1]) < 1e-6 * F[2]
    assert list(r.parameters) == ["E", "nu"]
