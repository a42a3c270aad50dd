"""Figures a geotechnical modeller would otherwise draw by hand (matplotlib).

Units on every axis: time [s], settlement [mm], excess pore pressure [kPa], load [kPa],
coordinates [m].  Figures are built with `matplotlib.figure.Figure` (no pyplot state, the backend
of a notebook is left alone) and written to a temporary name that is renamed into place, so a
failure never leaves a half-written PNG.
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.figure import Figure

from jmpm.io.hdf5 import atomic_path
from jmpm.problem.scene import as_polygon


def with_user_mode(path) -> None:
    """Give `path` the mode a new file gets under the user's umask (0o666 & ~umask): the temporary
    file of `atomic_path` is created 0600 by `tempfile.mkstemp`."""
    umask = os.umask(0)  # the only way to read the umask is to set it: put it straight back
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


def _save(fig, path, dpi=120):
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
        with_user_mode(tmp)
    return path


def _times(result):
    return np.asarray(result.times, dtype=float)


def _draw_loads(ax, scene, t_end):
    """Each surface load's q(t) [kPa] on `ax`, with the end of its loading marked."""
    tt = np.linspace(0.0, t_end, 600)
    for i, ld in enumerate(scene.loads):
        tab = ld.q.table()
        q = np.interp(tt, tab.times, tab.values) if len(tab.times) > 1 else np.full_like(tt, tab.values[0])
        q[tt < tab.times[0]] = 0.0
        ax.plot(tt, q, lw=1.5, label=f"load {i} on x = {ld.x0:g}..{ld.x1:g} m")
    ax.set_ylabel("load [kPa]")
    ax.grid(alpha=0.3)
    if scene.loads:
        ax.legend(fontsize=7, loc="lower right")
    else:
        ax.text(0.5, 0.5, "no surface load", transform=ax.transAxes, ha="center", va="center")


def _load_end(scene) -> float:
    ends = [ld.q.table().times[-1] for ld in scene.loads]
    return max(ends) if ends else 0.0


def plot_settlement(result, path, theory=None, references=(), title=None, reference=None):
    """Settlement [mm] of each gauge against time [s] from t = 0, under the load history q(t).

    Args:
        result: a `jmpm.Result` (or anything with times, settlements and scene).
        path: PNG file to write.
        theory: optional `jmpm.analytic.Terzaghi` drawn as a dashed line.
        references: (label, times [s], settlement [m]) tuples, e.g. an FEM history.
        reference: optional stored FEM reference (dict from `jmpm.fem.references`), one dotted
            line per gauge in the gauge's colour.
    """
    scene = result.scene
    t = _times(result)
    s = np.asarray(result.settlements)
    fig = Figure(figsize=(6.8, 5.6))
    ax_q, ax = fig.subplots(2, 1, sharex=True, gridspec_kw=dict(height_ratios=(1, 2.6)))
    _draw_loads(ax_q, scene, t[-1])
    t_load = _load_end(scene)
    for i, g in enumerate(scene.gauges):
        (ln,) = ax.plot(t, 1e3 * s[:, i], label=f"MPM-FDM {g.name or i}")
        if reference is not None:
            ax.plot(reference["times"], 1e3 * reference["settlements"][:, i], ":", lw=2.2, color=ln.get_color(),
                    label=f"FEM {g.name or i}")
    if theory is not None:
        tt = np.linspace(0, t[-1], 400)[1:]
        ax.plot(tt, 1e3 * theory.settlement(tt), "k--", lw=1, label="Terzaghi (1D theory)")
    for label, tr, sr in references:
        ax.plot(np.asarray(tr), 1e3 * np.asarray(sr), ":", lw=2, label=label)
    if 0 < t_load < t[-1]:
        for a in (ax_q, ax):
            a.axvline(t_load, color="0.5", lw=0.8, ls="--")
        ax.text(t_load, 0.02, " end of loading", transform=ax.get_xaxis_transform(), fontsize=7, color="0.4")
    ax.set_xlim(0, t[-1])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("settlement [mm]")
    ax.invert_yaxis()
    ax.grid(alpha=0.3)
    if scene.gauges:
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no settlement gauge in this scene", transform=ax.transAxes, ha="center")
    ax_q.set_title(title or f"{scene.name}: settlement under the load history")
    return _save(fig, path)


