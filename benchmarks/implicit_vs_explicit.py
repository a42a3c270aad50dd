"""The implicit and explicit modes on the same scenes, each against the stored FEM history and
against each other.

    python benchmarks/implicit_vs_explicit.py [--scenes seed_column strip_footing bank_load] [--t-end T]

Each scene at its defaults (0.5 m cells, 2 x 2 points): explicit at its stable dt (`mpm_dt`), implicit at
dt = 5 s (10 s for seed_column) in uniform steps and in graded ones (``--growth``, `jmpm.Graded`:
after t = 0 and each kink of a load history the steps restart small and grow to that dt); over the
frames after the first tenth of the loading, the largest
settlement error of every gauge against the FEM (relative; bank_load's crest against the load gauge's
settlement, as in the tests), the largest pore-pressure difference over the load, and the same two
between the modes.  Wall times include compilation.  One JSON line per scene.
"""

import argparse
import json
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jmpm  # noqa: E402
from jmpm.analysis.compare import mpm_dt  # noqa: E402
from jmpm.fem.references import first_tenth, load_reference, load_scale, reference_path  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

IMPLICIT_DT = {"seed_column": 10.0}


def errors(a, b, scale_first):
    """max over frames and gauges of |a - b| / |b| (or / |b[:, 0]| for every gauge)."""
    scale = np.abs(b[:, :1]) if scale_first else np.abs(b)
    return round(100 * float(np.max(np.abs(a - b) / scale)), 3)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", nargs="+", default=["seed_column", "strip_footing", "bank_load"])
    ap.add_argument("--t-end", type=float, default=None)
    ap.add_argument("--growth", type=float, default=1.3, help="growth factor of the graded implicit run (jmpm.Graded)")
    args = ap.parse_args()
    for name in args.scenes:
        base = getattr(jmpm.scenes, name)()
        t_end = args.t_end or base.t_end
        ref = load_reference(reference_path(name))
        q, _ = load_scale(base)
        runs, walls = {}, {}
        implicit = base.replace(integrator="implicit", dt=IMPLICIT_DT.get(name, 5.0), t_end=t_end)
        graded = implicit.replace(integrator=jmpm.Implicit(steps=jmpm.Graded(args.growth)))
        for mode, scene in (("explicit", base.replace(dt=mpm_dt(base), t_end=t_end)), ("implicit", implicit),
                            ("implicit_graded", graded)):
            t0 = time.perf_counter()
            runs[mode] = jmpm.simulate(jmpm.Params(), scene)
            walls[mode] = round(time.perf_counter() - t0, 1)
        t = np.asarray(runs["explicit"].times)
        later = t > first_tenth(base)
        n = len(t)
        s = {m: np.asarray(r.settlements)[later] for m, r in runs.items()}
        p = {m: np.asarray(r.pore_pressure)[later] for m, r in runs.items()}
        s_fem, p_fem = ref["settlements"][:n][later], ref["pore_pressure"][:n][later]
        crest = name == "bank_load"
        out = dict(scene=name, t_end=t_end, wall_s=walls)
        for m in runs:
            out[f"{m}_vs_fem_settlement_pct"] = errors(s[m], s_fem, crest)
            out[f"{m}_vs_fem_dp_pct_of_q"] = round(100 * float(np.abs(p[m] - p_fem).max()) / q, 3)
        for m in ("implicit", "implicit_graded"):
            out[f"{m}_vs_explicit_settlement_pct"] = errors(s[m], s["explicit"], crest)
            out[f"{m}_vs_explicit_pct_of_final"] = round(
                100 * float(np.max(np.abs(s[m] - s["explicit"]) / np.abs(s["explicit"][-1:, :1]))), 3)
            out[f"{m}_vs_explicit_dp_pct_of_q"] = round(100 * float(np.abs(p[m] - p["explicit"]).max()) / q, 3)
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
