"""Run files as others read them: `jmpm.io.load`'s `RunFile` (the attributes and methods of the
`jmpm.Result` it was saved from, and a mapping of its parts), the ParaView export's named point
arrays (material, displacement, velocity, effective and total stress, plastic strain, excess pore
pressure) and the units and description on every HDF5 dataset, with files without them still read."""

import shutil
from collections.abc import Mapping

import h5py
import meshio
import numpy as np
import pytest

import jmpm
from jmpm import io
from jmpm.cli import main
from jmpm.io import hdf5

H_CLAY = 4.0  # m: the Mohr-Coulomb layer at the base of the column, the second material


def _layered_scene():
    """The 10 m seed column, 20 s of its load (frames at 0, 10, 20 s) with fields, over a
    Mohr-Coulomb layer: two bodies of two materials (two laws)."""
    base = jmpm.scenes.seed_column(t_end=20.0, output_interval=10.0, output=jmpm.OutputOptions(save_fields=True))
    col = base.bodies[0]
    clay = jmpm.MohrCoulomb(E=3000.0, nu=0.3, cohesion=10.0, friction_angle=25.0)
    return base.replace(bodies=(col, jmpm.Rectangle(col.x0, 0.0, col.x1, H_CLAY, material=clay)))


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """The layered scene run by `jmpm run` from its scene file, one frame per chunk (the chunked
    RunWriter, with its checkpoint)."""
    folder = tmp_path_factory.mktemp("layered")
    toml = folder / "layered.toml"
    toml.write_text(jmpm.dump_scene(_layered_scene()))
    out = str(folder / "run.h5")
    assert main(["run", str(toml), "--fields", "--chunk", "1", "--out", out]) == 0
    return out


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """The layered scene's `jmpm.Result` and the path of its `jmpm.io.save`."""
    out = str(tmp_path_factory.mktemp("saved") / "saved.h5")
    r = jmpm.simulate(jmpm.Params(), _layered_scene())
    return r, io.save(r, out)


@pytest.fixture(scope="module")
def saved_run(saved):
    return saved[1]


def test_load_returns_the_results_attributes_and_methods(saved):
    r, path = saved
    run = io.load(path)
    assert isinstance(run, io.RunFile) and isinstance(run, Mapping)
    for name in ("times", "settlements", "pore_pressure", "footing_force", "footing_settlement", "settlement"):
        np.testing.assert_array_equal(getattr(run, name), np.asarray(getattr(r, name)), err_msg=name)
    assert run.scene.name == r.scene.name and run.scene.time_step == r.scene.time_step and run.complete
    assert run.precision == r.precision == "float64"
    np.testing.assert_array_equal(run.times_in("min"), r.times_in("min"))
    np.testing.assert_array_equal(run.times_in(), r.times_in())
    assert set(run.fields) == set(r.fields)
    for k in r.fields:
        np.testing.assert_array_equal(run.fields[k], np.asarray(r.fields[k]), err_msg=k)
    assert set(run.boundary) == set(r.boundary)
    np.testing.assert_array_equal(run.sensors, r.scene.sensor_positions)
    assert hdf5.params_dict(run.params, run.scene) == run.attrs["params"] == hdf5.params_dict(jmpm.Params(), r.scene)
    assert "seed_column" in repr(run) and "3 of 3 frames" in repr(run)
    # the tables of the file are those of the result (`jmpm.io.tables` compares them in full)
    pd = pytest.importorskip("pandas")
    pytest.importorskip("xarray")
    pd.testing.assert_frame_equal(run.to_dataframe(), r.to_dataframe())
    np.testing.assert_array_equal(run.to_xarray().sigma.values, r.to_xarray().sigma.values)
    assert run.to_xarray(fields=False).attrs["complete"] == 1


def test_load_is_also_the_mapping_of_earlier_versions(saved_run):
    run = io.load(saved_run)
    assert list(run) == list(io.RunFile.KEYS) and len(run) == len(io.RunFile.KEYS)
    for k in run:
        assert run[k] is getattr(run, k), k
    assert dict(run)["attrs"]["frames_done"] == 3 and run.get("nothing") is None
    with pytest.raises(KeyError):
        run["nothing"]
    # what took the dict takes the RunFile, and a plain dict with its keys still
    np.testing.assert_array_equal(io.to_dataframe(dict(run)).to_numpy(), run.to_dataframe().to_numpy())


def _matrix(s):
    """(n, 3, 3) of plane-strain (n, 4) = (xx, yy, xy, zz), built here apart from the exporter."""
    m = np.zeros((len(s), 3, 3))
    m[:, 0, 0], m[:, 1, 1], m[:, 2, 2] = s[:, 0], s[:, 1], s[:, 3]
    m[:, 0, 1] = m[:, 1, 0] = s[:, 2]
    return m