def plot_pressures(result, path, theory=None, reference=None, title=None):
    """Excess pore pressure [kPa] against time [s] at every sensor (labelled by its position), with
    the stored FEM history (dotted) and Terzaghi (dashed) where given."""
    scene = result.scene
    t = _times(result)
    pp = np.asarray(result.pore_pressure)
    fig = Figure(figsize=(7.4, 4.6))
    ax = fig.subplots()
    top = max(float(np.asarray(_polygon_vertices(b))[:, 1].max()) for b in scene.bodies)
    for j, (x, y) in enumerate(scene.sensor_positions):
        (ln,) = ax.plot(t, pp[:, j], lw=1.3, label=f"({x:g}, {y:g}) m")
        if reference is not None:
            ax.plot(reference["times"], reference["pore_pressure"][:, j], ":", lw=2, color=ln.get_color())
        if theory is not None:
            tt = np.linspace(0, t[-1], 300)[1:]
            ax.plot(tt, theory.pressure(np.array([top - y]), tt)[:, 0], "--", lw=0.8, color=ln.get_color())
    ax.set_xlim(0, t[-1])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("excess pore pressure [kPa]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=2, title="sensor (x, y), initial", title_fontsize=7)
    extra = ", ".join(s for s, on in (("dotted: FEM", reference is not None), ("dashed: Terzaghi", theory is not None))
                      if on)
    ax.set_title(title or f"{scene.name}: pore pressure at the sensors" + (f" ({extra})" if extra else ""))
    return _save(fig, path)


def plot_isochrones(result, path, times=None, theory=None, title=None):
    """Excess pore pressure [kPa] against height [m] at chosen times [s] for sensors on one
    vertical (a column); with `theory`, its isochrones as lines.  Default times: five frames
    spread over the history, the end of the loading among them."""
    scene = result.scene
    xs = scene.sensor_positions[:, 0]
    if len(xs) == 0 or np.ptp(xs) > 1e-9:
        raise ValueError("isochrones need sensors on one vertical line (a column); use plot_pressures")
    t = _times(result)
    if times is None:
        t_load = _load_end(scene)
        picks = set(np.linspace(0, t[-1], 6)[1:]) | ({t_load} if 0 < t_load < t[-1] else set())
        times = sorted(picks)
    fig = Figure(figsize=(5.2, 5.4))
    ax = fig.subplots()
    y = scene.sensor_positions[:, 1]
    order = np.argsort(y)
    top = max(float(np.asarray(_polygon_vertices(b))[:, 1].max()) for b in scene.bodies)
    for tq in times:
        i = int(np.argmin(np.abs(t - tq)))
        (line,) = ax.plot(np.asarray(result.pore_pressure)[i, order], y[order], "o", label=f"t = {t[i]:.0f} s")
        if theory is not None:
            yy = np.linspace(0, top, 200)
            ax.plot(theory.pressure(top - yy, t[i])[0], yy, "-", color=line.get_color(), lw=1)
    ax.set_xlabel("excess pore pressure [kPa]")
    ax.set_ylabel("height y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"{scene.name}: isochrones at x = {xs[0]:g} m" + (" (lines: Terzaghi)" if theory else ""))
    return _save(fig, path)


def _polygon_vertices(body):

    return as_polygon(body).vertices


def plot_calibration(cal, scene, observations, fitted_result, path, truth=None):
    """Loss and parameter path of a `jmpm.inverse.Calibration`, and fitted against observed.

    Args:
        cal: the calibration.  scene: its scene.  observations: the `Series` list.
        fitted_result: `jmpm.simulate(cal.params, scene)`.
        path: PNG file.  truth: optional {name: value} drawn as reference lines.
    """
    fig = Figure(figsize=(14, 4.0))
    axes = fig.subplots(1, 3)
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
    return _save(fig, path, dpi=110)


def _body_figure(scene, x):
    """(figure, axes, marker size for material points at x (n_p, 2), point spacing h [m]) with the
    bodies' undeformed outlines drawn."""
    fig = Figure(figsize=(7.6, 4.8))
    ax = fig.subplots()
    for i, b in enumerate(scene.bodies):
        v = np.asarray(_polygon_vertices(b))
        v = np.vstack([v, v[:1]])
        ax.plot(v[:, 0], v[:, 1], "-", color="0.35", lw=0.9, label="undeformed outline" if i == 0 else None)
    h = scene.grid.cell_size / scene.points_per_cell
    return fig, ax, max(1.0, (72.0 * 6.0 * h / max(np.ptp(x[:, 0]), 1e-9)) ** 2), h


def _finish_body_axes(ax):
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7, loc="lower right")


def plot_deformed(scene, x, u, p, time, path, magnification=None, title=None):
    """The deformed body at one frame, coloured by excess pore pressure (like the paper's Fig. 3;
    a dry scene by the displacement's magnitude), over the undeformed outline, with the surface
    loads and the sensors drawn.

    Args:
        scene: the scene of the run.
        x: (n_p, 2) current particle positions [m]; u: (n_p, 2) displacements [m];
        p: (n_p,) excess pore pressure [kPa]; time: the frame's time [s].
        path: PNG file.  magnification: displacement scale factor; None: 50, or 1 (true scale)
            where a point has moved more than 2% of the body's size (large deformation).
    """
    x, u, p = np.asarray(x), np.asarray(u), np.asarray(p)
    x0 = x - u
    if magnification is None:
        size_body = max(np.ptp(x0[:, 0]), np.ptp(x0[:, 1]), 1e-12)
        magnification = 1.0 if np.max(np.abs(u)) > 0.02 * size_body else 50.0
    shown = x0 + magnification * u
    fig, ax, size, h = _body_figure(scene, x0)
    colour, label = (p, "excess pore pressure [kPa]") if scene.water else (np.hypot(u[:, 0], u[:, 1]), "displacement [m]")
    sc = ax.scatter(shown[:, 0], shown[:, 1], c=colour, s=size, cmap="viridis", marker="s", linewidths=0)
    fig.colorbar(sc, ax=ax, label=label)
    for i, ld in enumerate(scene.loads):
        tab = ld.q.table()
        q = float(np.interp(time, tab.times, tab.values)) if len(tab.times) > 1 else tab.values[0]
        xs = np.linspace(ld.x0, ld.x1, max(3, int(np.ceil((ld.x1 - ld.x0) / (2 * h))) + 1))
        y_top = scene.top_surface(xs)[0]
        # the deformed surface under the load: the displacement of the nearest top particles
        near = np.argmin(np.abs(x0[None, :, 0] - xs[:, None]) + 1e3 * np.abs(x0[None, :, 1] - y_top[:, None]) / h,
                         axis=1)
        y_def = y_top + magnification * u[near, 1]
        ax.plot(xs, y_def, color="tab:red", lw=2.5, label=f"load {q:.3g} kPa" if i == 0 else f"load {i}: {q:.3g} kPa")
        arrow = 0.06 * max(np.ptp(x0[:, 1]), 1e-9)
        for xa, ya in zip(xs[:: max(1, len(xs) // 6)], y_def[:: max(1, len(xs) // 6)]):
            ax.annotate("", xy=(xa, ya), xytext=(xa, ya + arrow), arrowprops=dict(arrowstyle="->", color="tab:red"))
    if scene.sensors:
        sp = scene.sensor_positions
        near = np.argmin(np.sum((x0[None, :, :] - sp[:, None, :]) ** 2, axis=2), axis=1)
        ss = sp + magnification * u[near]
        ax.plot(ss[:, 0], ss[:, 1], "x", color="k", ms=5, label="sensors")
    _finish_body_axes(ax)
    ax.set_title(title or f"{scene.name}, t = {time:.6g} s (displacement x {magnification:g})")
    return _save(fig, path)


def plot_footing(result, path, title=None, reference=None):
    """Load-settlement curve of each rigid footing: mean bearing pressure [kPa] (force over the
    footing's modelled width) against settlement [mm].

    Args:
        result: a `jmpm.Result` (or anything with footing_force, footing_settlement and scene).
        path: PNG file.  reference: optional (label, pressure [kPa]) drawn as a horizontal line,
            e.g. a bearing capacity.
    """
    scene = result.scene
    F = np.asarray(result.footing_force, dtype=float)
    s = np.asarray(result.footing_settlement, dtype=float)
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.subplots()
    for i, ft in enumerate(scene.footings):
        width = ft.x1 - ft.x0
        ax.plot(1e3 * s[:, i], F[:, i] / width, lw=1.8,
                label=f"{ft.name or f'footing {i}'} on x = {ft.x0:g}..{ft.x1:g} m ({'rough' if ft.rough else 'smooth'})")
    if reference is not None:
        ax.axhline(reference[1], color="k", ls="--", lw=1, label=reference[0])
    ax.set_xlabel("settlement [mm]")
    ax.set_ylabel("mean pressure under the footing [kPa]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(title or f"{scene.name}: load-settlement")
    return _save(fig, path)


def plot_plastic_strain(scene, x, eq_plastic_strain, time, path, title=None):
    """The body at one frame at true scale (the failure mechanism), coloured by the accumulated
    equivalent plastic strain [-], over the undeformed outline.

    Args:
        scene: the scene of the run.  x: (n_p, 2) current particle positions [m];
        eq_plastic_strain: (n_p,) [-]; time: the frame's time [s].  path: PNG file.
    """
    x, e = np.asarray(x), np.asarray(eq_plastic_strain)
    fig, ax, size, _ = _body_figure(scene, x)
    sc = ax.scatter(x[:, 0], x[:, 1], c=e, s=size, cmap="magma_r", marker="s", linewidths=0, vmin=0.0)
    fig.colorbar(sc, ax=ax, label="equivalent plastic strain [-]")
    for ft in scene.footings:
        ax.plot([ft.x0, ft.x1], [np.max(x[:, 1]) + 0.02 * np.ptp(x[:, 1])] * 2, color="tab:red", lw=3)
    _finish_body_axes(ax)
    ax.set_title(title or f"{scene.name}, t = {time:.6g} s: plastic strain (true scale)")
    return _save(fig, path)
