"""The figures of `jmpm.plotting`, inspected as matplotlib objects (titles, labels, line data, colour
bar extents), not as pixels.  The results are synthetic histories on real scenes, so no run is
needed."""

import pathlib
import re
from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest

import jmpm
from jmpm.analysis import plotting
from jmpm.analysis.compare import plot_compare
from jmpm.analysis.inverse import Series
from jmpm.discretisation import material_points

matplotlib.use("Agg")

EXAMPLES = pathlib.Path(__file__).resolve().parents[2] / "examples"
UNIT = re.compile(r"\[[^\]]+\]")


def _history(scene, seed=0):
    """A result-like object with smooth histories at the scene's frame times."""
    t = np.asarray(scene.frame_times, float)
    r = np.linspace(0.0, 1.0, len(t))
    n_f = len(scene.footings)
    force = np.stack([80.0 * (ft.x1 - ft.x0) * np.minimum(1.0, 5 * r) for ft in scene.footings], axis=1) \
        if n_f else np.zeros((len(t), 0))
    return SimpleNamespace(
        times=t, scene=scene,
        settlements=np.outer(np.sqrt(r), 0.01 * (1 + np.arange(len(scene.gauges)))),
        pore_pressure=np.outer(np.exp(-3 * r), 10.0 * (1 + np.arange(len(scene.sensors)))),
        footing_force=force, footing_settlement=np.outer(np.sqrt(r), 0.03 * np.ones(n_f)))


def _footing_scene():
    return jmpm.load_scene(EXAMPLES / "footing_months.toml")


def _colour_bar_axes(fig, ax):
    (cax,) = [a for a in fig.axes if a is not ax]
    return cax


def test_a_footing_scene_shows_the_footing_settlement_and_its_load_settlement_not_an_empty_load_panel():
    scene = _footing_scene()
    assert scene.footings and not scene.loads
    res = _history(scene)
    fig = plotting.plot_settlement(res, None)
    texts = [t.get_text() for a in fig.axes for t in a.texts]
    assert not any("no surface load" in t for t in texts)
    by_label = {ln.get_label(): (a, ln) for a in fig.axes for ln in a.get_lines()}
    ax, ln = by_label["footing strip"]  # the footing's settlement-time curve
    assert ax.get_ylabel() == "settlement [mm]"
    np.testing.assert_allclose(ln.get_ydata(), 1e3 * res.footing_settlement[:, 0])
    ax_q, ln_q = by_label["footing strip (mean pressure)"]  # the load panel: the footing's pressure
    assert ax_q.get_ylabel() == "load [kPa]"
    np.testing.assert_allclose(ln_q.get_ydata(), res.footing_force[:, 0] / 1.0)
    (ax_ls,) = [a for a in fig.axes if a.get_xlabel() == "footing settlement [mm]"]
    assert ax_ls.get_ylabel() == "mean pressure under the footing [kPa]"
    assert len(ax_ls.get_lines()[0].get_xdata()) == len(res.times)


def test_the_load_settlement_curve_uses_every_frame():
    scene = _footing_scene()
    res = _history(scene)
    fig = plotting.plot_footing(res, None)
    ax_ls, ax_t = fig.axes
    (ln,) = ax_ls.get_lines()
    assert len(ln.get_xdata()) == len(res.times) == scene.n_frames
    np.testing.assert_allclose(ln.get_xdata(), 1e3 * res.footing_settlement[:, 0])
    np.testing.assert_allclose(ln.get_ydata(), res.footing_force[:, 0] / (scene.footings[0].x1 - scene.footings[0].x0))
    # loading is 1 day of 360: the frames under load are marked, each one
    assert ln.get_marker() == "o"
    assert ax_t.get_xlabel() == "time [day]" and ax_t.get_ylabel() == "footing settlement [mm]"
    np.testing.assert_allclose(ax_t.get_lines()[0].get_xdata(), res.times / 86400.0)


def _deformed(scene, p=None, scale=1e-3):
    x0 = material_points(scene)[0]
    u = scale * np.stack([0.1 * x0[:, 0], -(x0[:, 1].max() - x0[:, 1] + 1.0)], axis=1) / 10.0
    p = np.linspace(0.0, 20.0, len(x0)) if p is None else p
    return x0 + u, u, p


