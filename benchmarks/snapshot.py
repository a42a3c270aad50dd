"""Before/after check for refactors: the outputs of every built-in scene, bit for bit.

    python benchmarks/snapshot.py write before.npz        # on the old commit
    python benchmarks/snapshot.py write after.npz         # on the new one
    python benchmarks/snapshot.py compare before.npz after.npz

Short runs (float64, fields on) of seed_column, terzaghi (2 cells wide), strip_footing, bank_load
and levee (with gravity), each saturated and dry, in the explicit and the implicit integrator; and
every scene file in examples/ in the integrator it names (its first `INTERVALS` output intervals,
or its first `CAP` steps in as many frames where those are more): settlements, sensor pressures,
footing forces, every particle field, the status and the iteration count.  `compare` prints each
array that differs and the number of identical ones.
"""

import argparse
import dataclasses
import pathlib

import numpy as np

import jmpm

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

CASES = {
    "seed_column": dict(t_end=40.0, output_interval=10.0),
    "terzaghi": dict(t_end=20.0, output_interval=10.0, width_cells=2),
    "strip_footing": dict(cell_size=1.0, t_end=20.0, output_interval=10.0),
    "bank_load": dict(cell_size=1.0, t_end=20.0, output_interval=10.0),
    "levee": dict(cell_size=1.0, t_end=20.0, output_interval=10.0),
}


EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"
INTERVALS = 3  # output intervals of each example scene file
CAP = 3000  # at most this many steps of an example (a months-long explicit run would take hours)


def _record(out, key, r):
    out[key + "_settle"] = np.asarray(r.settlements)
    out[key + "_pp"] = np.asarray(r.pore_pressure)
    for k, v in r.fields.items():
        out[key + "_" + k] = np.asarray(v)
    for name in ("footing_force", "footing_settlement"):
        if getattr(r, name, None) is not None:
            out[key + "_" + name] = np.asarray(getattr(r, name))
    out[key + "_status"] = np.asarray(r.status)
    out[key + "_cg"] = np.asarray(r.final.cg_iterations)


def _with_integrator(scene, kind):
    """`scene` in the integrator named `kind`, its shared settings (Newmark constants, FLIP) kept
    (`jmpm.integrators.table.integrator_as`; ConfigError for graded implicit steps made explicit)."""
    return scene.replace(integrator=jmpm.integrators.table.integrator_as(scene.integrator, kind))


def write(path):
    out = {}
    for name, kw in CASES.items():
        for water in (True, False):
            for integrator in ("explicit", "implicit"):
                scene = getattr(jmpm.scenes, name)(output=jmpm.OutputOptions(save_fields=True), water=water,
                                                   gravity=(name == "levee"), **kw)
                scene = _with_integrator(scene, integrator)
                r = jmpm.simulate(jmpm.Params(), scene, throw=False)
                _record(out, f"{name}_{'wet' if water else 'dry'}_{integrator}", r)
    for toml in sorted(EXAMPLES.glob("*.toml")):
        base = jmpm.load_scene(toml)
        base = base.replace(t_end=INTERVALS * base.output_interval, output=dataclasses.replace(base.output, save_fields=True))
        dt = float(base.time_step)
        if base.t_end / dt > CAP:
            k = CAP // INTERVALS
            base = base.replace(dt=dt, output_interval=k * dt, t_end=INTERVALS * k * dt)
        r = jmpm.simulate(jmpm.Params(), base, throw=False)
        _record(out, toml.stem, r)
        print(toml.stem, int(np.max(np.asarray(r.status))), flush=True)
    np.savez(path, **out)
    print(f"{path}: {len(out)} arrays")


def compare(a_path, b_path):
    a, b = np.load(a_path), np.load(b_path)
    worst, same = 0.0, 0
    for k in a.files:
        x, y = a[k], b[k]
        if x.shape != y.shape:
            print(f"{k}: shape {x.shape} != {y.shape}")
            continue
        same += int(np.array_equal(x, y))
        d = float(np.max(np.abs(x - y))) if x.size else 0.0
        scale = float(np.max(np.abs(x))) if x.size else 0.0
        rel = d / scale if scale else d
        worst = max(worst, rel)
        if d:
            print(f"{k}: max |diff| {d:.3g} (relative {rel:.3g})")
    print(f"identical arrays: {same} of {len(a.files)}; largest relative difference {worst:.3g}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write")
    w.add_argument("path")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    a = ap.parse_args()
    write(a.path) if a.cmd == "write" else compare(a.a, a.b)


if __name__ == "__main__":
    main()
