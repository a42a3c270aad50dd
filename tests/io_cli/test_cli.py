"""The command line: run with frames written as they come, info, plot, errors, kill and resume, and
run files that are data only."""

import os
import shutil
import signal
import subprocess
import sys
import warnings

import h5py
import numpy as np
import pytest

import jmpm
from jmpm import io
from jmpm.cli import main
from jmpm.io import hdf5

RUN = ["run", "seed_column", "--t-end", "60", "--output-interval", "10", "--chunk", "2"]


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """A finished 60 s seed_column run file (frames at 0, 10, ..., 60 s)."""
    out = str(tmp_path_factory.mktemp("run") / "run.h5")
    assert main(RUN + ["--out", out]) == 0
    return out


def test_run_info_plot_round_trip(small_run, tmp_path, capsys):
    run = io.load(small_run)
    assert run["attrs"]["complete"] and run["attrs"]["frames_done"] == 7
    assert run["attrs"]["precision"] == "float64"
    np.testing.assert_allclose(run["times"], [0, 10, 20, 30, 40, 50, 60])
    assert run["settlements"].shape == (7, 1) and run["pore_pressure"].shape == (7, 10)
    assert run["settlements"][0, 0] == 0 and np.all(run["pore_pressure"][0] == 0)  # at rest at t = 0
    assert np.all(np.diff(run["settlements"][:, 0]) > 0)
    scene = jmpm.scenes.seed_column(t_end=60.0, output_interval=10.0)
    assert run["scene"] == scene.replace(dt=scene.time_step)  # the file keeps the dt that ran
    assert main(["info", small_run]) == 0
    assert "complete: True" in capsys.readouterr().out
    assert main(["plot", small_run, "--out", str(tmp_path)]) == 0
    for name in ("run_settlement.png", "run_pressure.png", "run_isochrones.png"):
        assert os.path.getsize(tmp_path / name) > 1000
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".partial")]


def test_chunked_run_equals_one_simulate_call(small_run):
    scene = jmpm.scenes.seed_column(t_end=60.0, output_interval=10.0)
    r = jmpm.simulate(jmpm.Params(), scene)
    np.testing.assert_allclose(io.load(small_run)["settlements"], np.asarray(r.settlements), rtol=1e-12)


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jmpm: error: "), err
    return err[0]


def _rc(args) -> int:
    """main's exit status, whether it returns it or argparse exits with it."""
    try:
        return main(args)
    except SystemExit as e:
        return e.code


@pytest.mark.parametrize("args, message", [
    (["run", "seed_column", "--t-end", "20", "--dt", "0.05"], "stability limit"),
    (["run", "seed_column", "--t-end", "20", "--dt", "5e-6"], r"gamma\*dt - k/g"),  # dt too small for k
    (["run", "seed_column", "--t-end", "20", "--E", "-5"], r"params\.E"),
    (["run", "seed_column", "--t-end", "20", "--k=-1e-5"], r"params\.k \(permeability\)"),
    (["run", "seed_column", "--t-end", "20", "--k", "-1e-5"], r"params\.k \(permeability\)"),  # spaced: a value
    (["run", "seed_column", "--t-end", "20", "--E", "-5E3"], r"params\.E"),
    (["run", "seed_column", "--t-end", "20", "--nu", "-.3"], r"params\.nu"),
    (["run", "seed_column", "--t-end", "20", "--cell-size", "-0.5"], r"grid\.cell_size must be > 0"),
    (["run", "seed_column", "--t-end", "-20"], r"t_end must be > 0"),
    (["run", "seed_column", "--output-interval", "-1e1"], r"output_interval must be > 0"),
    (["run", "seed_column", "--t-end", "20", "--chunk", "-2"], r"--chunk must be > 0"),
    (["run", "seed_column", "--dt", "fast"], "--dt must be a time step"),
    (["run", "seed_column", "--t-end", "25"], "whole number of output intervals"),
    (["run", "nosuchscene"], "unknown scene"),
    (["run", "examples/seed_column.toml", "--cell-size", "0.3"],
     r"--cell-size 0\.3: the grid's extent 0\.5 m x 10\.5 m is not a whole number of 0\.3 m cells"),
    (["run", "src/jmpm/data/terzaghi.h5"], r"terzaghi\.h5 is an HDF5 file, not a TOML scene file: read a run file "
                                           r"with jmpm info"),
    (["fem", "seed_column", "--points-per-cell", "2"], "unrecognized arguments: --points-per-cell"),
    (["fem", "seed_column", "--integrator", "implicit"], "unrecognized arguments: --integrator"),
    (["fem", "seed_column", "--refine", "0"], r"--refine must be > 0"),
    (["fem", "examples/footing_months.toml"], r"elasto-plastic FEM reference is drained.*'footing_months'"),
    (["fem", "examples/levee.toml"], r"single rectangular body"),
    (["run", "seed_column", "--no-such-option"], "unrecognized arguments"),
])
def test_user_errors_give_one_line_exit_2_and_leave_no_file(tmp_path, capsys, monkeypatch, args, message):
    import re

    monkeypatch.chdir(os.path.join(os.path.dirname(__file__), "..", ".."))
    out = tmp_path / "bad.h5"
    assert _rc(args + ["--out", str(out)]) == 2
    assert re.search(message, _one_error_line(capsys))
    assert not out.exists() and os.listdir(tmp_path) == []


