"""TOML scene files, HDF5 round trips and the ParaView export."""

import glob
import os
import tomllib

import numpy as np
import pytest

import jmpm
from jmpm import io
from jmpm.cli import main
from jmpm.problem.scenefile import dump_scene, scene_from_dict, scene_from_text

EXAMPLES = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "..", "examples", "*.toml")))


def test_examples_include_the_builtins_and_a_levee():
    names = {os.path.basename(p)[:-5] for p in EXAMPLES}
    assert {"seed_column", "terzaghi", "strip_footing", "bank_load", "levee"} <= names


SLOW_EXAMPLES = ("levee_failure.toml", "trial_embankment.toml", "embankment_failure.toml", "footing_months.toml",
                 "triaxial_undrained.toml")
# CI time (the second and third are loaded, round-tripped and run in tests/verification/test_trial_embankment.py,
# test_embankment_failure.py; footing_months' force-controlled implicit footing on saturated soil in
# tests/verification/test_implicit_footing.py, and it is parsed and refused by tests/io_cli/test_fem_cli.py; the
# undrained triaxial's implicit Cam-Clay shearing in tests/verification/test_cell_pressure.py, which round-trips it)


@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.slow) if p.endswith(SLOW_EXAMPLES) else p
                                  for p in EXAMPLES], ids=lambda p: os.path.basename(p))
def test_example_parses_runs_and_round_trips(path, tmp_path):
    scene = jmpm.load_scene(path)
    assert scene_from_dict(tomllib.loads(dump_scene(scene))) == scene
    short = scene.replace(t_end=2 * 0.08, output_interval=0.08, dt="auto", output=jmpm.OutputOptions(save_fields=True))
    r = jmpm.simulate(jmpm.Params(), short)
    out = str(tmp_path / "r.h5")
    io.save(r, out)
    back = io.load(out)
    assert back["attrs"]["complete"]
    for name in ("times", "settlements", "pore_pressure"):
        np.testing.assert_array_equal(back[name], np.asarray(getattr(r, name)))
    for k, v in r.fields.items():
        np.testing.assert_array_equal(back["fields"][k], np.asarray(v))


BASE = """
t_end = 1.0
output_interval = 0.5
dt = 0.01
[grid]
cell_size = 0.5
shape = [2, 4]
[[bodies]]
rectangle = [0.0, 0.0, 1.0, 1.5]
[material]
E = 4350.0
[[loads]]
x0 = 0.0
x1 = 1.0
step = { q = 10.0 }
"""


@pytest.mark.parametrize(
    "change, message",
    [
        (("t_end = 1.0", "t_end = 1.0\ncolour = 3"), r"unknown key 'colour'"),
        (("E = 4350.0", "E = \"stiff\""), r"material.E must be kPa"),
        (("E = 4350.0", "E = -10.0"), r"material.E .*must be > 0 kPa"),
        (("E = 4350.0", "E = 4350.0\nnu = 0.5"), r"material.nu"),
        (("rectangle = [0.0, 0.0, 1.0, 1.5]", "rectangle = [0.0, 0.0, 3.0, 1.5]"), r"outside the grid"),
        (("x0 = 0.0\nx1 = 1.0", "x0 = 2.0\nx1 = 3.0"), r"loads\[0\].*not entirely on a body"),
        (("t_end = 1.0", "t_end = 1.2"), r"t_end \(1.2 s\) must be a whole number of output intervals"),
        (("rectangle = [0.0, 0.0, 1.0, 1.5]", "polygon = [1.0, 2.0, 3.0]"), r"polygon vertex 0"),
        (("t_end = 1.0", "t_end = 1.0\nsensors = [[0.5, 1.9]]"), r"sensors\[0\].*not in the soil"),
        (("[material]", "[material]\nshear = 1"), r"unknown key 'material.shear'"),
        (("dt = 0.01", 'dt = 0.01\n[integrator]\nkind = "semi"'), r"integrator.kind must be one of 'explicit', 'implicit'"),
        (("dt = 0.01", 'dt = 0.01\n[integrator]\nkind = "implicit"\n[integrator.newton]\ntol = 2.0'),
         r"\[integrator.newton\] Newton.tol must be in \(0, 1\), got 2.0"),
        (("dt = 0.01", "dt = 0.01\n[pressure_solver]\ntolerance = 1e-6"), r"unknown key 'pressure_solver.tolerance'"),
        (("dt = 0.01", 'dt = 0.01\n[pressure_solver]\npreconditioner = "lu"'), r"CG.preconditioner must be one of"),
        (("dt = 0.01", "dt = 0.01\n[solver]\ncg_tol = 1e-6"), r"\[solver\] is split into"),
        (("step = { q = 10.0 }", "ramp = { q = 10, tramp = 5 }"), r"unknown key 'tramp' in loads\[0\]\.ramp; expected q, t_ramp"),
        (("step = { q = 10.0 }", "table = { time = [0.0], values = [1.0] }"),
         r"unknown key 'time' in loads\[0\]\.table; expected times, values"),
        (("step = { q = 10.0 }", "step = { load = 10.0 }"), r"unknown key 'load' in loads\[0\]\.step; expected q"),
        (("step = { q = 10.0 }", "ramp = { q = 10.0 }"), r"loads\[0\]\.ramp needs t_ramp \(keys: q, t_ramp\)"),
        (("step = { q = 10.0 }", "step = { q = 10.0 }\n[[footings]]\nx0 = 0.0\nx1 = 1.0\nramp = { q = 1e-3, tramp = 1 }"),
         r"unknown key 'tramp' in footings\[0\]\.ramp; expected q, t_ramp"),
    ],
)
def test_bad_scene_files_name_the_file_and_field_and_exit_nonzero(tmp_path, capsys, change, message):
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace(*change))
    with pytest.raises(jmpm.ConfigError, match=message) as e:
        jmpm.load_scene(path)
    assert str(path) in str(e.value)
    out = tmp_path / "bad.h5"
    assert main(["run", str(path), "--out", str(out)]) == 2
    assert "error" in capsys.readouterr().err
    assert not out.exists()  # nothing that could pass for a result


