"""The FEM reference on its own against Terzaghi, and the stored reference histories."""

import dataclasses
import glob
import os

import numpy as np
import pytest

pytest.importorskip("skfem")

import jmpm  # noqa: E402
from jmpm import fem  # noqa: E402
from jmpm.analysis.analytic import Terzaghi  # noqa: E402
from jmpm.fem.references import (  # noqa: E402
    REFERENCES,
    compare,
    first_tenth,
    load_reference,
    load_scale,
    physics_key,
    reference_path,
)


def _fem_errors(scene, refine, dt):
    r = fem.simulate(None, scene, refine=refine, dt=dt)
    th = Terzaghi.for_scene(scene)
    t = r.times
    m = t >= 100.0
    s_err = np.max(np.abs(r.settlement[m] / th.settlement(t[m]) - 1))
    z = 10.0 - scene.sensor_positions[:, 1]
    p_err = np.max(np.abs(r.pore_pressure[m] - th.pressure(z, t[m]))) / 50.0
    return s_err, p_err


@pytest.mark.parametrize("make", [jmpm.scenes.terzaghi, jmpm.scenes.seed_column])
def test_fem_converges_to_terzaghi(make):
    scene = make(t_end=2000.0)
    errs = [_fem_errors(scene, refine, dt) for refine, dt in ((1, 4.0), (2, 2.0), (4, 1.0))]
    s, p = np.array(errs).T
    assert s[-1] < 1e-3 and p[-1] < 5e-3, errs  # refined: 0.1% settlement, 0.5% of the load
    assert s[0] > s[1] > s[2] and p[0] > p[1] > p[2], errs  # the refinement study converges
    assert s[0] / s[2] > 4  # at least first order over a factor 4 in h and dt (it is about 2nd)


@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_stored_reference_matches_a_fresh_coarse_fem_run(name):
    """Regression guard: the stored file still agrees with today's FEM on a coarser mesh/step."""
    stored = load_reference(reference_path(name))
    make = REFERENCES[name][0]
    scene = make()
    assert stored["attrs"]["physics"] == physics_key(scene), "the scene changed: regenerate the references"
    coarse = fem.simulate(None, scene, refine=1, dt=2.0)
    q, _ = load_scale(scene)
    ds, dp = compare(coarse, stored, q, first_tenth(scene), scale="max")
    assert ds < 0.01 and dp < 0.01, (ds, dp)
    np.testing.assert_allclose(stored["sensors"], scene.sensor_positions)


EXAMPLES = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "..", "examples", "*.toml")))


@pytest.mark.parametrize("path", EXAMPLES, ids=[os.path.basename(p) for p in EXAMPLES])
def test_every_example_is_refused_or_gives_finite_nonzero_settlements(path):
    """What the FEM does not model (footings, other laws, several bodies, gravity, dry soil) is
    refused with a reason; whatever it accepts gives a finite, non-zero answer."""
    scene = jmpm.load_scene(path)
    scene = scene.replace(t_end=scene.output_interval)  # one frame after t = 0: quick
    try:
        r = fem.simulate(None, scene, refine=1)
    except jmpm.ConfigError as e:
        assert "the FEM reference" in str(e) and scene.name in str(e)
        return
    s = np.asarray(r.settlements)[1:]
    assert np.all(np.isfinite(s)) and np.all(s != 0), s
    assert np.all(np.isfinite(r.pore_pressure))


@dataclasses.dataclass(frozen=True)
class _Contribution(jmpm.Boundary):
    """A boundary contribution that does nothing: the FEM must refuse it all the same."""

    name: str = "marker"


def test_refused_scene_parts_name_the_reason():
    base = jmpm.scenes.seed_column(t_end=20.0, output_interval=10.0)
    mc = jmpm.MohrCoulomb(E=4350.0, nu=0.3, cohesion=10.0, friction_angle=20.0)
    cases = [
        (base.replace(material=mc), r"linear elastic skeleton only.*'mohr_coulomb'"),
        (base.replace(bodies=(jmpm.Rectangle(0.0, 0.0, 0.5, 10.0, material=jmpm.Material(E=1000.0)),)),
         "material of its own"),
        (base.replace(loads=(), gauges=(), footings=(jmpm.RigidFooting(0.0, 0.5, velocity=1e-5),)),
         "does not model rigid footings"),
        (base.replace(boundary=(_Contribution(),)), "does not model boundary contributions.*'marker'"),
        (base.replace(gravity=True), "does not model self-weight"),
        (base.replace(water=False), "is dry"),
        (base.replace(loads=()), "driven by surface loads"),
    ]
    for scene, message in cases:
        with pytest.raises(jmpm.ConfigError, match=message):
            fem.simulate(None, scene, refine=1)
    with pytest.raises(jmpm.ConfigError, match="refine must be"):
        fem.simulate(None, base, refine=0)
    info = fem.simulate(None, base, refine=1).info
    assert all(type(v) in (int, float, str, tuple) for v in info.values()), info
    assert all(type(v) is int for v in info["elements"]) and type(info["n_u"]) is int