def test_outputs_that_cannot_be_written(tmp_path, capsys, small_run):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    assert main(RUN + ["--out", str(blocker / "run.h5")]) == 2
    assert "is a file, not a folder" in _one_error_line(capsys)
    assert main(RUN + ["--out", "/proc/jmpm-no-such-folder/run.h5"]) == 2  # unwritable, also as root
    assert "cannot write" in _one_error_line(capsys)
    assert main(["info", str(tmp_path / "missing.h5")]) == 2
    assert "does not exist" in _one_error_line(capsys)
    assert main(["plot", small_run, "--out", str(blocker)]) == 2
    assert "is a file" in _one_error_line(capsys)
    assert main(["export", small_run, "--vtk", str(tmp_path / "vtk")]) == 2
    assert "no field frames" in _one_error_line(capsys)


def test_an_existing_run_file_is_kept_unless_force(tmp_path, capsys, small_run):
    out = tmp_path / "run.h5"
    shutil.copy(small_run, out)
    before = out.read_bytes()
    assert main(RUN + ["--out", str(out)]) == 2
    assert "--force" in _one_error_line(capsys)
    assert out.read_bytes() == before
    assert main(RUN + ["--out", str(out), "--force"]) == 0
    assert io.load(str(out))["attrs"]["complete"]


PAYLOAD = ("[c for c in ().__class__.__base__.__subclasses__() if c.__name__ == '_wrap_close'][0]"
           ".__init__.__globals__['system']('touch {marker}')")


