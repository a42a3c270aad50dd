"""Labelled and tabular outputs (`jmpm.io.tables`): the Dataset holds the Result's arrays exactly,
on named dimensions with units; it survives a netCDF file; the DataFrame holds the histories; a
saved run file gives the same Dataset and DataFrame; `jmpm export --csv` writes them."""

import sys

import numpy as np
import pytest

import jmpm
from jmpm import io
from jmpm.cli import main
from jmpm.io import tables

xr = pytest.importorskip("xarray")
pd = pytest.importorskip("pandas")


@pytest.fixture(scope="module")
def footing_run():
    """strip_footing with a rigid footing in place of its load, fields saved: gauges, sensors, a
    footing and every field in one short run."""
    scene = jmpm.scenes.strip_footing(cell_size=1.0, t_end=20.0, output_interval=10.0,
                                      output=jmpm.OutputOptions(save_fields=True))
    scene = scene.replace(loads=(), footings=(jmpm.RigidFooting(0.0, 2.0, velocity=1e-4, name="pad"),))
    return jmpm.simulate(jmpm.Params(), scene)


@pytest.fixture(scope="module")
def saved(footing_run, tmp_path_factory):
    path = str(tmp_path_factory.mktemp("tables") / "run.h5")
    io.save(footing_run, path)
    return path


def _netcdf_engine():
    for engine, module in (("netcdf4", "netCDF4"), ("h5netcdf", "h5netcdf"), ("scipy", "scipy")):
        try:
            __import__(module)
            return engine
        except ImportError:
            continue
    pytest.skip("no netCDF engine")


def test_the_dataset_holds_the_results_arrays_on_named_dimensions(footing_run):
    r = footing_run
    ds = r.to_xarray()
    np.testing.assert_array_equal(ds.time, r.times)
    assert ds.settlements.dims == ("time", "gauge") and list(ds.gauge.values) == ["footing", "centre", "edge"]
    np.testing.assert_array_equal(ds.settlements, r.settlements)
    np.testing.assert_array_equal(ds.settlements.sel(gauge="edge"), r.settlements[:, 2])
    assert ds.pore_pressure.dims == ("time", "sensor")
    np.testing.assert_array_equal(ds.pore_pressure, r.pore_pressure)
    np.testing.assert_array_equal(np.stack([ds.sensor_x, ds.sensor_y], axis=1), r.scene.sensor_positions)
    assert list(ds.footing.values) == ["pad"]
    np.testing.assert_array_equal(ds.footing_force, r.footing_force)
    np.testing.assert_array_equal(ds.footing_settlement, r.footing_settlement)
    assert float(ds.footing_settlement[-1, 0]) > 0
    for k, v in r.fields.items():
        np.testing.assert_array_equal(ds[k], v)
    assert ds.sigma.dims == ("time", "point", "component") and list(ds.component.values) == ["xx", "yy", "xy", "zz"]
    assert ds.F.dims == ("time", "point", "direction", "reference_direction")
    assert ds.p_cell.dims == ("time", "cell") and ds.cell_x.shape == ds.p_cell.shape[1:]
    assert "tension positive" in ds.sigma.attrs["description"] and "effective" in ds.sigma.attrs["long_name"]
    assert "downward" in ds.settlements.attrs["description"]
    assert "compression positive" in ds.pore_pressure.attrs["description"]
    for name, var in ds.variables.items():
        labels = var.dtype.kind in "UOi" and name in ds.dims  # names, components, indices: no units
        assert {"long_name", "description"} | (set() if labels else {"units"}) <= set(var.attrs), name
    assert ds.settlements.attrs["units"] == "m" and ds.sigma.attrs["units"] == "kPa"
    assert ds.footing_force.attrs["units"] == "kN/m" and ds.time.attrs["units"] == "s"
    assert int(ds.status) == 0
    assert "sigma" not in r.to_xarray(fields=False)