def test_vtk_point_arrays_are_named_and_hold_the_run(cli_run, tmp_path):
    assert main(["export", cli_run, "--vtk", str(tmp_path / "vtk")]) == 0
    run = io.load(cli_run)
    scene, F = run["scene"], run["fields"]
    clay = scene.materials.index(scene.bodies[1].material)
    assert len(scene.materials) == 2 and clay == 1
    x0 = jmpm.discretisation.material_points(scene)[0]
    expected_id = np.where(x0[:, 1] < H_CLAY, clay, 0)  # the last body that holds a point decides
    for i in range(3):
        m = meshio.read(tmp_path / "vtk" / f"particles_{i:05d}.vtu")
        d = {k: np.asarray(v) for k, v in m.point_data.items()}
        assert {"material_id", "displacement_m", "velocity_m_s", "excess_pore_pressure_kPa", "effective_stress_kPa",
                "total_stress_kPa", "volume_m2", "log_volume_strain", "plastic_strain", "eq_plastic_strain"} <= set(d)
        assert not any(k.startswith("sigma") or k in ("p", "displacement") for k in d)  # the names say what they are
        np.testing.assert_array_equal(d["material_id"].ravel(), expected_id)
        assert d["material_id"].dtype.kind == "i"
        np.testing.assert_array_equal(m.points[:, :2], F["x"][i])
        np.testing.assert_array_equal(d["displacement_m"][:, :2], F["u"][i])
        assert np.all(d["displacement_m"][:, 2] == 0)
        np.testing.assert_array_equal(d["velocity_m_s"][:, :2], F["velocity"][i])
        assert np.all(d["velocity_m_s"][:, 2] == 0)
        p = F["p"][i]
        np.testing.assert_array_equal(d["excess_pore_pressure_kPa"].ravel(), p)
        eff = _matrix(F["sigma"][i])
        np.testing.assert_array_equal(d["effective_stress_kPa"].reshape(-1, 3, 3), eff)
        # total = sigma' - p I: tension-positive stress, compression-positive pore pressure
        np.testing.assert_allclose(d["total_stress_kPa"].reshape(-1, 3, 3), eff - p[:, None, None] * np.eye(3),
                                   rtol=0, atol=1e-12 * max(1.0, np.abs(eff).max()))
        np.testing.assert_array_equal(d["plastic_strain"].reshape(-1, 3, 3), _matrix(F["plastic_strain"][i]))
        np.testing.assert_array_equal(d["eq_plastic_strain"].ravel(), F["eq_plastic_strain"][i])
        np.testing.assert_array_equal(d["volume_m2"].ravel(), F["vol"][i])
        c = meshio.read(tmp_path / "vtk" / f"cells_{i:05d}.vtu")
        np.testing.assert_array_equal(c.cell_data["excess_pore_pressure_kPa"][0], F["p_cell"][i])
    # by the last frame the load has pressurised the water: the total stress is the more compressive
    assert p.max() > 0.01
    wet = p > 0.01
    assert np.all(d["total_stress_kPa"][wet][:, [0, 4, 8]] < d["effective_stress_kPa"][wet][:, [0, 4, 8]])
    np.testing.assert_array_equal(d["total_stress_kPa"][:, 1], d["effective_stress_kPa"][:, 1])  # shear: effective
    # the velocity is the rate of the displacement: at rest at t = 0, then within 25% of the one-sided
    # second-order difference of the frames at 0, 10, 20 s (the settlement accelerates under the ramp)
    u, v = F["u"], F["velocity"]
    assert np.all(v[0] == 0)
    rate = (3 * u[2] - 4 * u[1] + u[0]) / (2 * 10.0)
    top = rate[:, 1] < 0.5 * rate[:, 1].min()  # the points that settle fastest
    np.testing.assert_allclose(v[2][top, 1], rate[top, 1], rtol=0.25)


def test_the_implicit_velocity_is_the_steps_displacement_increment_over_dt():
    scene = jmpm.scenes.seed_column(t_end=20.0, output_interval=10.0, integrator="implicit", dt=10.0,
                                    output=jmpm.OutputOptions(save_fields=True))
    r = jmpm.simulate(jmpm.Params(), scene)
    u, v = np.asarray(r.fields["u"]), np.asarray(r.fields["velocity"])
    assert np.all(v[0] == 0) and v[2][:, 1].min() < 0
    np.testing.assert_allclose(v[2], (u[2] - u[1]) / 10.0, rtol=1e-9, atol=1e-12 * np.abs(v[2]).max())


def test_material_ids_need_the_scenes_points():
    scene = _layered_scene()
    x0 = jmpm.discretisation.material_points(scene)[0]
    ids = hdf5.material_ids(scene, x0)
    np.testing.assert_array_equal(ids, np.asarray(jmpm.discretize(scene).material_p))
    assert hdf5.material_ids(scene, x0 + 0.1) is None  # another placing of the points
    assert hdf5.material_ids(scene, x0[1:]) is None