def _crafted_files(folder, good):
    """Run files an attacker or a crash could hand over: code where the scene should be, a
    truncated file, a foreign HDF5 file, inconsistent shapes, a checkpoint of the wrong shape."""
    marker = folder / "PWNED"
    files = {}
    old = folder / "old_style.h5"  # the scene as a Python repr: a reader that eval'ed it would run code
    shutil.copy(good, old)
    with h5py.File(old, "a") as f:
        del f.attrs["scene_toml"]
        f.attrs["scene"] = PAYLOAD.format(marker=marker)
    files["old_style"] = old
    code = folder / "code_in_toml.h5"
    shutil.copy(good, code)
    with h5py.File(code, "a") as f:
        f.attrs["scene_toml"] = PAYLOAD.format(marker=marker)
    files["code_in_toml"] = code
    trunc = folder / "truncated.h5"
    data = open(good, "rb").read()
    trunc.write_bytes(data[: len(data) // 3])
    files["truncated"] = trunc
    foreign = folder / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.arange(3)
    files["foreign"] = foreign
    shapes = folder / "shapes.h5"
    shutil.copy(good, shapes)
    with h5py.File(shapes, "a") as f:
        del f["pore_pressure"]
        f["pore_pressure"] = np.zeros((3, 2))
    files["shapes"] = shapes
    params = folder / "params.h5"
    shutil.copy(good, params)
    with h5py.File(params, "a") as f:
        f.attrs["params"] = '{"E": "__import__(\'os\')"}'
    files["params"] = params
    return marker, files


def test_crafted_or_damaged_run_files_never_run_code(tmp_path, capsys):
    good = tmp_path / "partial.h5"
    assert main(["run", "seed_column", "--t-end", "40", "--output-interval", "10", "--chunk", "1",
                 "--out", str(good)]) == 0
    with h5py.File(good, "a") as f:  # make it resumable
        f.attrs["complete"] = False
    ckpt = tmp_path / "checkpoint.h5"
    shutil.copy(good, ckpt)
    with h5py.File(ckpt, "a") as f:
        del f["checkpoint/u_p"]
        f["checkpoint/u_p"] = np.zeros((3, 3))
    capsys.readouterr()
    marker, files = _crafted_files(tmp_path, good)
    files["checkpoint"] = ckpt
    for kind, path in files.items():
        commands = [["info", str(path)], ["plot", str(path), "--out", str(tmp_path / "figs")],
                    ["export", str(path), "--vtk", str(tmp_path / "vtk")], ["run", "seed_column", "--out", str(path),
                                                                            "--resume"]]
        if kind == "checkpoint":
            commands = [["run", "seed_column", "--out", str(path), "--resume"]]
        for cmd in commands:
            assert main(cmd) == 2, (kind, cmd)
            line = _one_error_line(capsys)
            assert str(path) in line, line
    assert not marker.exists()


def test_no_eval_exec_or_pickle_in_the_package():
    root = os.path.join(os.path.dirname(jmpm.__file__))
    bad = ("eval(", "exec(", "pickle", "allow_pickle", "__import__(", "literal_eval")
    for folder, _, names in os.walk(root):
        for n in names:
            if n.endswith(".py"):
                text = open(os.path.join(folder, n)).read()
                for word in bad:
                    assert word not in text, f"{word!r} in {os.path.join(folder, n)}"


def test_killed_run_keeps_its_frames_and_resumes_to_the_same_answer(tmp_path):
    import re

    args = ["run", "seed_column", "--t-end", "300", "--output-interval", "10", "--chunk", "1", "--progress"]
    out = str(tmp_path / "killed.h5")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "jmpm.cli"] + args + ["--out", out], stderr=subprocess.PIPE,
                            env=env)
    buf = b""
    while True:  # tqdm's "n/total": kill once at least six frames are written
        ch = proc.stderr.read(1)
        if not ch:
            break
        buf += ch
        m = re.findall(rb" (\d+)/31 ", buf[-40:])
        if m and int(m[-1]) >= 6:
            break
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = io.load(out)
    assert not partial["attrs"]["complete"], buf[-300:]
    done = partial["attrs"]["frames_done"]
    assert 6 <= done < 31 and len(partial["times"]) == done
    assert main(["run", "seed_column", "--out", out, "--resume"]) == 0
    resumed = io.load(out)
    assert resumed["attrs"]["complete"] and len(resumed["times"]) == 31
    full = str(tmp_path / "full.h5")
    assert main(args[:-1] + ["--out", full]) == 0
    np.testing.assert_allclose(resumed["settlements"], io.load(full)["settlements"], rtol=1e-12)
    np.testing.assert_allclose(resumed["pore_pressure"], io.load(full)["pore_pressure"], rtol=1e-10, atol=1e-12)


def test_a_run_stopped_in_its_first_chunk_holds_the_frame_at_t_0(small_run, tmp_path, monkeypatch, capsys):
    class Stopped:  # the time loop, stopped while it compiles or runs its first chunk
        def lower(self, *args):
            raise KeyboardInterrupt

        def __call__(self, *args):
            raise KeyboardInterrupt

    out = str(tmp_path / "stopped.h5")
    with monkeypatch.context() as m:
        m.setattr(sys.modules["jmpm.run.simulate"], "run_model", Stopped())  # the module, not jmpm.run.simulate()
        assert main(RUN + ["--out", out]) == 130
    run = io.load(out)
    assert not run.complete and run.attrs["frames_done"] == 1
    np.testing.assert_array_equal(run.times, [0.0])
    assert run.settlements[0, 0] == 0 and np.all(run.pore_pressure[0] == 0)  # at rest at t = 0
    capsys.readouterr()
    assert main(["info", out]) == 0
    assert "frames    1 of 7  complete: False" in capsys.readouterr().out
    with warnings.catch_warnings():  # the time axes run to t_end, not from 0 to 0
        warnings.filterwarnings("error", message=".*identical low and high xlims")
        assert main(["plot", out, "--out", str(tmp_path / "plots")]) == 0
    assert os.path.getsize(tmp_path / "plots" / "stopped_settlement.png") > 1000
    assert main(["run", "seed_column", "--out", out, "--resume"]) == 0
    resumed = io.load(out)
    assert resumed.complete
    np.testing.assert_allclose(resumed.settlements, io.load(small_run).settlements, rtol=1e-12)