def test_the_colour_bar_has_the_height_of_the_plot():
    for scene in (jmpm.scenes.levee(), _footing_scene(), jmpm.scenes.seed_column()):
        x, u, p = _deformed(scene)
        fig = plotting.plot_deformed(scene, x, u, p, 50.0, None)
        ax = fig.axes[0]
        cax = _colour_bar_axes(fig, ax)
        fig.draw_without_rendering()
        a, c = ax.get_position(), cax.get_position()
        assert c.height == pytest.approx(a.height, rel=1e-3), scene.name
        assert c.y0 == pytest.approx(a.y0, rel=1e-3, abs=1e-4)
        assert c.x0 > a.x1  # beside the plot, not over it


def test_a_slope_is_drawn_with_its_straight_outline_not_stair_steps():
    """The drawn body (at zero displacement) covers exactly the bodies' area, and every point of
    the slope's outline is a vertex of the drawing: the edge is the slope's straight line."""
    scene = jmpm.scenes.levee()
    x0 = material_points(scene)[0]
    fig = plotting.plot_deformed(scene, x0, np.zeros_like(x0), np.ones(len(x0)), 0.0, None, magnification=1.0)
    (tri,) = [c for c in fig.axes[0].collections if c.get_gid() == "body"]
    mesh = tri._triangulation
    t = mesh.get_masked_triangles()
    xy = np.stack([mesh.x, mesh.y], axis=1)[t]
    a, b = xy[:, 1] - xy[:, 0], xy[:, 2] - xy[:, 0]
    area = 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()
    assert area == pytest.approx(25.0 * 5.0 + 0.5 * (2.0 + 10.0) * 4.0, rel=1e-9)
    used = np.unique(t)
    verts = np.stack([mesh.x[used], mesh.y[used]], axis=1)
    # points on the slope from the crest (2, 9) to the toe (10, 5): all on the line x + 2 y = 20
    on_slope = verts[(verts[:, 0] > 2.0) & (verts[:, 1] > 5.0 + 1e-9)]
    edge = on_slope[np.abs(on_slope[:, 0] + 2 * on_slope[:, 1] - 20.0) < 1e-9]
    assert len(edge) >= 8 / 0.25  # at most a quarter cell apart along the slope
    assert np.all(on_slope[:, 0] + 2 * on_slope[:, 1] <= 20.0 + 1e-9)  # nothing drawn beyond it


def test_a_torn_body_is_not_bridged():
    scene = jmpm.scenes.seed_column()
    x0 = material_points(scene)[0]
    u = np.zeros_like(x0)
    u[x0[:, 1] > 5.0, 0] = 3.0  # the upper half slid 3 m: the triangles across the cut are left out
    fig = plotting.plot_deformed(scene, x0 + u, u, np.ones(len(x0)), 0.0, None, magnification=1.0)
    layers = [c for c in fig.axes[0].collections if c.get_gid() in ("body", "body fill")]
    assert len(layers) == 2
    for layer in layers:
        mesh = layer._triangulation
        xy = np.stack([mesh.x, mesh.y], axis=1)[mesh.get_masked_triangles()]
        assert np.max(np.ptp(xy[:, :, 0], axis=1)) < 3.0, layer.get_gid()


def test_where_the_body_mesh_tears_the_points_own_triangles_fill_beneath_it():
    """A slip along y = 2.5 m in the levee's foundation, the soil above it moved 2 m: the reference
    mesh tears across the slip, the drawn points' own triangles close the gap there."""
    scene = jmpm.scenes.levee()
    x0 = material_points(scene)[0]
    u = np.zeros_like(x0)
    u[x0[:, 1] > 2.5, 0] = 2.0
    fig = plotting.plot_deformed(scene, x0 + u, u, np.ones(len(x0)), 0.0, None, magnification=1.0)
    layers = {c.get_gid(): c._triangulation for c in fig.axes[0].collections if c.get_gid()}

    def across(mesh):
        y = mesh.y[mesh.get_masked_triangles()]
        return int(np.sum((y.min(axis=1) < 2.5) & (y.max(axis=1) > 2.5)))

    assert across(layers["body"]) == 0
    assert across(layers["body fill"]) > 2 * (25.0 - 2.0) / 0.25 * 0.9  # two triangles per point spacing


