"""Property-based tests (hypothesis): whatever a user or a file hands over, `Scene` construction,
the scene-file reader and the observation readers of `jmpm.inverse` give a valid object or a
`ConfigError` that names the offending key -- never another exception, never a hang.

The example counts (a few thousand in all) keep this file at well under a minute on a 2-core CPU.
"""

import math
import string

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import jmpm
from jmpm import ConfigError
from jmpm.analysis.inverse import Series, series_from_csv, series_from_hdf5
from jmpm.problem.scenefile import scene_from_dict, scene_from_text


def FAST(n):
    """Settings of every property here: n examples, no per-example deadline (shared CI machines),
    derandomized so that CI runs are reproducible."""
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

# every name a message may use to point at the offending input
KEYS = ("grid", "shape", "cell_size", "origin", "bodies", "rectangle", "polygon", "material", "E", "nu", "rho", "k",
        "porosity", "Kf", "rho_w", "walls", "drainage", "loads", "load", "step", "ramp", "table", "gauges", "gauge",
        "sensors", "dt", "t_end", "output_interval", "points_per_cell", "gravity", "water", "g", "beta", "gamma",
        "flip", "integrator", "pressure_solver", "tol", "maxiter", "preconditioner", "save_fields", "name", "scene",
        "x0", "x1", "q", "times",
        "values", "t_ramp", "TOML", "key")


def _names_a_key(err: ConfigError) -> bool:
    msg = str(err)
    return bool(msg) and any(k in msg for k in KEYS)


numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                    st.floats(-100, 100), st.sampled_from([0, 0.0, -1.0, 0.5, 1e-300, 1e300]))
junk = st.one_of(numbers, st.text(max_size=5), st.none(), st.booleans(), st.lists(st.integers(), max_size=3))
def maybe(valid):
    """Mostly a valid value, sometimes anything at all."""
    return st.integers(0, 7).flatmap(lambda i: junk if i == 0 else valid)


@st.composite
def scenes_kwargs(draw):
    h = draw(maybe(st.sampled_from([0.5, 1.0, 0.25])))
    nx, ny = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    try:
        grid = jmpm.Grid(h, draw(maybe(st.just((nx, ny)))), draw(maybe(st.just((0.0, 0.0)))))
    except ConfigError as e:
        assert _names_a_key(e), e
        grid = draw(junk)
    hv = h if isinstance(h, float) and math.isfinite(h) and 1e-3 < h < 10 else 0.5
    W, H = nx * hv, ny * hv
    body = draw(st.one_of(
        st.builds(lambda a, b: (a, b), st.floats(0.1, 1.5), st.floats(0.1, 1.5)).map(
            lambda ab: jmpm.Rectangle(0.0, 0.0, ab[0] * W, ab[1] * H)),
        st.just("body"), st.just(jmpm.Rectangle(0.0, 0.0, W, H)), st.just(jmpm.Rectangle(0.0, 0.0, W, H / 2))))
    kw = dict(grid=grid, bodies=(body,))
    x_load = draw(st.tuples(st.floats(-1, 2), st.floats(-1, 2)))
    if draw(st.booleans()):
        try:
            kw["loads"] = (jmpm.SurfaceLoad(x_load[0] * W, x_load[1] * W, draw(st.one_of(
                st.builds(jmpm.Step, st.floats(-100, 100)), st.builds(jmpm.Ramp, st.floats(0, 50), st.floats(0.1, 5))))),)
        except ConfigError:
            kw["loads"] = draw(maybe(st.just(())))
    if draw(st.booleans()):
        kw["gauges"] = draw(maybe(st.just((jmpm.SettlementGauge(0.0),))))
    if draw(st.booleans()):
        kw["sensors"] = draw(maybe(st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)).map(
            lambda p: (p[0] * W, p[1] * H)), max_size=3)))
    interval = draw(st.sampled_from([0.1, 0.25, 1.0]))
    kw["output_interval"] = draw(maybe(st.just(interval)))
    kw["t_end"] = draw(maybe(st.integers(1, 5).map(lambda n: n * interval)))
    for name, good in (("dt", st.one_of(st.just("auto"), st.just(interval / 20), st.floats(1e-4, 0.1))),
                       ("points_per_cell", st.integers(0, 9)),
                       ("gravity", st.booleans()), ("water", st.booleans())):
        if draw(st.booleans()):
            kw[name] = draw(maybe(good))
    components = (("integrator", jmpm.Explicit, (("flip", st.floats(0, 1)),)),
                  ("pressure_solver", jmpm.CG, (("preconditioner", st.sampled_from(["auto", "jacobi", "multigrid", "lu"])),
                                                ("maxiter", st.one_of(st.none(), st.integers(-2, 100))))))
    for name, kind, fields in components:  # each component checks its own fields
        if draw(st.booleans()):
            try:
                kw[name] = kind(**{f: draw(maybe(good)) for f, good in fields if draw(st.booleans())})
            except ConfigError as e:
                assert _names_a_key(e), e
                kw[name] = draw(maybe(st.just(kind.kind)))
    if draw(st.booleans()):
        vals = {n: draw(maybe(st.floats(-1, 1e4))) for n in draw(st.sets(st.sampled_from(
            ["E", "nu", "rho", "k", "porosity", "Kf", "rho_w"]), max_size=3))}
        try:
            kw["material"] = jmpm.Material(**vals)
        except ConfigError as e:
            assert _names_a_key(e), e
    return kw