def test_float32_is_explicit_and_recorded(tmp_path):
    out = str(tmp_path / "f32.h5")
    assert main(RUN + ["--out", out, "--float32"]) == 0
    run = io.load(out)
    assert run["attrs"]["precision"] == "float32"
    r64 = jmpm.simulate(jmpm.Params(), jmpm.scenes.seed_column(t_end=60.0, output_interval=10.0))
    assert r64.precision == "float64"
    np.testing.assert_allclose(run["settlements"][1:], np.asarray(r64.settlements)[1:], rtol=2e-3)


def _help(args, capsys) -> str:
    with pytest.raises(SystemExit) as e:
        main(args + ["--help"])
    assert e.value.code == 0
    return capsys.readouterr().out


def test_every_argument_has_help(capsys):
    text = _help(["compare"], capsys)
    assert "rest" not in text
    for option in ("scene", "--out", "--dt", "--fresh-fem", "--refine", "--fem-dt"):
        assert option in text, option
    assert ".toml scene file" in text
    for command in ("info", "plot", "export"):
        assert "HDF5 run file written by jmpm run" in _help([command], capsys), command
    fem_help = _help(["fem"], capsys)
    assert "--points-per-cell" not in fem_help and "--integrator" not in fem_help


def test_magnification_must_be_positive(small_run, tmp_path, capsys):
    for bad in ("-3", "0", "-1e-2"):
        assert _rc(["plot", small_run, "--out", str(tmp_path), "--magnification", bad]) == 2
        assert "--magnification must be > 0" in _one_error_line(capsys)
    assert os.listdir(tmp_path) == []


def test_cell_size_and_points_per_cell_apply_to_a_scene_file():
    from types import SimpleNamespace

    from jmpm.cli import _scene

    path = os.path.join(os.path.dirname(__file__), "..", "..", "examples", "seed_column.toml")
    base = jmpm.load_scene(path)
    scene = _scene(SimpleNamespace(scene=path, cell_size=0.25, points_per_cell=3))
    assert scene.grid.cell_size == 0.25 and scene.points_per_cell == 3
    assert scene.grid.shape == (2 * base.grid.shape[0], 2 * base.grid.shape[1])
    assert scene.grid.extent == base.grid.extent


def _fem_scene_file(tmp_path, **changes):
    scene = jmpm.scenes.seed_column(t_end=20.0, output_interval=10.0).replace(**changes)
    path = tmp_path / "column.toml"
    path.write_text(jmpm.dump_scene(scene))
    return str(path)


def test_fem_prints_plain_numbers_and_refuses_what_it_does_not_model(tmp_path, capsys):
    pytest.importorskip("skfem")
    out = str(tmp_path / "ref.h5")
    assert main(["fem", "seed_column", "--t-end", "20", "--output-interval", "10", "--refine", "1",
                 "--out", out]) == 0
    line = capsys.readouterr().out
    assert "np." not in line and "int32" not in line and "int64" not in line, line
    assert "n_u 246" in line, line
    footing = _fem_scene_file(tmp_path, loads=(), gauges=(), footings=(jmpm.RigidFooting(0.0, 0.5, velocity=1e-5),))
    bad = str(tmp_path / "bad.h5")
    assert main(["fem", footing, "--out", bad]) == 2
    assert "a footing on saturated soil is not modelled" in _one_error_line(capsys)
    assert not os.path.exists(bad)


def test_compare_takes_a_scene_file(tmp_path, capsys):
    pytest.importorskip("skfem")
    path = _fem_scene_file(tmp_path, loads=(jmpm.SurfaceLoad(0.0, 0.5, jmpm.Step(50.0)),))
    assert main(["compare", path, "--out", str(tmp_path / "figs"), "--refine", "1"]) == 0
    out = capsys.readouterr().out
    assert "against the fresh FEM" in out and "settlement" in out
    assert os.path.getsize(tmp_path / "figs" / "seed_column_compare.png") > 1000
    assert main(["compare", _fem_scene_file(tmp_path), "--out", str(tmp_path / "figs")]) == 2  # ramp of 1000 s
    assert "raise t_end" in _one_error_line(capsys)