def test_a_constant_field_gets_colour_limits_that_mean_something():
    scene = jmpm.scenes.levee()
    x0 = material_points(scene)[0]
    fig = plotting.plot_plastic_strain(scene, x0, np.zeros(len(x0)), 10.0, None)
    ax = fig.axes[0]
    (art,) = [c for c in ax.collections if c.get_gid() == "body"]
    assert art.get_clim() == (0.0, 1e-3)
    assert "zero everywhere" in _colour_bar_axes(fig, ax).get_ylabel()
    x, u, _ = _deformed(scene)
    fig = plotting.plot_deformed(scene, x, u, np.full(len(x), 5.0), 10.0, None)
    ax = fig.axes[0]
    (art,) = [c for c in ax.collections if c.get_gid() == "body"]
    assert art.get_clim() == pytest.approx((4.95, 5.05))
    assert "constant: 5" in _colour_bar_axes(fig, ax).get_ylabel()
    # a field that varies keeps its range (plastic strain from 0)
    fig = plotting.plot_plastic_strain(scene, x0, np.linspace(0.01, 0.2, len(x0)), 10.0, None)
    (art,) = [c for c in fig.axes[0].collections if c.get_gid() == "body"]
    assert art.get_clim() == pytest.approx((0.0, 0.2))


def test_the_reference_lines_are_visible_and_in_the_legend_not_in_the_title():
    scene = jmpm.scenes.seed_column()
    res = _history(scene)
    fig = plotting.plot_pressures(res, None, theory=jmpm.analytic.Terzaghi.for_scene(scene))
    (ax,) = fig.axes
    assert "dashed" not in ax.get_title()
    solid = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
    dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    assert len(solid) == len(dashed) == len(scene.sensors)
    # drawn over the solver's lines, in a darker shade of the sensor's colour, thick enough to show
    assert min(ln.get_zorder() for ln in dashed) > max(ln.get_zorder() for ln in solid)
    for s, d in zip(solid, dashed):
        rgb_s, rgb_d = np.array(matplotlib.colors.to_rgb(s.get_color())), np.array(matplotlib.colors.to_rgb(d.get_color()))
        assert np.all(rgb_d <= rgb_s) and rgb_d.sum() < 0.7 * rgb_s.sum() and d.get_linewidth() >= 1.2
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "Terzaghi (dashed, darker)" in legend and "MPM-FDM (solid)" in legend
    fig = plotting.plot_settlement(res, None, theory=jmpm.analytic.Terzaghi.for_scene(scene))
    (ln,) = [ln for a in fig.axes for ln in a.get_lines() if ln.get_label() == "Terzaghi (1D theory)"]
    assert ln.get_zorder() > 2 and ln.get_linestyle() == "--"


def test_the_piezometer_legend_says_what_its_numbers_are():
    scene = jmpm.scenes.strip_footing()
    fig = plotting.plot_pressures(_history(scene), None)
    legend = fig.axes[0].get_legend()
    assert legend.get_title().get_text() == "piezometer at (x, y) [m] (initial position)"
    x, y = scene.sensor_positions[0]
    assert legend.get_texts()[0].get_text() == f"({x:g}, {y:g})"


def _calibration(scene):
    t = np.asarray(scene.frame_times, float)
    obs = [Series("settlement", 0, t, 0.01 * np.sqrt(t / t[-1]), sigma=1e-4),
           Series("pressure", 0, t, 10.0 * np.exp(-t / t[-1]), sigma=0.1)]
    cal = SimpleNamespace(loss_history=[10.0, 1.0, 0.1], param_history=[{"k": 1.0, "E": 2.0}] * 3, names=("k", "E"),
                          fitted={"k": 1.0, "E": 2.0}, std_errors={"k": 0.1, "E": 0.2})
    return cal, obs


def _all_figures():
    footing, column, levee = _footing_scene(), jmpm.scenes.seed_column(), jmpm.scenes.levee()
    theory = jmpm.analytic.Terzaghi.for_scene(column)
    x, u, p = _deformed(levee)
    cal, obs = _calibration(column)
    yield "settlement (footing)", plotting.plot_settlement(_history(footing), None)
    yield "settlement (column)", plotting.plot_settlement(_history(column), None, theory=theory)
    yield "pressures", plotting.plot_pressures(_history(column), None, theory=theory)
    yield "isochrones", plotting.plot_isochrones(_history(column), None, theory=theory)
    yield "footing", plotting.plot_footing(_history(footing), None)
    yield "deformed", plotting.plot_deformed(levee, x, u, p, 10.0, None)
    yield "plastic strain", plotting.plot_plastic_strain(levee, x, np.abs(p) * 1e-3, 10.0, None, u=u)
    yield "calibration", plotting.plot_calibration(cal, column, obs, _history(column), None)


