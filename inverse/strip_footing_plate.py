"""Calibrate k and E on a strip footing from a settlement plate and two piezometers.

    python inverse/strip_footing_plate.py [--noise 0.02] [--out out]

A 2D case: the settlement plate at the footing's centre and piezometers at 1 m and 4 m depth below
it (the scene's sensors 0 and 3); synthetic data with k = 5.52e-5 m/s and E = 4350 kPa, 1 m cells
and 400 s to keep it a few minutes on a laptop CPU.
"""

import argparse
import os

import jax

jax.config.update("jax_enable_x64", True)

import jmpm  # noqa: E402
from jmpm import inverse  # noqa: E402
from jmpm.analysis.plotting import plot_calibration  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--noise", type=float, default=0.02)
    ap.add_argument("--out", default="out")
    ap.add_argument("--steps", type=int, default=25)
    a = ap.parse_args()
    scene = jmpm.scenes.strip_footing(cell_size=1.0, dt=0.008, t_end=400.0, output_interval=8.0)
    truth = {"k": 5.52e-5, "E": 4350.0}
    obs = [o for o in inverse.synthetic(scene, jmpm.Params(**truth), noise=a.noise, seed=2, sensors=[0, 3])
           if o.kind == "pressure" or scene.gauges[o.index].name == "centre"]
    cal = inverse.calibrate(scene, obs, jmpm.Params(k=3 * truth["k"], E=truth["E"] / 3), steps=a.steps,
                            bounds={"k": (1e-7, 1e-3), "E": (100.0, 1.5e4)},
                            callback=lambda i, f, p: print(f"  iter {i:3d}  misfit {f:.4g}  k {p['k']:.4g}  E {p['E']:.5g}"))
    print(", ".join(f"{n} = {cal.fitted[n]:.5g} ± {cal.std_errors[n]:.2g} (truth {truth[n]:.5g})" for n in cal.names))
    os.makedirs(a.out, exist_ok=True)
    path = plot_calibration(cal, scene, obs, jmpm.simulate(cal.params, scene),
                            os.path.join(a.out, "calibration_strip_footing.png"), truth=truth)
    print("wrote", path)


if __name__ == "__main__":
    main()
