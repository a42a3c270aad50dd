"""Granular column collapse against the 2D experiments' scaling: final runout and height per aspect
ratio (`jmpm.scenes.granular_collapse`, `jmpm.scenes.deposit_extent`).

    python benchmarks/granular_collapse.py [--aspect-ratios 0.5 1 2] [--cell-size 0.02] [--opening-strain inf]

Prints one JSON line per aspect ratio a = H0 / L0: Delta L / L0 and H_inf / L0 at the end, how far the
front moved in the last 0.2 s, the kinetic energy at the end over its peak, and Lube et al.'s (2005)
fits (1.2 a below a = 1.8, 1.9 a^(2/3) above; H_inf = H0 below a = 1.15, a^0.4 L0 above), then the
runout's exponent between the first and last a.  ``--opening-strain`` sets the Mohr-Coulomb law's
opening strain (`jmpm.MohrCoulomb.opening_strain`; the material's default unless given): inf is the
plain law, without the opening state, with which the column of a = 3 fails.
"""

import argparse
import dataclasses
import json
import math
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import jmpm  # noqa: E402
from jmpm.problem.scenes import deposit_extent, granular_collapse  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def kinetic_energy(r):
    """The points' kinetic energy per frame over rho, sum 0.5 V0 |v|^2 [m^4/s^2] (one material:
    the mass of a point is rho times its initial volume)."""
    v = np.asarray(r.fields["velocity"])
    return 0.5 * np.sum(np.asarray(r.fields["vol"])[0] * np.sum(v * v, axis=-1), axis=-1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--aspect-ratios", type=float, nargs="+", default=[0.5, 1.0, 2.0])
    ap.add_argument("--cell-size", type=float, default=0.02)
    ap.add_argument("--width", type=float, default=0.2)
    ap.add_argument("--opening-strain", type=float, default=None)
    a = ap.parse_args()
    L0 = a.width
    spreads = []
    for ar in a.aspect_ratios:
        scene = granular_collapse(ar, cell_size=a.cell_size, width=L0, output=jmpm.OutputOptions(save_fields=True))
        if a.opening_strain is not None:
            scene = dataclasses.replace(scene, material=dataclasses.replace(scene.material, opening_strain=a.opening_strain))
        t0 = time.perf_counter()
        r = jmpm.simulate(jmpm.Params(), scene, throw=False)
        wall = time.perf_counter() - t0
        runout, height = deposit_extent(r, scene)
        back = round(0.2 / scene.output_interval)
        spread = (float(runout[-1]) - L0) / L0
        ke = kinetic_energy(r)
        spreads.append(spread)
        print(json.dumps(dict(aspect_ratio=ar, cell_size=a.cell_size, opening_strain=str(scene.material.opening_strain),
                              status=int(r.status), wall_s=round(wall, 1),
                              runout_over_L0=round(spread, 4), height_over_L0=round(float(height[-1]) / L0, 4),
                              front_moved_last_02s_over_L0=round((float(runout[-1] - runout[-1 - back])) / L0, 4),
                              kinetic_end_over_peak=float(f"{ke[-1] / ke.max():.3g}"),
                              lube_runout=round(1.2 * ar if ar < 1.8 else 1.9 * ar ** (2 / 3), 3),
                              lube_height=round(ar if ar < 1.15 else ar ** 0.4, 3))))
    if len(spreads) > 1:
        e = math.log(spreads[-1] / spreads[0]) / math.log(a.aspect_ratios[-1] / a.aspect_ratios[0])
        print(json.dumps(dict(runout_exponent=round(e, 3))))


if __name__ == "__main__":
    main()
