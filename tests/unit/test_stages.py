"""Staged construction's input (`jmpm.Stage`, `Scene.stages`, `[[stages]]`): the checks and their
messages, the activation weights, the scene-file round trip and the stage marks of the plots."""

import numpy as np
import pytest

import jmpm
from jmpm.problem.scene import ConfigError
from jmpm.problem.stages import activation_time, body_weights, permanent, present_at

FILL = jmpm.Material(E=20000.0, k=1e-5)


def _scene(stages, **kw):
    return jmpm.Scene(
        grid=jmpm.Grid(cell_size=0.5, shape=(2, 8)),
        bodies=(jmpm.Rectangle(0.0, 0.0, 1.0, 2.0),
                jmpm.Rectangle(0.0, 2.0, 1.0, 2.5, material=FILL, name="lift 1"),
                jmpm.Rectangle(0.0, 2.5, 1.0, 3.0, material=FILL, name="lift 2")),
        gravity=True, stages=stages, t_end=100.0, output_interval=10.0, gauges=(jmpm.SettlementGauge(0.0, 1.0),),
        integrator=jmpm.Implicit(), **kw)


@pytest.mark.parametrize("make, match", [
    (lambda: jmpm.Stage(-1.0, 10.0, activate=("lift 1",)), r"stage.start must be >= 0 s"),
    (lambda: jmpm.Stage(0.0, 0.0, activate=("lift 1",)), r"stage.duration must be > 0 s"),
    (lambda: jmpm.Stage(0.0, float("nan"), activate=("lift 1",)), r"stage.duration must be finite"),
    (lambda: jmpm.Stage(0.0, 1.0), r"a stage needs bodies to activate or deactivate"),
    (lambda: jmpm.Stage(0.0, 1.0, activate=("",)), r"stage.activate must be a list of body names"),
    (lambda: jmpm.Stage(0.0, 1.0, deactivate=3), r"stage.deactivate must be a list"),
    (lambda: jmpm.Rectangle(0, 0, 1, 1, name=3), r"rectangle.name must be a string"),
])
def test_a_bad_stage_is_refused_naming_the_field(make, match):
    with pytest.raises(ConfigError, match=match):
        make()


@pytest.mark.parametrize("stages, match", [
    ((jmpm.Stage(0.0, 1.0, activate=("lift 3",)),),
     r"stages\[0\].activate: no body is named 'lift 3' \(the bodies' names: 'lift 1', 'lift 2'\); name the body"),
    ((jmpm.Stage(0.0, 1.0, activate=("lift 1",)), jmpm.Stage(5.0, 1.0, activate=("lift 1",))),
     r"stages\[1\].activate: the body 'lift 1' is activated by stages\[0\] already"),
    ((jmpm.Stage(0.0, 1.0, activate=("lift 1",), deactivate=("lift 1",)),),
     r"stages\[0\] both activates and deactivates 'lift 1'"),
    ((jmpm.Stage(0.0, 10.0, activate=("lift 1",)), jmpm.Stage(5.0, 1.0, deactivate=("lift 1",))),
     r"stages\[1\].start = 5 s deactivates 'lift 1' before its activation \(stages\[0\], 0 .. 10 s\) has ended: "
     r"start its removal at 10 s or later"),
    (("lift 1",), r"stages\[0\] must be a jmpm.Stage"),
])
def test_stages_are_checked_against_the_bodies(stages, match):
    with pytest.raises(ConfigError, match=match):
        _scene(stages)


def test_settled_start_is_refused_with_stages():
    with pytest.raises(ConfigError, match="initial_state = 'settled' with stages"):
        _scene((jmpm.Stage(0.0, 1.0, activate=("lift 1",)),), initial_state="settled")


def test_activation_weights_ramp_in_and_out():
    stages = (jmpm.Stage(10.0, 20.0, activate=("a",)), jmpm.Stage(50.0, 10.0, deactivate=("a", "b")))
    times, values = body_weights(stages, "a")
    assert np.interp([0.0, 10.0, 20.0, 30.0, 50.0, 55.0, 60.0, 99.0], times, values) == pytest.approx(
        [0.0, 0.0, 0.5, 1.0, 1.0, 0.5, 0.0, 0.0])
    times, values = body_weights(stages, "b")  # in place from t = 0, removed from 50 s
    assert np.interp([0.0, 50.0, 55.0, 70.0], times, values) == pytest.approx([1.0, 1.0, 0.5, 0.0])
    assert body_weights(stages, "c") == ((0.0,), (1.0,)) and body_weights(stages, "") == ((0.0,), (1.0,))
    assert activation_time(stages, "a") == 10.0 and activation_time(stages, "b") is None
    assert present_at(stages, ("a", "b", "c"), 5.0) == [False, True, True]
    assert present_at(stages, ("a", "b", "c"), 40.0) == [True, True, True]
    assert present_at(stages, ("a", "b", "c"), 50.0) == [False, False, True]  # (their removal has started)
    assert permanent(stages, ("a", "b", "c", "")) == [False, False, True, True]


