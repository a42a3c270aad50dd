"""Built-in reference scenes.  Units: m, s, kPa.

Each function returns a validated `jmpm.Scene`; cell size, points per cell, dt and t_end can be
overridden, and any other `Scene` field can be passed through ``**overrides``.  Every grid has one
row of empty cells above the body, so the top surface is a free (drained) surface that may move.
"""

from __future__ import annotations

import numpy as np

from jmpm.laws.mohr_coulomb import MohrCoulomb
from jmpm.problem.scene import (
    ConfigError,
    Drainage,
    Grid,
    Material,
    Polygon,
    Ramp,
    Rectangle,
    Scene,
    SettlementGauge,
    Step,
    SurfaceLoad,
    Walls,
)

COLUMN_HEIGHT = 10.0  # m
LOAD = 50.0  # kPa


def _cells(length: float, h: float, what: str) -> int:
    n = length / h
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise ConfigError(f"cell_size = {h} m must divide the {what} ({length} m) into whole cells")
    return int(round(n))


def _reference_scene(name, grid, bodies, loads, gauges, sensors, points_per_cell, dt, t_end, output_interval,
                     overrides) -> Scene:
    """The common frame of the built-in scenes: the paper's material, lateral walls roller and
    impermeable, bottom fixed and impermeable, free drained top; `overrides` win."""
    kw = dict(
        grid=grid,
        bodies=bodies,
        material=Material(),
        points_per_cell=points_per_cell,
        dt=dt,
        t_end=t_end,
        output_interval=output_interval,
        walls=Walls(left="roller", right="roller", bottom="fixed", top="free"),
        drainage=Drainage(left=False, right=False, bottom=False, top=True),
        loads=loads,
        gauges=gauges,
        sensors=sensors,
        name=name,
    )
    kw.update(overrides)
    return Scene(**kw)


def _column(name, load, cell_size, points_per_cell, dt, t_end, width_cells, output_interval, height=COLUMN_HEIGHT,
            **overrides):
    h = float(cell_size)
    ny = _cells(height, h, "column height")
    if int(width_cells) != width_cells or width_cells < 1:
        raise ConfigError(f"width_cells must be a positive integer, got {width_cells}")
    W = int(width_cells) * h
    return _reference_scene(
        name, Grid(cell_size=h, shape=(int(width_cells), ny + 1)), (Rectangle(0.0, 0.0, W, float(height)),),
        (SurfaceLoad(0.0, W, load),), (SettlementGauge(0.0, W, name="top"),),
        tuple((W / 2, float(height) * j / 10) for j in range(0, 10)),
        points_per_cell, dt, t_end, output_interval, overrides)


def seed_column(cell_size=0.5, points_per_cell=2, dt="auto", t_end=3000.0, *, width_cells=1,
                output_interval=10.0, height=COLUMN_HEIGHT, **overrides) -> Scene:
    """The paper's verification case as a column: H = 10 m, 50 kPa ramped over 1000 s, held.

    Lateral walls roller and impermeable, bottom fixed and impermeable, top free and drained.
    Material: E = 4350 kPa, nu = 0.45, rho = 1.5 Mg/m3, k = 5.52e-5 m/s (n = 0.4, Kf = 2.2e6 kPa).
    t_end = 3000 s as in the paper; dt defaults to "auto" (0.008 s at these defaults, the largest
    stable step): pass the paper's dt = 0.0005 s explicitly for its exact case (6 million steps,
    same curve).  Sensors at the column's axis at
    y = 0, 1, ..., 9 m; one settlement gauge over the whole top.

    Args:
        cell_size: h [m], must divide 10 m.
        points_per_cell: n for n x n material points per cell.
        dt: time step [s] or "auto".  t_end: end time [s].
        width_cells: width of the column in cells.
        output_interval: time between frames [s].
        height: column height [m] (10 m in the paper; sensors at heights 0, 0.1 H, ..., 0.9 H).
    """
    return _column("seed_column", Ramp(LOAD, 1000.0), cell_size, points_per_cell, dt, t_end, width_cells,
                   output_interval, height, **overrides)