def test_every_axis_is_labelled_with_its_unit():
    for name, fig in _all_figures():
        for ax in fig.axes:
            labels = [lb for lb in (ax.get_xlabel(), ax.get_ylabel()) if lb]
            assert labels, f"{name}: an axis without a label"
            if ax.get_lines():  # a plot, not a colour bar: both axes labelled
                assert len(labels) == 2, f"{name}: {labels}"
            for label in labels:
                assert UNIT.search(label), f"{name}: axis label {label!r} has no [unit]"


def test_the_calibration_plot_keeps_mm_and_kpa_on_separate_axes():
    column = jmpm.scenes.seed_column()
    cal, obs = _calibration(column)
    fig = plotting.plot_calibration(cal, column, obs, _history(column), None)
    ylabels = [a.get_ylabel() for a in fig.axes]
    assert "settlement [mm]" in ylabels and "excess pore pressure [kPa]" in ylabels
    for a in fig.axes:
        assert not ("mm" in a.get_ylabel() and "kPa" in a.get_ylabel())


@pytest.mark.parametrize("t_end, unit", [(200.0, "s"), (3000.0, "min"), (4 * 3600.0, "h"), (360 * 86400.0, "day"),
                                          (2 * 365.25 * 86400.0, "year")])
def test_the_time_unit_follows_the_run_length(t_end, unit):
    assert plotting.pick_time_unit(t_end)[0] == unit
    assert plotting.pick_time_unit(t_end, "s") == ("s", 1.0)


def test_a_two_year_run_is_plotted_in_years_and_the_unit_can_be_chosen():
    scene = jmpm.load_scene(EXAMPLES / "embankment_years.toml")
    assert scene.t_end == 730 * 86400.0
    res = _history(scene)
    for fn in (plotting.plot_settlement, plotting.plot_pressures):
        fig = fn(res, None)
        ax = [a for a in fig.axes if a.get_xlabel().startswith("time")][-1]
        assert ax.get_xlabel() == "time [year]"
        t_last = max(np.max(np.asarray(ln.get_xdata(), float)) for ln in ax.get_lines())
        assert t_last == pytest.approx(scene.t_end / (365.25 * 86400.0))
        assert ax.get_xaxis().get_major_formatter().get_offset() == ""
        fig = fn(res, None, time_unit="day")
        ax = [a for a in fig.axes if a.get_xlabel().startswith("time")][-1]
        assert ax.get_xlabel() == "time [day]"
    with pytest.raises(ValueError, match="time_unit"):
        plotting.plot_settlement(res, None, time_unit="week")


def test_the_figures_are_written_as_png(tmp_path):
    scene = _footing_scene()
    path = plotting.plot_footing(_history(scene), str(tmp_path / "f.png"))
    assert path == str(tmp_path / "f.png")
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_fem_comparison_has_time_in_engineering_units_and_says_its_line_styles_in_the_legend():
    scene = jmpm.scenes.seed_column()
    res = _history(scene)
    ref = {"times": res.times, "settlements": res.settlements, "pore_pressure": res.pore_pressure}
    fig = plot_compare(res, ref, scene, None, theory=jmpm.analytic.Terzaghi.for_scene(scene))
    a1, a2 = fig.axes
    assert a1.get_xlabel() == a2.get_xlabel() == "time [min]"
    assert a2.get_ylabel() == "excess pore pressure [kPa]"
    legend = a2.get_legend()
    assert legend.get_title().get_text() == "piezometer at (x, y) [m] (initial position)"
    assert "FEM reference (dotted)" in [t.get_text() for t in legend.get_texts()]


def test_a_scene_without_loads_or_footings_gets_no_empty_load_panel():
    scene = jmpm.scenes.granular_collapse()
    assert not scene.loads and not scene.footings
    fig = plotting.plot_settlement(_history(scene), None)
    (ax,) = fig.axes
    assert ax.get_ylabel() == "settlement [mm]" and not ax.texts
