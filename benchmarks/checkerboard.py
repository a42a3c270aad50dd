"""Checkerboard index of the cell pressures in 2-D, down to the nearly undrained limit.

    python benchmarks/checkerboard.py [--implicit] [--t-end 100] [--dt 25]

strip_footing (the load edge) and bank_load (a free bank face and a heaving surface, partly filled
cells) with k from the paper's 5.52e-5 m/s down to 5.5e-11 m/s (practically undrained over the run).
The index is `jmpm.solvers.pressure.checkerboard_index` (the persistent alternating third difference of the
cell pressures, over the load: 0 smooth, 1 a pure checkerboard), the largest over the frames.
--implicit runs the implicit mode at dt (default 25 s) with and without its pressure-jump stabilisation
(`Implicit.pressure_jump`); otherwise the explicit scheme at dt = "auto" (its pressure solve is
implicit with the storage and the Schur complement of the lumped mass: no stabilisation there).
"""

import argparse
import json

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jmpm  # noqa: E402
from jmpm.discretisation import discretize  # noqa: E402
from jmpm.solvers.pressure import checkerboard_index  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

LOADS = {"strip_footing": 50.0, "bank_load": 40.0}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=100.0)
    ap.add_argument("--dt", type=float, default=25.0)
    ap.add_argument("--implicit", action="store_true")
    a = ap.parse_args()
    for name, q in LOADS.items():
        for k in (5.52e-5, 1e-7, 5.52e-11):
            if a.implicit:
                base = getattr(jmpm.scenes, name)(integrator="implicit", dt=a.dt, t_end=a.t_end,
                                                  output_interval=a.dt, output=jmpm.OutputOptions(save_fields=True))
                variants = {f"pressure_jump={v:g}": base.replace(integrator=jmpm.Implicit(pressure_jump=v))
                            for v in (0.0, base.integrator.pressure_jump)}
            else:
                variants = {"explicit": getattr(jmpm.scenes, name)(t_end=min(a.t_end, 20.0), output_interval=5.0,
                                                                   output=jmpm.OutputOptions(save_fields=True))}
            for label, scene in variants.items():
                spec = discretize(scene).spec
                r = jmpm.simulate(jmpm.Params(k=k), scene)
                pc = np.asarray(r.fields["p_cell"])[1:]
                idx = max(checkerboard_index(spec, p, p != 0.0, q) for p in pc)
                print(json.dumps(dict(scene=name, k=k, variant=label, t_end=scene.t_end, checkerboard_index=round(idx, 5),
                                      iterations_per_step=round(r.cg_iterations_per_step, 2))), flush=True)


if __name__ == "__main__":
    main()