def terzaghi(cell_size=0.5, points_per_cell=2, dt="auto", t_end=3000.0, *, width_cells=1,
             output_interval=10.0, height=COLUMN_HEIGHT, **overrides) -> Scene:
    """`seed_column` with the 50 kPa applied at t = 0 and held (Terzaghi's classical problem)."""
    return _column("terzaghi", Step(LOAD), cell_size, points_per_cell, dt, t_end, width_cells,
                   output_interval, height, **overrides)


def strip_footing(cell_size=0.5, points_per_cell=2, dt="auto", t_end=3000.0, *, output_interval=10.0,
                  **overrides) -> Scene:
    """A strip load on a 20 m x 10 m layer (half model, x = 0 is the symmetry plane).

    50 kPa on 0 <= x <= 2 m ramped over 100 s, held to t_end.  Walls: left and right roller and
    impermeable, bottom fixed and impermeable; the top surface is free and drained.  Gauges: the
    mean under the footing, its centre (x = 0) and its edge (x = 2 m).
    """
    h = float(cell_size)
    W, H = 20.0, COLUMN_HEIGHT
    return _reference_scene(
        "strip_footing", Grid(cell_size=h, shape=(_cells(W, h, "width"), _cells(H, h, "height") + 1)),
        (Rectangle(0.0, 0.0, W, H),), (SurfaceLoad(0.0, 2.0, Ramp(LOAD, 100.0)),),
        (SettlementGauge(0.0, 2.0, name="footing"), SettlementGauge(0.0, name="centre"), SettlementGauge(2.0, name="edge")),
        ((0.0, 9.0), (0.0, 8.0), (0.0, 6.0), (0.0, 4.0), (2.0, 9.0), (2.0, 8.0), (2.0, 6.0), (5.0, 8.0), (5.0, 5.0)),
        points_per_cell, dt, t_end, output_interval, overrides)


def bank_load(cell_size=0.5, points_per_cell=2, dt="auto", t_end=1500.0, *, output_interval=10.0,
              **overrides) -> Scene:
    """A surcharge next to a free, drained vertical bank: lateral flow and shear.

    A 12 m x 6 m block (x = 0 a symmetry plane, roller and impermeable; bottom fixed and
    impermeable) whose right face x = 12 m is free and drained, with 2 m of empty grid beyond it.
    40 kPa on 0 <= x <= 4 m, ramped over 50 s and held.  Gauges under the load and at the bank's
    crest (x = 12 m); sensors under the load and toward the bank.
    """
    h = float(cell_size)
    W, H = 12.0, 6.0
    return _reference_scene(
        "bank_load", Grid(cell_size=h, shape=(_cells(W + 2.0, h, "width"), _cells(H, h, "height") + 1)),
        (Rectangle(0.0, 0.0, W, H),), (SurfaceLoad(0.0, 4.0, Ramp(40.0, 50.0)),),
        (SettlementGauge(0.0, 4.0, name="load"), SettlementGauge(W, name="bank crest")),
        ((0.0, 4.0), (2.0, 2.0), (4.0, 3.0), (8.0, 3.0), (11.0, 2.0)),
        points_per_cell, dt, t_end, output_interval, overrides)


def levee(cell_size=0.5, points_per_cell=2, dt="auto", t_end=1000.0, *, output_interval=10.0,
          surcharge=30.0, **overrides) -> Scene:
    """A levee: trapezoidal embankment (crest 4 m, height 4 m, slopes 1:2) on a 5 m foundation.

    Half model (x = 0 is the levee axis), 25 m wide.  A surcharge [kPa] on the half crest
    (0 <= x <= 2 m), ramped over 100 s.  Crest, slopes and ground surface are free and drained.
    """
    h = float(cell_size)
    W, Hf, Hl, crest, slope = 25.0, 5.0, 4.0, 2.0, 2.0
    toe = crest + slope * Hl
    if min(_cells(W, h, "width"), _cells(Hf, h, "foundation")) < 1:
        raise ConfigError("grid too coarse")
    return _reference_scene(
        "levee", Grid(cell_size=h, shape=(_cells(W, h, "width"), _cells(Hf + Hl, h, "height") + 2)),
        (Rectangle(0.0, 0.0, W, Hf), Polygon(((0.0, Hf), (toe, Hf), (crest, Hf + Hl), (0.0, Hf + Hl)))),
        (SurfaceLoad(0.0, crest, Ramp(surcharge, 100.0)),),
        (SettlementGauge(0.0, crest, name="crest"), SettlementGauge(toe + 1.0, name="beyond toe")),
        ((0.0, Hf + 2.0), (0.0, Hf - 1.0), (0.0, 2.0), (toe, Hf - 1.0)), points_per_cell, dt, t_end, output_interval,
        overrides)