def _dataset_attrs(path) -> dict:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.update({name: dict(obj.attrs)}) if isinstance(obj, h5py.Dataset) else None)
    return out


@pytest.mark.parametrize("which", ["cli_run", "saved_run"])
def test_every_dataset_has_units_and_a_description(which, request):
    path = request.getfixturevalue(which)
    attrs = _dataset_attrs(path)
    assert {"times", "settlements", "pore_pressure", "sensors", "fields/sigma", "fields/plastic_strain"} <= set(attrs)
    for name, a in attrs.items():
        assert isinstance(a.get("units"), str) and a["units"] not in ("", "unknown"), (name, a)
        assert isinstance(a.get("description"), str) and len(a["description"]) > 10, (name, a)
    expect = {"times": ("s", ""), "settlements": ("m", "positive downward"),
              "pore_pressure": ("kPa", "compression positive"), "sensors": ("m", "initial position"),
              "footing_force": ("kN/m", "compression positive"), "footing_settlement": ("m", "positive downward"),
              "fields/sigma": ("kPa", "tension positive"), "fields/p": ("kPa", "compression positive"),
              "fields/u": ("m", "displacement"), "fields/velocity": ("m/s", "velocity"),
              "fields/vol": ("m2", "per metre"), "fields/F": ("1", "dx_i/dX_j"),
              "fields/plastic_strain": ("1", "plastic strain"), "fields/p_cell": ("kPa", "cell")}
    for name, (units, words) in expect.items():
        assert attrs[name]["units"] == units and words in attrs[name]["description"], (name, attrs[name])
    assert "effective" in attrs["fields/sigma"]["description"] and "excess" in attrs["pore_pressure"]["description"]
    if which == "cli_run":  # the checkpoint of `jmpm run --resume`
        assert attrs["checkpoint/v_p"]["units"] == "m/s" and attrs["checkpoint/sigma_p"]["units"] == "kPa"
        assert attrs["checkpoint/law/plastic_strain"]["units"] == "1"
    run = io.load(path)  # the reader takes the labelled file
    assert run["attrs"]["complete"] and run["fields"]["sigma"].shape[0] == 3


def test_an_axisymmetric_run_file_counts_forces_and_volumes_per_radian(tmp_path):
    """A circular footing's run: the file, its tables and its units attribute say kN/rad and m3/rad."""
    sc = jmpm.Scene(grid=jmpm.Grid(cell_size=0.5, shape=(2, 4)), bodies=(jmpm.Rectangle(0, 0, 1.0, 1.5),),
                    material=jmpm.Material(E=1.0e4, nu=0.3, rho=1.8), water=False, geometry="axisymmetric",
                    footings=(jmpm.RigidFooting(0.0, 1.0, velocity=0.01),), t_end=0.02, output_interval=0.01,
                    output=jmpm.OutputOptions(save_fields=True))
    r = jmpm.simulate(jmpm.Params(), sc)
    path = io.save(r, str(tmp_path / "disc.h5"))
    attrs = _dataset_attrs(path)
    assert attrs["footing_force"]["units"] == "kN/rad" and "per radian" in attrs["footing_force"]["description"]
    assert attrs["fields/vol"]["units"] == "m3/rad"
    with h5py.File(path, "r") as f:
        assert "footing_force kN/rad" in f.attrs["units"] and "vol m3/rad" in f.attrs["units"]
    assert any(c.endswith("[kN/rad]") for c in r.to_dataframe().columns)
    assert r.to_xarray()["footing_force"].attrs["units"] == "kN/rad"


def test_a_file_without_dataset_attributes_still_loads_and_exports(saved_run, tmp_path):
    old = tmp_path / "old.h5"
    shutil.copy(saved_run, old)
    with h5py.File(old, "a") as f:
        names = []
        f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
        for name in names:
            for k in list(f[name].attrs):
                del f[name].attrs[k]
    assert not any(_dataset_attrs(old).values())
    new, run = io.load(saved_run), io.load(old)
    for k in ("times", "settlements", "pore_pressure", "sensors"):
        np.testing.assert_array_equal(run[k], new[k])
    for k in new["fields"]:
        np.testing.assert_array_equal(run["fields"][k], new["fields"][k])
    assert run["scene"] == new["scene"]
    assert len(io.export_vtk(old, tmp_path / "vtk")) == 2
    # appending to such a file (a resumed run) labels what it holds
    hdf5.RunWriter(str(old), run["scene"], jmpm.Params(), mode="a").close(complete=True)
    assert all("units" in a and "description" in a for a in _dataset_attrs(old).values())
    io.load(old)