def test_plot_and_csv_files_follow_the_umask(small_run, tmp_path):
    pytest.importorskip("pandas")
    old = os.umask(0o022)
    try:
        assert main(["plot", small_run, "--out", str(tmp_path)]) == 0
        assert main(["export", small_run, "--csv", str(tmp_path / "run.csv")]) == 0
    finally:
        os.umask(old)
    files = [p for p in os.listdir(tmp_path) if p.endswith((".png", ".csv"))]
    assert len(files) >= 4
    for p in files:
        assert os.stat(tmp_path / p).st_mode & 0o777 == 0o644, p


def test_info_shows_footings_and_peak_pressure(small_run, tmp_path, capsys):
    assert main(["info", small_run]) == 0
    out = capsys.readouterr().out
    p = io.load(small_run)["pore_pressure"]
    assert f"peak excess {p.max():.4g} kPa" in out, out
    scene = jmpm.Scene(grid=jmpm.Grid(cell_size=0.5, shape=(2, 10)), bodies=(jmpm.Rectangle(0, 0, 1.0, 4.0),),
                       material=jmpm.Material(E=1.0e4, nu=0.3, rho=1.8), water=False,
                       footings=(jmpm.RigidFooting(0.0, 1.0, velocity=0.01, name="strip"),),
                       t_end=0.2, output_interval=0.1)
    path = tmp_path / "footing.toml"
    path.write_text(jmpm.dump_scene(scene))
    run_file = str(tmp_path / "footing.h5")
    assert main(["run", str(path), "--out", run_file]) == 0
    capsys.readouterr()
    assert main(["info", run_file]) == 0
    out = capsys.readouterr().out
    run = io.load(run_file)
    force, settlement = run["footing_force"][-1, 0], run["footing_settlement"][-1, 0]
    assert settlement > 0 and force > 0
    assert f"footing   strip: at t = 0.2 s force {force:.4g} kN/m, settlement {1e3 * settlement:.4g} mm" in out, out


def test_every_writer_gives_its_files_the_users_mode(tmp_path):
    """`atomic_path` (the run files, `jmpm.io.save`, the VTK export, plots) makes the user's usual mode,
    not the temporary file's 0600."""
    old = os.umask(0o027)
    try:
        with hdf5.atomic_path(str(tmp_path / "out.vtu")) as tmp:
            with open(tmp, "w") as f:
                f.write("x")
    finally:
        os.umask(old)
    assert os.stat(tmp_path / "out.vtu").st_mode & 0o777 == 0o640


def test_times_in_engineering_units(small_run, tmp_path, capsys):
    """`Result.times_in`, `jmpm info` and `jmpm plot --time-unit` read time in the unit asked for (or
    the one the run's length calls for)."""
    r = jmpm.simulate(jmpm.Params(), jmpm.scenes.seed_column(t_end=600.0, output_interval=300.0))
    np.testing.assert_allclose(r.times_in("min"), np.asarray(r.times) / 60.0)
    np.testing.assert_allclose(r.times_in(), np.asarray(r.times) / 60.0)  # 10 minutes: read in minutes
    np.testing.assert_allclose(r.times_in("s"), np.asarray(r.times))
    with pytest.raises(jmpm.ConfigError, match="time_unit must be"):
        r.times_in("fortnight")
    assert main(["plot", small_run, "--out", str(tmp_path), "--time-unit", "h"]) == 0
    assert _rc(["plot", small_run, "--out", str(tmp_path), "--time-unit", "week"]) == 2
    assert main(["info", small_run]) == 0
    t_end = float(io.load(small_run)["times"][-1])
    name = jmpm.problem.units.pick_time_unit(t_end)[0]
    assert f" {name}" in capsys.readouterr().out


def test_a_run_beyond_max_steps_is_refused_and_leaves_no_file(tmp_path, capsys):
    out = str(tmp_path / "long.h5")
    args = ["run", "seed_column", "--t-end", "3e7", "--output-interval", "1e6", "--out", out]
    assert _rc(args) == 2
    assert "more than max_steps = 1,000,000" in _one_error_line(capsys)
    assert not os.path.exists(out)
    assert _rc(args + ["--max-steps", "100"]) == 2
    assert "max_steps = 100:" in _one_error_line(capsys)
