"""Figures a geotechnical modeller would otherwise draw by hand (matplotlib).

Units on every axis: time in an engineering unit chosen from the run's length (s, min, h, day or
year; `time_unit=` picks one), settlement [mm], excess pore pressure [kPa], load [kPa], coordinates
[m].  Figures are built with `matplotlib.figure.Figure` (no pyplot state, the backend of a notebook
is left alone) and written to a temporary name that is renamed into place, so a failure never leaves
a half-written PNG.  Every function given ``path=None`` returns the `Figure` instead of writing it.

The bodies are drawn from the material points' reference positions and the bodies' outlines: a
triangulation of both in the reference configuration, carried to the drawn positions and coloured
by the field interpolated linearly over each triangle.  The drawn body is continuous, and its edge
follows the outline given in the scene (a slope is a straight line, not the stair of the points'
squares).  Where that mesh has torn (a slip surface, a runout), the triangles of the drawn points'
own Delaunay triangulation, at most 3 point spacings long, fill beneath it.
"""

from __future__ import annotations

import numpy as np
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator
from matplotlib.tri import Triangulation
from mpl_toolkits.axes_grid1 import make_axes_locatable
from scipy.spatial import cKDTree

from jmpm.discretisation import material_points
from jmpm.io.hdf5 import atomic_path
from jmpm.problem.scene import as_polygon
from jmpm.problem.units import TIME_UNITS, pick_time_unit  # noqa: F401  (TIME_UNITS: also this module's name)


def _format_time(t: float, unit: tuple[str, float]) -> str:
    return f"{t / unit[1]:.4g} {unit[0]}"


def _save(fig, path, dpi=120):
    """Write `fig` to the PNG `path` (returned), or return `fig` itself when path is None."""
    if path is None:
        return fig
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png", bbox_inches="tight")  # (the user's file mode: `atomic_path`)
    return path


def _new_figure(figsize):
    return Figure(figsize=figsize, layout="constrained")


def _times(result):
    return np.asarray(result.times, dtype=float)


def _time_axis_end(t, scene) -> float:
    """The end [s] of a time axis: the last frame's time, or the scene's t_end for a run that holds
    only its t = 0 frame (stopped in its first chunk)."""
    return float(t[-1]) if t[-1] > 0 else float(scene.t_end)


def _draw_loads(ax, scene, t_end, unit):
    """Each surface load's q(t) [kPa] on `ax` (time in `unit`)."""
    tt = np.linspace(0.0, t_end, 600)
    for i, ld in enumerate(scene.loads):
        tab = ld.q.table()
        q = np.interp(tt, tab.times, tab.values) if len(tab.times) > 1 else np.full_like(tt, tab.values[0])
        q[tt < tab.times[0]] = 0.0
        ax.plot(tt / unit[1], q, lw=1.5, label=f"load {i} on x = {ld.x0:g}..{ld.x1:g} m")


def _footing_name(ft, i):
    return ft.name or f"footing {i}"


def _footing_area(scene, ft):
    """The footing's modelled area as its force is counted: its width x1 - x0 [m2 per m] in plane
    strain, (x1^2 - x0^2) / 2 [m2/rad] in axisymmetry (a disc or an annulus, per radian)."""
    return 0.5 * (ft.x1**2 - ft.x0**2) if scene.axisymmetric else ft.x1 - ft.x0


def _draw_footing_pressures(ax, result, unit):
    """Each footing's mean pressure [kPa] (force over its modelled area) at every frame."""
    t = _times(result)
    F = np.asarray(result.footing_force, dtype=float)
    for i, ft in enumerate(result.scene.footings):
        ax.plot(t / unit[1], F[:, i] / _footing_area(result.scene, ft), "o-", ms=2.5, lw=1.5,
                label=f"footing {_footing_name(ft, i)} (mean pressure)")