def test_unreadable_and_invalid_files(tmp_path):
    with pytest.raises(jmpm.ConfigError, match="cannot read"):
        jmpm.load_scene(tmp_path / "none.toml")
    bad = tmp_path / "syntax.toml"
    bad.write_text("[grid\ncell_size = ")
    with pytest.raises(jmpm.ConfigError, match="not valid TOML"):
        jmpm.load_scene(bad)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe[grid]\x89")
    with pytest.raises(jmpm.ConfigError, match="not a TOML scene file"):
        jmpm.load_scene(binary)


def test_vtk_export_opens_with_meshio(tmp_path):
    meshio = pytest.importorskip("meshio")
    out = str(tmp_path / "run.h5")
    assert main(["run", "strip_footing", "--cell-size", "1.0", "--t-end", "0.32", "--output-interval", "0.16",
                 "--fields", "--out", out]) == 0
    assert main(["export", out, "--vtk", str(tmp_path / "vtk")]) == 0
    scene = jmpm.scenes.strip_footing(cell_size=1.0)
    n_p = jmpm.discretize(scene).x0_p.shape[0]
    m = meshio.read(tmp_path / "vtk" / "particles_00002.vtu")
    assert m.points.shape == (n_p, 3)
    assert {"material_id", "displacement_m", "excess_pore_pressure_kPa", "effective_stress_kPa", "total_stress_kPa",
            "volume_m2"} <= set(m.point_data)
    run = io.load(out)
    np.testing.assert_array_equal(np.ravel(m.point_data["excess_pore_pressure_kPa"]), run["fields"]["p"][2])  # binary: every digit
    np.testing.assert_array_equal(m.points[:, :2], run["fields"]["x"][2])
    assert np.abs(run["fields"]["p"][2]).max() > 0
    c = meshio.read(tmp_path / "vtk" / "cells_00002.vtu")
    assert c.cell_data["excess_pore_pressure_kPa"][0].shape[0] == scene.grid.shape[0] * scene.grid.shape[1]
    pvd = (tmp_path / "vtk" / "particles.pvd").read_text()
    assert pvd.count("<DataSet") == 3 and 'timestep="0"' in pvd  # frames at t = 0, 0.16, 0.32 s
    assert not [p for p in os.listdir(tmp_path / "vtk") if p.endswith(".partial")]


def test_plots_of_a_2d_run_with_fields(tmp_path, capsys):
    out = str(tmp_path / "strip.h5")
    assert main(["run", "strip_footing", "--cell-size", "1.0", "--t-end", "0.48", "--output-interval", "0.16",
                 "--fields", "--out", out]) == 0
    figs = tmp_path / "figs"
    assert main(["plot", out, "--out", str(figs), "--time", "0.3"]) == 0
    names = sorted(os.listdir(figs))
    assert names == ["strip_deformed.png", "strip_pressure.png", "strip_settlement.png"]  # no isochrones in 2D
    assert all(os.path.getsize(figs / n) > 5000 for n in names)
    capsys.readouterr()
    assert main(["plot", out, "--out", str(figs), "--frame", "9"]) == 2
    assert "--frame 9 is not in the file's 4 frames" in capsys.readouterr().err
    assert main(["plot", out, "--out", str(figs), "--time", "5"]) == 2
    assert "outside the saved" in capsys.readouterr().err