def granular_collapse(aspect_ratio=2.0, cell_size=0.02, points_per_cell=2, dt="auto", t_end=None, *, width=0.2,
                      friction_angle=30.0, output_interval=0.05, **overrides) -> Scene:
    """The collapse of a dry granular column on a rough floor (Lube et al. 2005, J. Fluid Mech.
    and Phys. Rev. E 72; Balmforth and Kerswell 2005, J. Fluid Mech. 538): a column `width` L0 [m]
    wide and ``aspect_ratio`` a = H0 / L0 high stands against a smooth back wall (x = 0) and is
    released at t = 0 (its free face at x = L0 unsupported, geostatic K0 stress); it slumps and
    spreads along the floor to rest.

    Cohesionless Mohr-Coulomb (``friction_angle`` phi [degrees], no dilation, E = 2 MPa: stiff
    against rho g H0 ~ 7 kPa at a = 2), dry, with gravity; B-bar against the locking of isochoric
    plastic flow; the floor is the grid's fixed bottom wall (no slip).  The grid reaches 1.6 x
    the runout of Lube's fits (Delta L / L0 = 1.2 a for a < 1.8, 1.9 a^(2/3) above) beyond the
    column and 3 cells above it.  A gauge on the column top by the back wall reports how far the
    top comes down; the deposit's runout and height need the particle fields
    (``output=jmpm.OutputOptions(save_fields=True)``).  t_end (None): 4 sqrt(H0 / g) + 1 s, by
    which the deposit has come to rest.
    """
    h, L0 = float(cell_size), float(width)
    a = float(aspect_ratio)
    if not (a > 0 and L0 > 0 and h > 0):
        raise ConfigError(f"granular_collapse needs aspect_ratio, width and cell_size > 0, got {a}, {L0}, {h}")
    H0 = a * L0
    spread = 1.2 * a if a < 1.8 else 1.9 * a ** (2.0 / 3.0)
    nx = _cells(L0, h, "column width") + int(-(-1.6 * spread * L0 // h)) + 2
    ny = _cells(H0, h, "column height") + 3
    if t_end is None:
        t_end = output_interval * round((4.0 * (H0 / 9.81) ** 0.5 + 1.0) / output_interval)
    kw = dict(material=MohrCoulomb(E=2000.0, nu=0.3, rho=1.8, cohesion=0.0, friction_angle=friction_angle,
                                   dilation_angle=0.0),
              gravity=True, water=False, anti_locking="bbar")
    kw.update(overrides)
    return _reference_scene(
        "granular_collapse", Grid(cell_size=h, shape=(nx, ny)), (Rectangle(0.0, 0.0, L0, H0),), (),
        (SettlementGauge(0.0, min(L0, h), name="column top"),), (), points_per_cell, dt, t_end,
        output_interval, kw)


def deposit_extent(result, scene) -> tuple:
    """Runout and height [m] of the deposit in each frame of a run with fields: the largest x and
    y that material reaches (point positions plus half their initial spacing, h / points per cell /
    2), (frames,) each."""
    if "x" not in result.fields:
        raise ConfigError("deposit_extent needs the particle fields: run the scene with "
                          "output=jmpm.OutputOptions(save_fields=True)")
    x = np.asarray(result.fields["x"])
    half = 0.5 * scene.grid.cell_size / scene.points_per_cell
    return x[..., 0].max(axis=-1) + half, x[..., 1].max(axis=-1) + half


__all__ = ["seed_column", "terzaghi", "strip_footing", "bank_load", "levee", "granular_collapse", "deposit_extent"]
