"""Figures a geotechnical modeller would otherwise draw by hand (matplotlib, Agg backend).

Units on every axis: time [s], settlement [mm], excess pore pressure [kPa], height [m].
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_settlement(result, path, theory=None, references=(), title=None):
    """Settlement [mm] of each gauge against time [s], with a theory and reference curves.

    Args:
        result: a `jmpm.Result`.
        path: PNG file to write.
        theory: optional `jmpm.analytic.Terzaghi` drawn as a dashed line.
        references: (label, times [s], settlement [m]) tuples, e.g. an FEM history.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    t = np.asarray(result.times)
    s = np.asarray(result.settlements)
    for i, g in enumerate(result.scene.gauges):
        ax.plot(t, 1e3 * s[:, i], label=f"MPM-FDM {g.name or i}")
    tt = np.linspace(0, t[-1], 400)[1:]
    if theory is not None:
        ax.plot(tt, 1e3 * theory.settlement(tt), "k--", label="Terzaghi (1D theory)")
    for label, tr, sr in references:
        ax.plot(np.asarray(tr), 1e3 * np.asarray(sr), ":", lw=2, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("settlement [mm]")
    ax.invert_yaxis()
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title or result.scene.name)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_isochrones(result, path, times, theory=None, title=None):
    """Excess pore pressure [kPa] at the sensors against their height [m], at chosen times [s]."""
    fig, ax = plt.subplots(figsize=(5.0, 5.2))
    t = np.asarray(result.times)
    y = result.scene.sensor_positions[:, 1]
    order = np.argsort(y)
    for k, tq in enumerate(times):
        i = int(np.argmin(np.abs(t - tq)))
        (line,) = ax.plot(np.asarray(result.pore_pressure)[i, order], y[order], "o", label=f"MPM t = {t[i]:.0f} s")
        if theory is not None:
            ytop = max(getattr(b, "y1", 0.0) for b in result.scene.bodies)
            yy = np.linspace(0, ytop, 200)
            ax.plot(theory.pressure(ytop - yy, t[i])[0], yy, "-", color=line.get_color(), lw=1)
    ax.set_xlabel("excess pore pressure [kPa]")
    ax.set_ylabel("height y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"{result.scene.name}: isochrones (lines: theory)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_calibration(cal, scene, observations, fitted_result, path, truth=None):
    """Loss and parameter path of a `jmpm.inverse.Calibration`, and fitted against observed.

    Args:
        cal: the calibration.  scene: its scene.  observations: the `Series` list.
        fitted_result: `jmpm.simulate(cal.params, scene)`.
        path: PNG file.  truth: optional {name: value} drawn as reference lines.
    """
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.0))
    ax = axes[0]
    ax.semilogy(np.arange(len(cal.loss_history)), cal.loss_history, "o-")
    ax.set_xlabel("iteration")
    ax.set_ylabel("misfit 1/2 sum ((model - obs)/sigma)^2")
    ax = axes[1]
    names = cal.names
    for n in names:
        v = np.array([p[n] for p in cal.param_history])
        ref = truth[n] if truth else cal.fitted[n]
        ax.plot(v / ref, "o-", label=f"{n} / {'truth' if truth else 'fit'}")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("parameter (relative)")
    ax.legend()
    ax = axes[2]
    t = np.asarray(fitted_result.times)
    for o in observations:
        if o.kind == "settlement":
            model, scale, unit = np.asarray(fitted_result.settlements[:, o.index]) * 1e3, 1e3, "mm"
            label = f"settlement {scene.gauges[o.index].name} [{unit}]"
        else:
            model, scale, unit = np.asarray(fitted_result.pore_pressure[:, o.index]), 1.0, "kPa"
            x, y = scene.sensor_positions[o.index]
            label = f"p at ({x:g}, {y:g}) m [{unit}]"
        (ln,) = ax.plot(t, model, lw=1.5, label=label)
        ax.plot(o.times, o.values * scale, ".", ms=3, color=ln.get_color())
    ax.set_xlabel("time [s]")
    ax.set_ylabel("fitted (lines) and observed (dots)")
    ax.legend(fontsize=7)
    se = ", ".join(f"{n} = {cal.fitted[n]:.4g} ± {cal.std_errors[n]:.2g}" for n in names)
    fig.suptitle(f"{scene.name}: {se}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_deformed(x, u, p, path, magnification=50.0, title=None, cell_size=None):
    """The deformed body coloured by excess pore pressure (like the paper's Fig. 3).

    Args:
        x: (n_p, 2) current particle positions [m]; u: (n_p, 2) displacements [m];
        p: (n_p,) excess pore pressure [kPa]; magnification: displacement scale factor.
    """
    x, u, p = np.asarray(x), np.asarray(u), np.asarray(p)
    shown = x - u + magnification * u
    fig, ax = plt.subplots(figsize=(7.0, 4.4))
    size = 4.0 if cell_size is None else max(1.0, 30.0 * cell_size)
    sc = ax.scatter(shown[:, 0], shown[:, 1], c=p, s=size, cmap="viridis", marker="s", linewidths=0)
    fig.colorbar(sc, ax=ax, label="excess pore pressure [kPa]")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"deformed shape (displacement x {magnification:g})")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