PLATE = """
t_end = 0.4
output_interval = 0.2
water = false
[grid]
cell_size = 0.5
shape = [2, 10]
[[bodies]]
rectangle = [0.0, 0.0, 1.0, 4.0]
[material]
E = 10000.0
rho = 1.8
[[rigid_bodies]]
name = "plate"
polygon = [[-0.5, 4.0], [1.5, 4.0], [1.5, 5.0], [-0.5, 5.0]]
velocity = [0.0, { table = { times = [0.0, 0.2, 0.4], values = [-0.04, -0.04, 0.0] } }]
sensors = [[0.5, 4.0]]
"""


def test_a_rigid_body_in_a_scene_file_is_the_python_one_and_its_run_file_states_its_units(tmp_path):
    """[[rigid_bodies]] reads as the `jmpm.RigidBody` built in Python, dumps and reads back equal, and
    the run of the file writes the body's reports with their units and what they hold."""
    scene = scene_from_text(PLATE)
    body = jmpm.RigidBody(jmpm.Polygon(((-0.5, 4.0), (1.5, 4.0), (1.5, 5.0), (-0.5, 5.0))),
                          velocity=(0.0, jmpm.Table((0.0, 0.2, 0.4), (-0.04, -0.04, 0.0))), sensors=((0.5, 4.0),),
                          name="plate")
    assert scene.boundary == (body,)
    assert scene_from_dict(tomllib.loads(dump_scene(scene))) == scene
    drained = scene_from_text(PLATE.replace('name = "plate"', 'name = "plate"\ndrained = true'))
    assert drained.boundary[0].drained and not scene.boundary[0].drained
    assert scene_from_dict(tomllib.loads(dump_scene(drained))) == drained
    constant = scene_from_text(PLATE.replace("velocity = [0.0, {", "velocity = [0.0, -0.04] # {"))
    assert constant.boundary[0].velocity == (jmpm.Step(0.0), jmpm.Step(-0.04))
    assert scene_from_dict(tomllib.loads(dump_scene(constant))) == constant
    r = jmpm.simulate(jmpm.Params(), scene)
    out = str(tmp_path / "plate.h5")
    io.save(r, out)
    back = io.load(out)
    np.testing.assert_array_equal(back["boundary"]["plate"]["force"], np.asarray(r.boundary["plate"]["force"]))
    assert np.asarray(r.boundary["plate"]["force"])[-1, 1] > 0  # pushed down: the soil pushes back up
    import h5py  # (only this test reads the attributes themselves)

    with h5py.File(out) as f:
        assert f["boundary/plate/force"].attrs["units"] == "kN/m"
        assert f["boundary/plate/displacement"].attrs["units"] == "m"
        assert "y up" in f["boundary/plate/force"].attrs["description"]
        assert f["boundary/plate/pore_pressure"].attrs["units"] == "kPa"
    assert back["boundary"]["plate"]["pore_pressure"].shape == (len(r.times), 1)


@pytest.mark.parametrize("change, message", [
    (("velocity = [0.0, {", "velocity = [{"), r"rigid_bodies\[0\].velocity must be \[vx, vy\]"),
    (("velocity = [0.0, {", 'velocity = ["fast", {'), r"rigid_bodies\[0\].velocity's x component must be a number"),
    (("{ table = { times", "{ tabel = { times"), r"velocity's y component must be a number \(m/s\) or an inline table"),
    (('name = "plate"\npolygon', 'name = "plate"\noutline'), r"unknown key 'rigid_bodies\[0\].outline'"),
    (('name = "plate"', 'name = "plate"\nrough = 1'), r"rigid_bodies\[0\].rough must be true or false"),
    (('name = "plate"', 'name = "plate"\ndrained = "yes"'), r"rigid_bodies\[0\].drained must be true"),
])
def test_bad_rigid_bodies_are_refused_naming_the_key(tmp_path, change, message):
    path = tmp_path / "bad.toml"
    path.write_text(PLATE.replace(*change))
    with pytest.raises(jmpm.ConfigError, match=message) as e:
        jmpm.load_scene(path)
    assert str(path) in str(e.value)
