import pytest

import jmpm
from jmpm import ConfigError, Grid, Material, Rectangle, Scene, SettlementGauge, Step, SurfaceLoad


def _scene(**kw):
    base = dict(grid=Grid(0.5, (2, 4)), bodies=(Rectangle(0, 0, 1, 1.5),), dt=0.01, t_end=1.0, output_interval=0.1)
    base.update(kw)
    return Scene(**base)


@pytest.mark.parametrize(
    "make, msg",
    [
        (lambda: Material(E=-5.0), r"material.E .*> 0 kPa"),
        (lambda: Material(nu=0.5), r"material.nu .*\[0, 0.5\)"),
        (lambda: Material(porosity=1.2), "porosity"),
        (lambda: Material(k=-1e-5), "permeability"),
        (lambda: Grid(-0.5, (2, 2)), "cell_size"),
        (lambda: _scene(bodies=(Rectangle(0, 0, 1.5, 1.0),)), "outside the grid"),
        (lambda: _scene(loads=(SurfaceLoad(1.2, 2.0, Step(10.0)),)), r"loads\[0\].*not entirely on a body"),
        # a load reaching past the body is refused whatever its midpoint (the midpoint 0.6 m is on the body)
        (lambda: _scene(loads=(SurfaceLoad(0.0, 1.2, Step(10.0)),)), r"nothing below x = 1 m"),
        (lambda: _scene(loads=(SurfaceLoad(-0.5, 1.0, Step(10.0)),)), r"nothing below x = -0.5 m"),
        (lambda: _scene(gauges=(SettlementGauge(3.0),)), r"gauges\[0\].*not entirely on a body"),
        (lambda: _scene(gauges=(SettlementGauge(0.5, 1.5),)), r"gauges\[0\]"),
        (lambda: _scene(sensors=((0.5, 1.8),)), r"sensors\[0\].*not in the soil"),  # in the empty row above
        (lambda: _scene(t_end=0.25), r"t_end \(0.25 s\) must be a whole number of output intervals.*0.2 or 0.3 s"),
        (lambda: _scene(t_end=0.05), r"use t_end = 0.1 s"),
        (lambda: _scene(points_per_cell="2"), "points_per_cell must be an integer"),
        (lambda: _scene(gravity="yes"), "gravity must be True or False"),
        (lambda: _scene(sensors=(5.0,)), r"sensors\[0\]"),
        (lambda: Grid(0.5, ("a", 2)), r"grid.shape\[0\]"),
        (lambda: jmpm.Polygon(((0, 0), (1,), (1, 1))), "polygon vertex 1"),
        (lambda: jmpm.Ramp("q", 10.0), "ramp.q must be a number"),
        (lambda: _scene(output_interval=0.025), "whole multiple of dt"),
        (lambda: _scene(dt=-1.0), "dt must be > 0"),
        (lambda: _scene(walls=jmpm.Walls(left="glued")), "walls.left"),
        (lambda: _scene(points_per_cell=0), "points_per_cell"),
        (lambda: _scene(sensors=((5.0, 0.5),)), "outside the grid"),
    ],
)
def test_bad_input_names_the_field(make, msg):
    with pytest.raises(ConfigError, match=msg):
        make()


def test_sensors_on_the_boundary_and_loads_over_touching_bodies_are_accepted():
    s = _scene(sensors=((0.5, 0.0), (1.0, 1.5), (0.25, 0.75)))  # bottom edge, top corner, inside
    assert s.sensor_positions.shape == (3, 2)
    two = _scene(bodies=(Rectangle(0, 0, 0.5, 1.5), Rectangle(0.5, 0, 1.0, 1.0)), loads=(SurfaceLoad(0.0, 1.0, Step(1.0)),))
    assert len(two.loads) == 1


def test_builtin_scenes_and_overrides():
    s = jmpm.scenes.seed_column()
    assert s.dt == "auto" and s.time_step <= jmpm.stable_dt(s)  # dt = "auto" by default
    assert s.time_step > 0.008 * 0.99 and s.t_end == 3000.0 and s.n_frames == 301 and s.frame_times[0] == 0.0
    paper = jmpm.scenes.seed_column(dt=0.0005)
    assert paper.n_steps == 6_000_000
    assert jmpm.Scene(grid=Grid(0.5, (2, 4)), bodies=(Rectangle(0, 0, 1, 1.5),)).time_step > 0.008 * 0.99
    assert s.sensor_positions.shape == (10, 2)
    f = jmpm.scenes.strip_footing(cell_size=1.0, dt=0.01, t_end=100.0)
    assert f.grid.shape == (20, 11) and [g.name for g in f.gauges] == ["footing", "centre", "edge"]
    m = jmpm.discretize(f)
    assert m.x0_p.shape == (20 * 10 * 4, 2)
    lv = jmpm.scenes.levee(cell_size=0.5, dt=0.005)
    assert jmpm.discretize(lv).x0_p.shape[0] > 0
    with pytest.raises(ConfigError, match="divide"):
        jmpm.scenes.seed_column(cell_size=0.3)


def test_surface_load_resultant_equals_pressure_times_length():
    f = jmpm.scenes.strip_footing(cell_size=1.0, dt=0.01, t_end=100.0)
    m = jmpm.discretize(f)
    total = m.load_dir_t.sum(axis=(0, 1))
    assert abs(float(total[1]) + 2.0) < 1e-12 and abs(float(total[0])) < 1e-12  # 2 m of footing, downward


def test_params_errors_name_the_field():
    scene = jmpm.scenes.seed_column(t_end=10.0)
    for bad, name in ((jmpm.Params(k=-1e-5), r"params\.k \(permeability\)"), (jmpm.Params(nu=0.5), r"params\.nu"),
                      (jmpm.Params(porosity=0.0), r"params\.porosity"), (jmpm.Params(E=float("nan")), r"params\.E")):
        with pytest.raises(ConfigError, match=name):
            jmpm.simulate(bad, scene)


def test_a_scene_without_gauges_says_so():
    scene = _scene(loads=(SurfaceLoad(0.0, 1.0, Step(10.0)),), dt=0.005)
    r = jmpm.simulate(jmpm.Params(), scene)
    assert r.settlements.shape == (11, 0)
    with pytest.raises(ConfigError, match="has no settlement gauge"):
        _ = r.settlement


def test_a_water_table_needs_gravity():
    base = jmpm.scenes.seed_column(width_cells=2, loads=(), gravity=True, t_end=10.0, output_interval=10.0)
    assert base.replace(water_table=6.0).water_table == 6.0
    with pytest.raises(jmpm.ConfigError, match="water_table = 6.0 m needs gravity = true"):
        base.replace(gravity=False, water_table=6.0)
