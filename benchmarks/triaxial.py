"""The triaxial checks' numbers (tests/verification/test_triaxial.py), printed: jmpm's Modified
Cam-Clay in drained and undrained triaxial compression of one axisymmetric element
(`jmpm.analysis.triaxial`) against the closed forms and the law's rate equations integrated by scipy,
for normally and lightly overconsolidated samples (and a heavily overconsolidated one, OCR 4, whose
undrained path runs on the dry side), at two strain increments.  ``--plot`` writes the p'-q paths
to out/triaxial_paths.png.

    PYTHONPATH=src python benchmarks/triaxial.py [--plot]
"""

import argparse
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import jmpm  # noqa: E402
from jmpm.analysis.triaxial import CamClayTriaxial, isotropic_start, triaxial  # noqa: E402
from jmpm.laws.cam_clay import CamClayLaw  # noqa: E402

LAM, KAP, M, NU, N0, P0 = 0.2, 0.04, 1.2, 0.3, 0.5, 100.0
LAW = CamClayLaw()


def run(OCR, eps_end, n, drained):
    pr = jmpm.Params(**jmpm.CamClay(nu=NU, porosity=N0, lambda_=LAM, kappa=KAP, M=M, OCR=OCR).values())
    state, sigma = isotropic_start(LAW, pr, P0)
    return triaxial(LAW, pr, state, sigma, np.linspace(0, eps_end, n + 1)[1:], drained=drained)


def rel(a, b, scale):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / scale)


def undrained(OCR, n):
    ref = CamClayTriaxial(LAM, KAP, M, NU, 1 / (1 - N0), P0, OCR)
    p_f, q_f, u_f = ref.undrained_failure()
    r = run(OCR, 0.3, n, drained=False)
    _, q_ode, u_ode = ref.undrained(r.eps_a)
    if OCR <= 2:  # the wet side: p'(q) single-valued
        q = np.minimum(r.q, q_f)
        path = (f"p'(q) {rel(r.p, ref.undrained_p(q), P0):.2e} (of p'_0), "
                f"u(q) {rel(r.u, ref.undrained_pore_pressure(q), u_f):.2e} (of u_f)")
    else:  # the dry side: q(p') on the yield surface (p' > p'_0)
        on = r.p > P0 * (1 + 1e-9)
        path = f"q(p') {rel(r.q[on], ref.undrained_q(r.p[on]), q_f):.2e} (of q_f)"
    print(f"undrained OCR {OCR:g}, {n} increments to 30%: {path}, q(eps_a) {rel(r.q, q_ode, q_f):.2e} (of q_f), "
          f"u(eps_a) {rel(r.u, u_ode, max(abs(u_f), q_f / 3)):.2e} (of max(|u_f|, q_f/3));\n    end: q/p' / M - 1 "
          f"{r.q[-1] / r.p[-1] / M - 1:.2e}, p' {r.p[-1] / p_f - 1:.2e}, q {r.q[-1] / q_f - 1:.2e}, "
          f"u - u_f {(r.u[-1] - u_f) / max(abs(u_f), q_f / 3):.2e} against p'_f = {p_f:.3f}, q_f = {q_f:.3f}, "
          f"u_f = {u_f:.3f} kPa")
    return r


def drained(OCR, n):
    ref = CamClayTriaxial(LAM, KAP, M, NU, 1 / (1 - N0), P0, OCR)
    p_f, q_f, ev_f = ref.drained_failure()
    r = run(OCR, 0.8, n, drained=True)
    _, q_ode, ev_ode = ref.drained(r.eps_a)
    print(f"drained OCR {OCR:g}, {n} increments to 80%: sigma'_r residual {r.residual:.1e} kPa, "
          f"p' - p'_0 - q/3 {rel(r.p, P0 + r.q / 3, P0):.1e}, eps_v(q) {rel(r.eps_v, ref.drained_volumetric_strain(r.q), ev_f):.2e} "
          f"(of eps_v,f), q(eps_a) {rel(r.q, q_ode, q_f):.2e}, eps_v(eps_a) {rel(r.eps_v, ev_ode, ev_f):.2e};\n    end: "
          f"p' {r.p[-1] / p_f - 1:.2e}, q {r.q[-1] / q_f - 1:.2e}, eps_v {r.eps_v[-1] / ev_f - 1:.2e} "
          f"(rate equations at 80%: q {q_ode[-1] / q_f - 1:.2e}, eps_v {ev_ode[-1] / ev_f - 1:.2e}) against "
          f"p'_f = {p_f:.3f}, q_f = {q_f:.3f} kPa, eps_v,f = {ev_f:.5f}")
    return r


def plot(paths, path):
    import matplotlib  # (only --plot draws)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    for label, r in paths:
        ax.plot(r.p, r.q, label=label)
    p = np.linspace(0, 1.1 * max(r.p.max() for _, r in paths), 2)
    ax.plot(p, M * p, "k--", lw=0.8, label="critical state line")
    ax.set_xlabel("p' [kPa]")
    ax.set_ylabel("q [kPa]")
    ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    print(f"wrote {path}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot", action="store_true", help="write out/triaxial_paths.png")
    args = ap.parse_args()
    paths = []
    for OCR in (1.0, 1.5, 4.0):
        for n in (1200, 2400):
            r = undrained(OCR, n)
        paths.append((f"undrained OCR {OCR:g}", r))
    for OCR in (1.0, 1.5):
        for n in (2000, 4000):
            r = drained(OCR, n)
        paths.append((f"drained OCR {OCR:g}", r))
    if args.plot:
        plot(paths, Path("out") / "triaxial_paths.png")


if __name__ == "__main__":
    main()