def _draw_load_settlement(ax, result, reference=None):
    """Load-settlement curve of each footing: mean pressure [kPa] against settlement [mm], one
    marker per frame (every frame of the run, loading and holding)."""
    F = np.asarray(result.footing_force, dtype=float)
    s = np.asarray(result.footing_settlement, dtype=float)
    for i, ft in enumerate(result.scene.footings):
        ax.plot(1e3 * s[:, i], F[:, i] / _footing_area(result.scene, ft), "o-", ms=3, lw=1.5,
                label=f"{_footing_name(ft, i)} on x = {ft.x0:g}..{ft.x1:g} m ({'rough' if ft.rough else 'smooth'})")
    if reference is not None:
        ax.axhline(reference[1], color="k", ls="--", lw=1.2, zorder=3, label=reference[0])
    ax.set_xlabel("footing settlement [mm]")
    ax.set_ylabel("mean pressure under the footing [kPa]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")


def _load_end(scene) -> float:
    ends = [ld.q.table().times[-1] for ld in scene.loads]
    ends += [ft.program.table().times[-1] for ft in scene.footings if ft.force_controlled]
    return max(ends) if ends else 0.0


def stage_label(stage) -> str:
    """A stage's label on a time axis: its name, else what it places (+) and removes (-)."""
    if stage.name:
        return stage.name
    return ", ".join([f"+{n}" for n in stage.activate] + [f"-{n}" for n in stage.deactivate])


def mark_stages(axes, scene, unit, label=True):
    """The construction stages (`Scene.stages`) on time axes: a shaded span over each stage's ramp
    (time in `unit`, (name, seconds)), a line at its start and, on the first axis with `label`, its
    label (`stage_label`) at the top."""
    for k, st in enumerate(scene.stages):
        for i, ax in enumerate(axes):
            ax.axvspan(st.start / unit[1], st.end / unit[1], color="tab:olive", alpha=0.12, lw=0, zorder=0)
            ax.axvline(st.start / unit[1], color="tab:olive", lw=0.8, zorder=1)
            if label and i == 0:
                ax.text(st.start / unit[1], 0.98 - 0.06 * (k % 3), " " + stage_label(st), transform=ax.get_xaxis_transform(),
                        fontsize=7, color="tab:olive", va="top")


def _load_panel(ax, result, unit):
    """The top panel of `plot_settlement`: surface loads and footing pressures [kPa] against time."""
    scene = result.scene
    _draw_loads(ax, scene, _times(result)[-1], unit)
    if scene.footings:
        _draw_footing_pressures(ax, result, unit)
    ax.set_ylabel("load [kPa]")
    ax.grid(alpha=0.3)
    if scene.loads or scene.footings:
        ax.legend(fontsize=7, loc="lower right")


def _settlement_lines(ax, result, theory, references, reference, unit):
    """Gauges' and footings' settlement [mm] against time, with the references."""
    scene = result.scene
    t = _times(result) / unit[1]
    s = np.asarray(result.settlements)
    for i, g in enumerate(scene.gauges):
        (ln,) = ax.plot(t, 1e3 * s[:, i], label=f"MPM-FDM {g.name or i}")
        if reference is not None:
            ax.plot(np.asarray(reference["times"]) / unit[1], 1e3 * reference["settlements"][:, i], ":", lw=2.2,
                    color=ln.get_color(), zorder=3, label=f"FEM {g.name or i}")
    if scene.footings:
        sf = np.asarray(result.footing_settlement, dtype=float)
        for i, ft in enumerate(scene.footings):
            ax.plot(t, 1e3 * sf[:, i], "o-", ms=2.5, lw=1.8, label=f"footing {_footing_name(ft, i)}")
    if theory is not None:
        tt = np.linspace(0, t[-1] * unit[1], 400)[1:]
        ax.plot(tt / unit[1], 1e3 * theory.settlement(tt), "k--", lw=1.4, zorder=3, label="Terzaghi (1D theory)")
    for label, tr, sr in references:
        ax.plot(np.asarray(tr) / unit[1], 1e3 * np.asarray(sr), ":", lw=2, zorder=3, label=label)