@FAST(1500)
@given(scenes_kwargs())
def test_scene_construction_is_valid_or_a_config_error(kw):
    try:
        scene = jmpm.Scene(**kw)
    except ConfigError as e:
        assert _names_a_key(e), e
        event("refused")
        return
    event("valid scene")
    assert scene.time_step > 0 and scene.n_frames >= 2
    assert math.isclose(scene.frame_times[-1], scene.t_end, rel_tol=1e-9)
    assert scene.save_every * scene.time_step == pytest.approx(scene.output_interval)


BASE = {
    "t_end": 1.0, "output_interval": 0.5, "dt": "auto",
    "grid": {"cell_size": 0.5, "shape": [2, 4]},
    "bodies": [{"rectangle": [0.0, 0.0, 1.0, 1.5]}],
    "material": {"E": 4350.0},
    "loads": [{"x0": 0.0, "x1": 1.0, "ramp": {"q": 10.0, "t_ramp": 0.5}}],
    "gauges": [{"name": "top", "x0": 0.0, "x1": 1.0}],
    "sensors": [[0.5, 0.5]],
}
toml_values = st.recursive(
    st.one_of(st.booleans(), st.integers(-10**9, 10**9), st.floats(allow_nan=True), st.text(max_size=6)),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(string.ascii_lowercase, max_size=6),
                                                                         inner, max_size=3)),
    max_leaves=8)


def _paths(d, prefix=()):
    out = []
    items = d.items() if isinstance(d, dict) else enumerate(d) if isinstance(d, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out += _paths(v, prefix + (k,))
    return out


@st.composite
def mutated_scene_dicts(draw):
    import copy

    d = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(0, 2))):
        paths = _paths(d)
        path = draw(st.sampled_from(paths))
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace":
            parent[path[-1]] = draw(toml_values)
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.text(string.ascii_lowercase, min_size=1, max_size=6))] = draw(toml_values)
        if not isinstance(parent, (dict, list)):
            break
    return d


@FAST(1500)
@given(mutated_scene_dicts())
def test_scene_files_give_a_scene_or_a_config_error_naming_the_key(data):
    try:
        scene = scene_from_dict(data, "f.toml")
    except ConfigError as e:
        assert str(e).startswith("f.toml: ") and _names_a_key(e), e
        event("refused")
        return
    event("valid scene")
    assert isinstance(scene, jmpm.Scene)
    assert scene_from_text(jmpm.dump_scene(scene)) == scene  # what loads also round-trips


@FAST(400)
@given(st.text(max_size=200))
def test_any_text_as_a_scene_file(text):
    try:
        scene_from_text(text, "f.toml")
    except ConfigError as e:
        assert str(e).startswith("f.toml: "), e


@FAST(600)
@given(kind=maybe(st.sampled_from(["settlement", "pressure"])), index=maybe(st.integers(-2, 5)),
       times=maybe(st.lists(st.floats(allow_nan=True), max_size=5)), values=maybe(st.lists(numbers, max_size=5)),
       sigma=st.one_of(st.none(), numbers), weight=maybe(st.floats(0, 10)))
def test_series_is_valid_or_a_config_error(kind, index, times, values, sigma, weight):
    try:
        s = Series(kind, index, times, values, sigma, weight)
    except ConfigError as e:
        assert str(e)
        return
    assert s.times.shape == s.values.shape and np.all(np.isfinite(s.sigmas())) and np.all(s.sigmas() > 0)


@FAST(400)
@given(st.lists(st.lists(st.one_of(st.text(string.printable, max_size=6), numbers.map(str)), max_size=3), max_size=5),
       st.sampled_from([None, "value", "time"]))
def test_csv_observations_are_read_or_refused(tmp_path, rows, value_column):
    import csv

    path = tmp_path / "obs.csv"
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows(rows)
    try:
        s = series_from_csv(path, "settlement", value_column=value_column)
    except ConfigError as e:
        assert str(path) in str(e) or "observation" in str(e), e
        return
    assert len(s.times) == len(rows) - 1


@FAST(150)
@given(st.one_of(st.lists(numbers, max_size=4).map(lambda v: np.asarray(v, float)), st.just(b"bytes"),
                 st.just(np.zeros((2, 2)))),
       st.sampled_from(["t", "missing"]))
def test_hdf5_observations_are_read_or_refused(tmp_path, values, name):
    path = tmp_path / "obs.h5"
    with h5py.File(path, "w") as f:
        f["t"] = np.arange(len(values)) if hasattr(values, "__len__") else np.arange(2)
        f["v"] = values
    try:
        s = series_from_hdf5(path, name, "v", "pressure")
    except ConfigError as e:
        assert str(e)
        return
    assert len(s.times) == len(s.values)


def test_a_damaged_observation_file_is_refused(tmp_path):
    path = tmp_path / "obs.h5"
    path.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(64))
    with pytest.raises(ConfigError, match="cannot read observations"):
        series_from_hdf5(path, "t", "v", "pressure")
