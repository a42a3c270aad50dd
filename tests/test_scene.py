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
        (lambda: _scene(loads=(SurfaceLoad(1.2, 2.0, Step(10.0)),)), "on no body surface"),
        (lambda: _scene(gauges=(SettlementGauge(3.0),)), "on no body surface"),
        (lambda: _scene(output_interval=0.015), "whole multiple of dt"),
        (lambda: _scene(dt=-1.0), "dt must be > 0"),
        (lambda: _scene(walls=jmpm.Walls(left="glued")), "walls.left"),
        (lambda: _scene(points_per_cell=0), "points_per_cell"),
        (lambda: _scene(sensors=((5.0, 0.5),)), "outside the grid"),
    ],
)
def test_bad_input_names_the_field(make, msg):
    with pytest.raises(ConfigError, match=msg):
        make()


def test_builtin_scenes_and_overrides():
    s = jmpm.scenes.seed_column()
    assert s.dt == 0.0005 and s.t_end == 3000.0 and s.n_steps == 6_000_000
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