def test_the_dataset_survives_a_netcdf_file(footing_run, tmp_path):
    ds = footing_run.to_xarray()
    path = tmp_path / "run.nc"
    ds.to_netcdf(path, engine=_netcdf_engine())
    with xr.open_dataset(path, engine=_netcdf_engine()) as back:
        xr.testing.assert_identical(back.load(), ds)  # values, coordinates, units and descriptions


def test_the_dataframe_holds_the_histories(footing_run):
    r = footing_run
    df = r.to_dataframe()
    assert df.index.name == "time [s]"
    np.testing.assert_array_equal(df.index, r.times)
    gauges = [f"settlement {g.name} [m]" for g in r.scene.gauges]
    sensors = [c for c in df.columns if c.startswith("pore_pressure ")]
    assert list(df.columns) == gauges + sensors + ["footing_force pad [kN/m]", "footing_settlement pad [m]"]
    assert sensors[0] == "pore_pressure s0 x=0 y=9 [kPa]"
    np.testing.assert_array_equal(df[gauges].to_numpy(), r.settlements)
    np.testing.assert_array_equal(df[sensors].to_numpy(), r.pore_pressure)
    np.testing.assert_array_equal(df["footing_force pad [kN/m]"], r.footing_force[:, 0])
    np.testing.assert_array_equal(df["footing_settlement pad [m]"], r.footing_settlement[:, 0])
    assert df.attrs["units"]["footing_force pad [kN/m]"] == "kN/m"


def test_a_saved_run_gives_the_same_dataset_and_dataframe(footing_run, saved):
    run = io.load(saved)
    from_file, from_result = tables.to_xarray(run), footing_run.to_xarray()
    # a file has no status; it has its completeness, frame counts, version and parameters instead
    bare_file, bare_result = from_file.copy(), from_result.drop_vars("status")
    bare_file.attrs, bare_result.attrs = {}, {}
    xr.testing.assert_identical(bare_file, bare_result)
    assert {k: from_file.attrs[k] for k in from_result.attrs} == from_result.attrs
    assert from_file.attrs["complete"] == 1 and from_file.attrs["frames_done"] == 3
    pd.testing.assert_frame_equal(tables.to_dataframe(run), footing_run.to_dataframe())


def test_export_csv_writes_the_histories(footing_run, saved, tmp_path, capsys):
    out = tmp_path / "sub" / "run.csv"
    assert main(["export", saved, "--csv", str(out)]) == 0
    back = pd.read_csv(out, index_col=0)
    # the file holds each float's shortest exact text; older pandas parse the last bit differently
    pd.testing.assert_frame_equal(back, footing_run.to_dataframe(), check_exact=False, rtol=1e-15, atol=0.0)
    assert main(["export", saved]) == 2
    assert "--vtk FOLDER" in capsys.readouterr().err


def test_a_batch_gets_a_member_dimension_and_no_table():
    scene = jmpm.scenes.seed_column(t_end=40.0, output_interval=10.0)
    r = jmpm.simulate_batch(jmpm.Params(k=np.array([5.52e-5, 1e-4])), scene)
    ds = r.to_xarray()
    assert ds.settlements.dims == ("member", "time", "gauge") and ds.status.dims == ("member",)
    np.testing.assert_array_equal(ds.settlements, r.settlements)
    np.testing.assert_array_equal(ds.pore_pressure.sel(member=1), r.member(1).pore_pressure)
    assert "footing" not in ds.dims  # no footings: no footing variables
    with pytest.raises(jmpm.ConfigError, match=r"member\(i\)"):
        r.to_dataframe()
    np.testing.assert_array_equal(r.member(1).to_dataframe().to_numpy(),
                                  np.concatenate([r.settlements[1], r.pore_pressure[1]], axis=1))


def test_other_inputs_are_refused():
    with pytest.raises(jmpm.ConfigError, match="jmpm.io.load"):
        tables.to_xarray({"times": []})
    with pytest.raises(jmpm.ConfigError, match="jmpm.Result"):
        tables.to_dataframe(42)


def test_without_the_extra_the_error_names_it(footing_run, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # `import pandas` raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'jmpm\[tables\]'"):
        footing_run.to_dataframe()