def test_a_single_name_is_a_list_of_one():
    assert jmpm.Stage(0.0, 1.0, activate="lift 1").activate == ("lift 1",)


def test_scene_file_stages_round_trip_and_refusals(tmp_path):
    from jmpm.problem.scenefile import dump_scene, scene_from_text

    scene = _scene((jmpm.Stage(0.0, 10.0, activate=("lift 1",), name="first"),
                    jmpm.Stage(20.0, 10.0, activate="lift 2"), jmpm.Stage(60.0, 5.0, deactivate=("lift 2",))))
    text = dump_scene(scene)
    assert 'name = "lift 1"' in text and "[[stages]]" in text
    assert scene_from_text(text) == scene
    base = text.split("[[stages]]")[0]

    def refused(stage_text, match):
        with pytest.raises(ConfigError, match=match):
            scene_from_text(base + "[[stages]]\n" + stage_text, "s.toml")

    refused('start = 0.0\nduration = 1.0\nactivate = "nope"\n', r"^s.toml: stages\[0\].activate: no body is named 'nope'")
    refused('start = -1.0\nduration = 1.0\nactivate = "lift 1"\n', r"^s.toml: stages\[0\].start must be >= 0 s")
    refused('start = 0.0\nactivate = "lift 1"\n', r"^s.toml: stages\[0\] needs duration \(s\)")
    refused('start = 0.0\nduration = "1 day"\nactivate = "lift 1"\n',
            r"^s.toml: stages\[0\].duration must be a time in s > 0 .*got '1 day'")
    refused('start = 0.0\nduration = 1.0\nactivat = "lift 1"\n', r"^s.toml: unknown key 'stages\[0\].activat'")
    refused('start = 0.0\nduration = 1.0\nactivate = 3\n', r"^s.toml: stages\[0\].activate must be a body name")


def test_gauges_of_a_staged_scene_stand_on_the_ground():
    from jmpm.discretisation import discretize

    model = discretize(_scene((jmpm.Stage(0.0, 10.0, activate=("lift 1",)), jmpm.Stage(20.0, 10.0, activate=("lift 2",)))))
    assert np.allclose(np.asarray(model.x0_t)[:, 1], 2.0)  # the clay's top, not the fill's
    plain = discretize(_scene(()))
    assert np.allclose(np.asarray(plain.x0_t)[:, 1], 3.0)


def test_plots_mark_the_stages():
    import matplotlib

    matplotlib.use("Agg")
    from jmpm.analysis.plotting import mark_stages, stage_label

    stages = (jmpm.Stage(0.0, 10.0, activate=("lift 1",), name="first lift"),
              jmpm.Stage(40.0, 10.0, activate=("lift 2",), deactivate=("x",)))
    assert stage_label(stages[0]) == "first lift" and stage_label(stages[1]) == "+lift 2, -x"
    fig = matplotlib.figure.Figure()
    ax = fig.subplots()

    class _Scene:
        pass

    sc = _Scene()
    sc.stages = stages
    mark_stages([ax], sc, ("min", 60.0))
    assert [t.get_text().strip() for t in ax.texts] == ["first lift", "+lift 2, -x"]
    spans = [p for p in ax.patches]
    assert len(spans) == 2
    assert np.allclose(sorted(spans[1].get_x() + np.array([0.0, spans[1].get_width()])), [40 / 60, 50 / 60])


def test_a_staged_body_without_points_is_refused():
    from jmpm.discretisation import discretize

    scene = _scene((jmpm.Stage(0.0, 10.0, activate=("lift 1",)),))
    hidden = scene.replace(bodies=scene.bodies[:1] + (jmpm.Rectangle(0.0, 2.0, 1.0, 2.5, name="lift 1"),
                                                     jmpm.Rectangle(0.0, 2.0, 1.0, 3.0, material=FILL)))
    with pytest.raises(ConfigError, match="the stages name the body 'lift 1', but it holds no material point"):
        discretize(hidden)