def plot_settlement(result, path, theory=None, references=(), title=None, reference=None, time_unit="auto"):
    """Settlement [mm] of each gauge (and each rigid footing) against time from t = 0, under the load
    history: the surface loads' q(t) and the footings' mean pressure [kPa] (no load panel for a scene
    with neither); construction stages shaded and labelled on the time axes (`mark_stages`).  A
    scene with footings gets a third panel, the footings' load-settlement curves
    (every frame).

    Args:
        result: a `jmpm.Result` (or anything with times, settlements, scene and, with footings,
            footing_force and footing_settlement).
        path: PNG file to write; None: return the `Figure`.
        theory: optional `jmpm.analytic.Terzaghi` drawn as a dashed black line.
        references: (label, times [s], settlement [m]) tuples, e.g. an FEM history.
        reference: optional stored FEM reference (dict from `jmpm.fem.references`), one dotted
            line per gauge in the gauge's colour.
        time_unit: "auto" (from the run's length, `pick_time_unit`) or "s", "min", "h", "day", "year".
    """
    scene = result.scene
    t = _times(result)
    unit = pick_time_unit(t[-1], time_unit)
    fig = _new_figure((11.0 if scene.footings else 6.8, 5.6))
    if scene.footings:
        grid = fig.add_gridspec(2, 2, height_ratios=(1, 2.6), width_ratios=(1.5, 1))
        ax_q = fig.add_subplot(grid[0, 0])
        ax = fig.add_subplot(grid[1, 0], sharex=ax_q)
        _draw_load_settlement(fig.add_subplot(grid[:, 1]), result)
    elif scene.loads:
        ax_q, ax = fig.subplots(2, 1, sharex=True, gridspec_kw=dict(height_ratios=(1, 2.6)))
    else:  # neither loads nor footings (a collapse under gravity): no load panel
        ax_q, ax = None, fig.subplots()
    if ax_q is not None:
        _load_panel(ax_q, result, unit)
        ax_q.set_xlabel(f"time [{unit[0]}]")
    _settlement_lines(ax, result, theory, references, reference, unit)
    mark_stages([ax] if ax_q is None else [ax_q, ax], scene, unit)
    t_load = _load_end(scene)
    if 0 < t_load < t[-1]:
        for a in (ax_q, ax) if ax_q is not None else (ax,):
            a.axvline(t_load / unit[1], color="0.5", lw=0.8, ls="--")
        ax.text(t_load / unit[1], 0.02, " end of loading", transform=ax.get_xaxis_transform(), fontsize=7, color="0.4")
    ax.set_xlim(0, _time_axis_end(t, scene) / unit[1])
    ax.set_xlabel(f"time [{unit[0]}]")
    ax.set_ylabel("settlement [mm]")
    ax.invert_yaxis()
    ax.grid(alpha=0.3)
    if scene.gauges or scene.footings:
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no settlement gauge in this scene", transform=ax.transAxes, ha="center")
    fig.suptitle(title or f"{scene.name}: settlement under the load history")
    return _save(fig, path)


def _style_legend_entries(reference, theory):
    """Legend proxies that say which line style is which source."""
    out = [Line2D([], [], color="0.3", lw=1.3, label="MPM-FDM (solid)")]
    if reference is not None:
        out.append(Line2D([], [], color="0.3", ls=":", lw=2, label="FEM reference (dotted)"))
    if theory is not None:
        out.append(Line2D([], [], color="k", ls="--", lw=1.4, label="Terzaghi (dashed, darker)"))
    return out


def _darker(colour, f=0.55):
    """`colour` mixed with black: a reference line drawn over the solver's line stays visible."""
    return tuple(f * c for c in to_rgb(colour))


def plot_pressures(result, path, theory=None, reference=None, title=None, time_unit="auto"):
    """Excess pore pressure [kPa] against time at every sensor (labelled by its initial position),
    construction stages marked (`mark_stages`), with the stored FEM history (dotted, in the sensor's
    colour) and Terzaghi (dashed, in a darker
    shade of the sensor's colour, drawn over the solver's lines) where given.

    Args:
        result: a `jmpm.Result`.  path: PNG file; None: return the `Figure`.
        theory: optional `jmpm.analytic.Terzaghi`.  reference: optional stored FEM reference.
        time_unit: "auto" (`pick_time_unit`) or "s", "min", "h", "day", "year".
    """
    scene = result.scene
    t = _times(result)
    unit = pick_time_unit(t[-1], time_unit)
    pp = np.asarray(result.pore_pressure)
    fig = _new_figure((7.4, 4.6))
    ax = fig.subplots()
    top = max(float(np.asarray(_polygon_vertices(b))[:, 1].max()) for b in scene.bodies)
    for j, (x, y) in enumerate(scene.sensor_positions):
        (ln,) = ax.plot(t / unit[1], pp[:, j], lw=1.3, label=f"({x:g}, {y:g})")
        if reference is not None:
            ax.plot(np.asarray(reference["times"]) / unit[1], reference["pore_pressure"][:, j], ":", lw=2,
                    color=ln.get_color(), zorder=3)
        if theory is not None:
            tt = np.linspace(0, t[-1], 300)[1:]
            ax.plot(tt / unit[1], theory.pressure(np.array([top - y]), tt)[:, 0], "--", lw=1.4,
                    color=_darker(ln.get_color()), zorder=4)
    mark_stages([ax], scene, unit)
    ax.set_xlim(0, _time_axis_end(t, scene) / unit[1])
    ax.set_xlabel(f"time [{unit[0]}]")
    ax.set_ylabel("excess pore pressure [kPa]")
    ax.grid(alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    if reference is not None or theory is not None:
        handles += _style_legend_entries(reference, theory)
    ax.legend(handles=handles, fontsize=6, ncol=2, title="piezometer at (x, y) [m] (initial position)",
              title_fontsize=7)
    ax.set_title(title or f"{scene.name}: excess pore pressure at the piezometers")
    return _save(fig, path)


def plot_isochrones(result, path, times=None, theory=None, title=None, time_unit="auto"):
    """Excess pore pressure [kPa] against height [m] at chosen times [s] for sensors on one
    vertical (a column); with `theory`, its isochrones as lines.  Default times: five frames
    spread over the history, the end of the loading among them.  path: PNG file; None: return the
    `Figure`.  time_unit: the unit of the times in the legend ("auto": `pick_time_unit`)."""
    scene = result.scene
    xs = scene.sensor_positions[:, 0]
    if len(xs) == 0 or np.ptp(xs) > 1e-9:
        raise ValueError("isochrones need sensors on one vertical line (a column); use plot_pressures")
    t = _times(result)
    unit = pick_time_unit(t[-1], time_unit)
    if times is None:
        t_load = _load_end(scene)
        picks = set(np.linspace(0, t[-1], 6)[1:]) | ({t_load} if 0 < t_load < t[-1] else set())
        times = sorted(picks)
    fig = _new_figure((5.2, 5.4))
    ax = fig.subplots()
    y = scene.sensor_positions[:, 1]
    order = np.argsort(y)
    top = max(float(np.asarray(_polygon_vertices(b))[:, 1].max()) for b in scene.bodies)
    for tq in times:
        i = int(np.argmin(np.abs(t - tq)))
        (line,) = ax.plot(np.asarray(result.pore_pressure)[i, order], y[order], "o",
                          label=f"t = {_format_time(t[i], unit)}")
        if theory is not None:
            yy = np.linspace(0, top, 200)
            ax.plot(theory.pressure(top - yy, t[i])[0], yy, "-", color=line.get_color(), lw=1)
    ax.set_xlabel("excess pore pressure [kPa]")
    ax.set_ylabel("height y [m]")
    ax.grid(alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    if theory is not None:
        handles += [Line2D([], [], color="0.3", ls="", marker="o", label="MPM-FDM (points)"),
                    Line2D([], [], color="0.3", lw=1, label="Terzaghi (lines)")]
    ax.legend(handles=handles, fontsize=8)
    ax.set_title(title or f"{scene.name}: isochrones at x = {xs[0]:g} m")
    return _save(fig, path)


def _polygon_vertices(body):

    return as_polygon(body).vertices


def _calibration_history(axes, cal, truth):
    """Misfit and relative parameter path of a calibration against the iteration."""
    ax = axes[0]
    ax.semilogy(np.arange(len(cal.loss_history)), cal.loss_history, "o-")
    ax.set_xlabel("iteration [-]")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("misfit 1/2 sum ((model - obs)/sigma)^2 [-]")
    ax = axes[1]
    for n in cal.names:
        v = np.array([p[n] for p in cal.param_history])
        ref = truth[n] if truth else cal.fitted[n]
        ax.plot(v / ref, "o-", label=f"{n} / {'truth' if truth else 'fit'}")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("iteration [-]")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel(f"parameter / {'truth' if truth else 'fitted value'} [-]")
    ax.legend()


def plot_calibration(cal, scene, observations, fitted_result, path, truth=None, time_unit="auto"):
    """Loss and parameter path of a `jmpm.inverse.Calibration`, and fitted against observed: the
    settlements [mm] and the pore pressures [kPa] each in a panel of their own.

    Args:
        cal: the calibration.  scene: its scene.  observations: the `Series` list.
        fitted_result: `jmpm.simulate(cal.params, scene)`.
        path: PNG file; None: return the `Figure`.  truth: optional {name: value} drawn as
            reference lines.  time_unit: "auto" (`pick_time_unit`) or "s", "min", "h", "day", "year".
    """
    kinds = [k for k in ("settlement", "pressure") if any(o.kind == k for o in observations)]
    fig = _new_figure((4.6 * (2 + len(kinds)), 4.0))
    axes = fig.subplots(1, 2 + len(kinds))
    _calibration_history(axes, cal, truth)
    t = np.asarray(fitted_result.times)
    unit = pick_time_unit(t[-1], time_unit)
    panel = {k: axes[2 + i] for i, k in enumerate(kinds)}
    for o in observations:
        ax = panel[o.kind]
        if o.kind == "settlement":
            model, scale = np.asarray(fitted_result.settlements[:, o.index]) * 1e3, 1e3
            label = f"gauge {scene.gauges[o.index].name or o.index}"
        else:
            model, scale = np.asarray(fitted_result.pore_pressure[:, o.index]), 1.0
            x, y = scene.sensor_positions[o.index]
            label = f"piezometer at ({x:g}, {y:g}) m"
        (ln,) = ax.plot(t / unit[1], model, lw=1.5, label=label + " (fitted)")
        ax.plot(np.asarray(o.times) / unit[1], o.values * scale, ".", ms=3, color=ln.get_color(), label=label + " (observed)")
    for k, ax in panel.items():
        ax.set_xlabel(f"time [{unit[0]}]")
        ax.set_ylabel("settlement [mm]" if k == "settlement" else "excess pore pressure [kPa]")
        ax.set_title("fitted (lines) and observed (dots)", fontsize=9)
        ax.legend(fontsize=7)
    se = ", ".join(f"{n} = {cal.fitted[n]:.4g} ± {cal.std_errors[n]:.2g}" for n in cal.names)
    fig.suptitle(f"{scene.name}: {se}")
    return _save(fig, path, dpi=110)


def _outline_points(scene, spacing):
    """Points along every body's outline, at most `spacing` [m] apart: (n, 2) [m]."""
    out = []
    for b in scene.bodies:
        v = np.asarray(_polygon_vertices(b), float)
        for a, c in zip(v, np.roll(v, -1, axis=0)):
            n = max(1, int(np.ceil(np.hypot(*(c - a)) / spacing)))
            out.append(a + (np.arange(n)[:, None] / n) * (c - a))
    return np.vstack(out)


def _longest_edge(corners):
    """The longest edge [m] of each triangle of `corners` (n, 3, 2)."""
    return np.max(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2), axis=1)


def _fill_mesh(shown, h):
    """The Delaunay triangles of the drawn points (n_p, 2) no longer than 3 point spacings h: what
    fills, beneath the body's mesh (`_body_mesh`), where that mesh has torn (a runout's front)."""
    tri = Triangulation(shown[:, 0], shown[:, 1])
    tri.set_mask(_longest_edge(shown[tri.triangles]) > 3.0 * h)
    return tri


def _body_mesh(scene, x0, shown, values, h):
    """(Triangulation at the drawn positions, values at its vertices) of the body.

    The vertices are the points' reference positions x0 (n_p, 2) and points along the bodies'
    outlines; the triangles are the Delaunay triangles of the reference configuration inside a
    body.  An outline point takes the drawn displacement and the value of its nearest material
    point.  A triangle stretched to more than three point spacings and three times its reference
    size is left out: the material has torn there (a slip surface, a runout front).
    """
    edge = _outline_points(scene, 0.5 * h)
    dist, near = cKDTree(x0).query(edge)
    edge, near = edge[dist > 1e-6 * h], near[dist > 1e-6 * h]  # a point on the outline is a vertex already
    ref = np.vstack([x0, edge])
    drawn = np.vstack([shown, edge + (shown - x0)[near]])
    tri = Triangulation(ref[:, 0], ref[:, 1])
    centroids = ref[tri.triangles].mean(axis=1)
    inside = np.zeros(len(centroids), bool)
    for b in scene.bodies:
        inside |= as_polygon(b).contains(centroids)
    corners_ref, corners = ref[tri.triangles], drawn[tri.triangles]
    torn = _longest_edge(corners) > np.maximum(3.0 * h, 3.0 * _longest_edge(corners_ref))
    mesh = Triangulation(drawn[:, 0], drawn[:, 1], tri.triangles, mask=~inside | torn)
    return mesh, np.concatenate([values, values[near]])


def _colour_limits(values, label, zero_span, vmin=None):
    """(vmin, vmax, colour-bar label) of a field: its range (from `vmin` where given), or, for a
    constant field, limits that mean something: [0, zero_span] for a field that is zero
    everywhere, the value +- 1% otherwise, with the label saying the field is constant."""
    lo, hi = float(np.min(values)), float(np.max(values))
    if hi - lo > 1e-12 * max(abs(lo), abs(hi), 1e-300):
        return (lo if vmin is None else min(vmin, lo)), hi, label
    if hi == 0.0:
        return 0.0, zero_span, f"{label}\n(zero everywhere)"
    band = 0.01 * abs(hi)
    return hi - band, hi + band, f"{label}\n(constant: {hi:.4g})"


def _draw_body(fig, ax, scene, x0, shown, values, label, cmap, zero_span, vmin=None):
    """The body coloured by `values` (n_p,), with a colour bar of the axes' height."""
    h = scene.grid.cell_size / scene.points_per_cell
    lo, hi, label = _colour_limits(values, label, zero_span, vmin)
    ax.tripcolor(_fill_mesh(shown, h), values, shading="gouraud", cmap=cmap, vmin=lo, vmax=hi, gid="body fill")
    mesh, vals = _body_mesh(scene, x0, shown, values, h)
    art = ax.tripcolor(mesh, vals, shading="gouraud", cmap=cmap, vmin=lo, vmax=hi, gid="body")
    cax = make_axes_locatable(ax).append_axes("right", size="4%", pad=0.12)
    fig.colorbar(art, cax=cax, label=label)
    return h


def _body_figure(scene):
    """(figure, axes) with the bodies' undeformed outlines drawn."""
    fig = Figure(figsize=(7.6, 4.8))
    ax = fig.subplots()
    for i, b in enumerate(scene.bodies):
        v = np.asarray(_polygon_vertices(b))
        v = np.vstack([v, v[:1]])
        ax.plot(v[:, 0], v[:, 1], "-", color="0.35", lw=0.9, zorder=3,
                label="undeformed outline" if i == 0 else None)
    return fig, ax


def _finish_body_axes(fig, ax, title):
    ax.set_title(title)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()


def _draw_surface_loads(ax, scene, x0, u, time, magnification, h):
    """Each surface load on the drawn surface, with its value at `time` and arrows."""
    for i, ld in enumerate(scene.loads):
        tab = ld.q.table()
        q = float(np.interp(time, tab.times, tab.values)) if len(tab.times) > 1 else tab.values[0]
        xs = np.linspace(ld.x0, ld.x1, max(3, int(np.ceil((ld.x1 - ld.x0) / (2 * h))) + 1))
        y_top = scene.top_surface(xs)[0]
        # the deformed surface under the load: the displacement of the nearest top particles
        near = np.argmin(np.abs(x0[None, :, 0] - xs[:, None]) + 1e3 * np.abs(x0[None, :, 1] - y_top[:, None]) / h,
                         axis=1)
        y_def = y_top + magnification * u[near, 1]
        ax.plot(xs, y_def, color="tab:red", lw=2.5, zorder=4,
                label=f"load {q:.3g} kPa" if i == 0 else f"load {i}: {q:.3g} kPa")
        arrow = 0.06 * max(np.ptp(x0[:, 1]), 1e-9)
        for xa, ya in zip(xs[:: max(1, len(xs) // 6)], y_def[:: max(1, len(xs) // 6)]):
            ax.annotate("", xy=(xa, ya), xytext=(xa, ya + arrow), arrowprops=dict(arrowstyle="->", color="tab:red"))


def plot_deformed(scene, x, u, p, time, path, magnification=None, title=None, time_unit="auto"):
    """The deformed body at one frame, coloured by excess pore pressure (like the paper's Fig. 3;
    a dry scene by the displacement's magnitude), over the undeformed outline, with the surface
    loads and the sensors drawn.  The body is drawn continuous from the points and the outline (the
    module's docstring), with a colour bar of the plot's height.

    Args:
        scene: the scene of the run.
        x: (n_p, 2) current particle positions [m]; u: (n_p, 2) displacements [m];
        p: (n_p,) excess pore pressure [kPa]; time: the frame's time [s].
        path: PNG file; None: return the `Figure`.  magnification: displacement scale factor;
            None: 50, or 1 (true scale) where a point has moved more than 2% of the body's size
            (large deformation).
        time_unit: the unit of the time in the title ("auto": from `scene.t_end`, `pick_time_unit`).
    """
    x, u, p = np.asarray(x, float), np.asarray(u, float), np.asarray(p, float)
    x0 = x - u
    if magnification is None:
        size_body = max(np.ptp(x0[:, 0]), np.ptp(x0[:, 1]), 1e-12)
        magnification = 1.0 if np.max(np.abs(u)) > 0.02 * size_body else 50.0
    shown = x0 + magnification * u
    fig, ax = _body_figure(scene)
    colour, label = (p, "excess pore pressure [kPa]") if scene.water else (np.hypot(u[:, 0], u[:, 1]), "displacement [m]")
    h = _draw_body(fig, ax, scene, x0, shown, colour, label, "viridis", 1.0)
    _draw_surface_loads(ax, scene, x0, u, time, magnification, h)
    if scene.sensors:
        sp = scene.sensor_positions
        near = np.argmin(np.sum((x0[None, :, :] - sp[:, None, :]) ** 2, axis=2), axis=1)
        ss = sp + magnification * u[near]
        ax.plot(ss[:, 0], ss[:, 1], "x", color="k", ms=5, zorder=5, label="piezometers")
    unit = pick_time_unit(scene.t_end, time_unit)
    _finish_body_axes(fig, ax, title or f"{scene.name}, t = {_format_time(time, unit)} (displacement x {magnification:g})")
    return _save(fig, path)


def plot_footing(result, path, title=None, reference=None, time_unit="auto"):
    """Load-settlement curve of each rigid footing, mean bearing pressure [kPa] (force over the
    footing's modelled width, or in axisymmetry its area per radian) against settlement [mm], beside
    its settlement [mm] against time;
    both with a marker at every frame of the run.

    Args:
        result: a `jmpm.Result` (or anything with times, footing_force, footing_settlement and scene).
        path: PNG file; None: return the `Figure`.  reference: optional (label, pressure [kPa])
            drawn as a horizontal line, e.g. a bearing capacity.
        time_unit: "auto" (`pick_time_unit`) or "s", "min", "h", "day", "year".
    """
    scene = result.scene
    t = _times(result)
    unit = pick_time_unit(t[-1], time_unit)
    fig = _new_figure((11.0, 4.2))
    ax, ax_t = fig.subplots(1, 2)
    _draw_load_settlement(ax, result, reference)
    s = np.asarray(result.footing_settlement, dtype=float)
    for i, ft in enumerate(scene.footings):
        ax_t.plot(t / unit[1], 1e3 * s[:, i], "o-", ms=3, lw=1.5, label=_footing_name(ft, i))
    ax_t.set_xlim(0, _time_axis_end(t, scene) / unit[1])
    ax_t.set_xlabel(f"time [{unit[0]}]")
    ax_t.set_ylabel("footing settlement [mm]")
    ax_t.invert_yaxis()
    ax_t.grid(alpha=0.3)
    ax_t.legend(fontsize=7)
    fig.suptitle(title or f"{scene.name}: footing load-settlement and settlement-time")
    return _save(fig, path)


def plot_plastic_strain(scene, x, eq_plastic_strain, time, path, title=None, u=None, time_unit="auto"):
    """The body at one frame at true scale (the failure mechanism), coloured by the accumulated
    equivalent plastic strain [-], over the undeformed outline.

    Args:
        scene: the scene of the run.  x: (n_p, 2) current particle positions [m];
        eq_plastic_strain: (n_p,) [-]; time: the frame's time [s].  path: PNG file; None: return
            the `Figure`.
        u: optional (n_p, 2) displacements [m]; None: the points' reference positions are the
            scene's `jmpm.discretisation.material_points`.
        time_unit: the unit of the time in the title ("auto": from `scene.t_end`, `pick_time_unit`).
    """
    x, e = np.asarray(x, float), np.asarray(eq_plastic_strain, float)
    x0 = material_points(scene)[0] if u is None else x - np.asarray(u, float)
    if x0.shape != x.shape:
        raise ValueError(f"{len(x)} positions but the scene has {len(x0)} material points: pass u=")
    fig, ax = _body_figure(scene)
    _draw_body(fig, ax, scene, x0, x, e, "equivalent plastic strain [-]", "magma_r", 1e-3, vmin=0.0)
    for ft in scene.footings:
        ax.plot([ft.x0, ft.x1], [np.max(x[:, 1]) + 0.02 * np.ptp(x[:, 1])] * 2, color="tab:red", lw=3,
                label="footing" if ft is scene.footings[0] else None)
    unit = pick_time_unit(scene.t_end, time_unit)
    _finish_body_axes(fig, ax, title or f"{scene.name}, t = {_format_time(time, unit)}: plastic strain (true scale)")
    return _save(fig, path)
