"""A rigid body of any polygonal outline in contact with the material points (both integrators).

The body (`RigidBody`) moves at a prescribed velocity (displacement control): its outline at a time
is the initial one translated by the integral of its velocity.  Each explicit step it constrains
the grid nodes around its outline at t^n (`signed_distance`, `contact_constraint`), through
the signed distance phi_I of each node (positive outside) and its outward unit normal n_I (the
direction from the closest surface point to the node; on the surface the edge's normal, at a vertex
the bisector):

* pairs across the surface: a node L outside whose neighbour U one cell along the grid axis nearest
  n_L (towards the body) is inside or on the outline; the grid line L -> U crosses the outline at the
  fraction xi from L, and the increment interpolated there moves with the body's increment du_b,
  n_L . ((1 - xi) du_L + xi du_U) = n_L . du_b (smooth; rough: both components), pushed by one
  multiplier spread as the interpolation, (1 - xi) lambda n_L on L and xi lambda n_L on U: the rigid
  footing's base pairs (`jmpm.boundary.footing`) for a face of any direction, so that a uniform
  stress under a flat face is an equilibrium wherever the face lies in its cell;
* every other node with soil mass inside or on the outline (soil that entered the body) on its
  own, n_I . du_I = n_I . du_b (rough: du_I = du_b);

each node in one constraint at most (a node claimed by two pairs keeps one, `contact_constraint`),
so the constraints are independent.  The increments are the Newmark ones, du_I = dt v_I + dt^2
((1/2 - beta) a^n + beta a_I): each constraint is one on the accelerations (`Contact`).  Contact is
one-sided: a constraint whose multiplier would pull the soil onto the body (n . lambda < 0) is
released in that step, which solves the step's one-sided contact exactly where there is no pore
water (the constraints being independent).  With pore water the pressure solve
(`jmpm.solvers.pressure.PressureSystem.constraints`, through `Contact.change`) needs a constraint
linear within the step: its active set is fixed before the solve (`contact_active`), from the step
before (a constraint that pushed stays) and the trial motion (one the body would overtake is taken
up), so that a pull lasts one step.

The body's reaction is the soil's force on it, the negative sum of the multipliers' forces [kN/m,
x and y, y up: a body pushed down reads a positive vertical reaction; kN/rad in an axisymmetric
scene]; frames report its mean over their interval (``Result.boundary[name]["force"]``, (n_frames,
2)) and the body's displacement at the frame (``"displacement"``, (n_frames, 2) [m]).  An outline
that ends at a symmetry plane or the axis should reach past it (an edge on the axis would be a
surface of the body), and a body must be thicker than a cell where it bears (a pair needs its
inner node inside the outline).

The implicit step (`implicit_contact`, `RigidBody.implicit_terms`) takes the same constraints from
the outline at t^n, with the multiplier eliminated as a rigid footing's: each pair drives the node of
the larger interpolation weight among those with a force balance (its rows: the gap along the normal
times the rows' stiffness and, smooth, its balance along the tangent; rough, the gap in both
components), and the other node's balance takes its share of the multiplier.  The active set is
fixed within the step (Newton needs a smooth residual): nodes inside the body, pairs that pushed in
the step before and pairs the body moves towards; a pull is released at the next step.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jmpm.boundary.base import Boundary, ImplicitTerms
from jmpm.boundary.footing import padded_tables, table_integral, table_kinks
from jmpm.kernels.pytree import pytree, static
from jmpm.problem.checks import ConfigError
from jmpm.problem.scene import Polygon, Ramp, Step, Table

_TIME_FUNCTIONS = (Step, Ramp, Table)


def _counter_clockwise(outline: Polygon):
    """(vertices (n_v, 2) counter-clockwise [m], outward unit normal of each edge k (vertex k to k + 1)):
    counter-clockwise, the outward normal of edge d is (d_y, -d_x) / |d|."""
    v = np.asarray(outline.vertices, float)
    if outline.area < 0:
        v = v[::-1]
    d = np.roll(v, -1, axis=0) - v
    return v, np.stack([d[:, 1], -d[:, 0]], axis=1) / np.linalg.norm(d, axis=1)[:, None]


def _velocity_component(name, value):
    """One velocity component as a time function [m/s] (a number: constant from t = 0)."""
    if isinstance(value, _TIME_FUNCTIONS):
        return value
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number [m/s] or a jmpm.Step/Ramp/Table, got {value!r}") from None
    if not np.isfinite(v):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    return Step(v)


@pytree
class RigidBody(Boundary):
    """A rigid body of polygonal outline pushed into the soil at a prescribed velocity, in contact
    with the material points, smooth or rough (module docstring; explicit or implicit integrator).
    Pass it in ``Scene(boundary=(...))`` (a scene file's ``[[rigid_bodies]]``).

    Args:
        outline: the body's outline at t = 0 (a `jmpm.Polygon`, its material unused; any simple
            polygon, either orientation) [m].
        velocity: (vx, vy) [m/s, y up], each a number (constant from t = 0) or a `jmpm.Step`, `Ramp`
            or `Table` time function: e.g. ``(0.0, -0.01)`` a push down at 10 mm/s, ``(0.0,
            jmpm.Table((0, 10, 10), (-0.01, -0.01, 0)))`` one held after 10 s.
        rough: stick (the whole velocity of the body's) instead of a smooth contact (its normal
            component only).
        drained: whether water passes through the body: False (the default, a body of steel or
            concrete): the faces of soil cells to the empty cells it fills are impermeable
            (`sealed_cells`, the cells whose centre it covers); True: they are the drained free
            surface, as anywhere else soil meets an empty cell.
        sensors: pore-pressure sensors carried by the body (a piezocone's filter), points (x, y) [m]
            on its outline at t = 0 (within a cell of it).  Each reads, at every frame, the soil's
            excess pore pressure half a cell out from the outline along the outward normal of its
            nearest edge, where the soil touching the body is: ``Result.boundary[name]
            ["pore_pressure"]`` (n_frames, n_sensors) [kPa, compression positive].
        name: the key of its state and outputs (``Result.boundary[name]``).

    Arrays that `discretise` fills (the compiled form): vertices (n_v, 2) the outline at t = 0,
    counter-clockwise [m]; edge_normal (n_v, 2) the outward unit normal of edge k (vertex k to
    k + 1); vertex_normal (n_v, 2) the bisector at vertex k; times (2, n_tab) [s] and values
    (2, n_tab) [m/s] the velocity tables of x and y; sensor_x (n_sensors, 2) the points its sensors
    read at t = 0 [m] (None without sensors).
    """

    node_reach = 1  # the other node of a pair reads the driven node's forces
    cell_reach = 2  # ... and its pressure forces, from the cells around the driven node
    reads_free_components = True  # the driven node of a pair is one with a force balance

    outline: Polygon = static(default=None)
    velocity: tuple = static(default=(0.0, 0.0))
    rough: bool = static(default=False)
    drained: bool = static(default=False)
    sensors: tuple = static(default=())
    name: str = static(default="rigid_body")
    vertices: object = None
    edge_normal: object = None
    vertex_normal: object = None
    times: object = None
    values: object = None
    sensor_x: object = None

    def __post_init__(self):
        if not isinstance(self.outline, Polygon):
            raise ConfigError(f"RigidBody.outline must be a jmpm.Polygon, got {type(self.outline).__name__}")
        vel = self.velocity
        if not isinstance(vel, (tuple, list)) or len(vel) != 2:
            raise ConfigError(f"RigidBody.velocity must be (vx, vy) in m/s, got {vel!r}")
        object.__setattr__(self, "velocity", tuple(_velocity_component(f"RigidBody.velocity[{i}]", v)
                                                   for i, v in enumerate(vel)))
        if not isinstance(self.rough, bool):
            raise ConfigError(f"RigidBody.rough must be True or False, got {self.rough!r}")
        if not isinstance(self.drained, bool):
            raise ConfigError(f"RigidBody.drained must be True or False, got {self.drained!r}")
        points = []
        for i, pt in enumerate(self.sensors if isinstance(self.sensors, (tuple, list)) else [self.sensors]):
            try:
                xy = tuple(float(c) for c in pt)
            except (TypeError, ValueError):
                xy = ()
            if len(xy) != 2 or not all(np.isfinite(xy)):
                raise ConfigError(f"RigidBody.sensors[{i}] must be an (x, y) point in m, got {pt!r}")
            points.append(xy)
        object.__setattr__(self, "sensors", tuple(points))

    # -- on the host --------------------------------------------------------------------------

    def discretise(self, scene, spec) -> RigidBody:
        v, edge = _counter_clockwise(self.outline)
        bis = edge + np.roll(edge, 1, axis=0)  # vertex k joins edges k - 1 and k
        norm = np.linalg.norm(bis, axis=1)[:, None]
        bis = np.where(norm > 1e-12, bis / np.where(norm > 1e-12, norm, 1.0), edge)
        times, values = padded_tables([c.table() for c in self.velocity])
        return RigidBody(outline=self.outline, velocity=self.velocity, rough=self.rough, drained=self.drained,
                         sensors=self.sensors, name=self.name, vertices=v, edge_normal=edge, vertex_normal=bis,
                         times=times, values=values, sensor_x=self._sensor_points(v, edge, spec.h))

    def _sensor_points(self, v, edge, h):
        """(n_sensors, 2) [m]: each sensor moved from its nearest point of the outline (counter-clockwise
        vertices `v`, edge normals `edge`) half a cell `h` out along that edge's normal; None without
        sensors.  ConfigError for a sensor more than a cell from the outline."""
        if not self.sensors:
            return None
        d = np.roll(v, -1, axis=0) - v
        out = []
        for i, pt in enumerate(np.asarray(self.sensors, float)):
            t = np.clip(np.sum((pt - v) * d, axis=1) / np.sum(d * d, axis=1), 0.0, 1.0)
            dist = np.linalg.norm(pt - (v + t[:, None] * d), axis=1)
            k = int(np.argmin(dist))
            if dist[k] > h:
                raise ConfigError(f"RigidBody {self.name!r}: sensors[{i}] at {tuple(pt)} m is {dist[k]:.3g} m from its "
                                  f"outline: place it on the outline (within a cell, {h:g} m)")
            out.append(v[k] + t[k] * d[k] + 0.5 * h * edge[k])
        return np.asarray(out)

    def validate(self, scene) -> None:
        if not self.sensors:
            return
        g = scene.grid
        x_max, y_max = g.origin[0] + g.shape[0] * g.cell_size, g.origin[1] + g.shape[1] * g.cell_size
        for i, x in enumerate(self._sensor_points(*_counter_clockwise(self.outline), g.cell_size)):
            if not (g.origin[0] <= x[0] <= x_max and g.origin[1] <= x[1] <= y_max):
                raise ConfigError(f"RigidBody {self.name!r}: sensors[{i}] reads the soil at {tuple(np.round(x, 6))} m, "
                                  "outside the grid: place it on an edge that faces the soil")

    def at_rest(self) -> RigidBody:
        # held where it is at t = 0 while the ground settles around it (a cone wished in place)
        return RigidBody(outline=self.outline, velocity=(Step(0.0), Step(0.0)), rough=self.rough, drained=self.drained,
                         sensors=self.sensors, name=self.name)

    def kinks(self, scene) -> tuple[float, ...]:
        # graded implicit steps restart where its velocity bends (the start of a hold)
        return tuple(sorted({t for c in self.velocity for t in table_kinks(c.table())}))

    # -- state and frames ---------------------------------------------------------------------

    def init(self, model, dtype):
        z = jnp.zeros((2,), dtype)
        return dict(u=z, impulse=z, reaction=z, push=jnp.zeros((model.spec.n_nodes,), dtype))

    def frame_start(self, s):
        return dict(s, impulse=jnp.zeros_like(s["impulse"]))

    def report(self, model, s) -> dict:
        return dict(force=s["impulse"] / model.output_interval, displacement=s["u"])

    def sensor_points(self, model, s, t):
        if self.sensor_x is None:
            return None
        return self.sensor_x + self.displacement(t)[None, :]

    def report_attrs(self, axisymmetric: bool) -> dict:
        force = "kN/rad" if axisymmetric else "kN/m"
        return dict(force=(force, "mean reaction of the soil on the rigid body over the output interval before the "
                                  "frame, [x, y] with y up (a body pushed down reads a positive y)"),
                    displacement=("m", "displacement of the rigid body at the frame, [x, y] with y up"),
                    pore_pressure=("kPa", "excess pore pressure at the body's sensors (half a cell out from its "
                                          "outline), compression positive, columns in the order of its sensors"))

    def displacement(self, t):
        """The body's displacement at time t [s] (2,) [m]: the exact integral of its velocity tables."""
        return table_integral(self.times, self.values, t)

    # -- both steps -----------------------------------------------------------------------------

    def sealed_cells(self, model, s, t):
        if self.drained:
            return None
        spec = model.spec
        i = jnp.arange(spec.n_cells)
        centres = jnp.stack([spec.x0 + (i % spec.nx + 0.5) * spec.h, spec.y0 + (i // spec.nx + 0.5) * spec.h], axis=1)
        return _inside(centres.astype(self.vertices.dtype), self.vertices + self.displacement(t)[None, :])

    # -- the explicit step --------------------------------------------------------------------

    def constraint(self, model, s, motion):
        spec, dt, beta = model.spec, motion.dt, motion.beta
        t_n = motion.step.astype(self.times.dtype) * dt
        u_n = self.displacement(t_n)
        du_b = self.displacement(t_n + dt) - u_n
        vertices = self.vertices + u_n[None, :]  # where it is at the step's start (as a footing's base)
        phi, normal = signed_distance(spec, vertices, self.edge_normal, self.vertex_normal)
        # the acceleration at which the Newmark increment is the body's: du_b = dt v + dt^2 ((1/2 - beta) a^n + beta a)
        free = dt * motion.v_I + dt**2 * (0.5 - beta) * motion.a_n
        target = (du_b[None, :] - free) / (beta * dt**2)
        con = contact_constraint(spec, vertices, phi, normal, motion.m_I > 0, target, self.rough)
        if model.water and not model.drained_phase:  # the pressure solve needs a linear constraint
            con = contact_active(con, s["push"], free, du_b)
        return con, dict(du_b=du_b, dt=dt)

    def explicit_update(self, model, s, record, multipliers, du_I):
        reaction = -jnp.sum(multipliers["force"], axis=0)  # the soil's force on the body
        dt = record["dt"]
        return dict(u=s["u"] + record["du_b"], impulse=s["impulse"] + dt * reaction, reaction=reaction,
                    push=multipliers["push"])

    # -- the implicit step --------------------------------------------------------------------

    def implicit_setup(self, model, s, t_next, dt, free_I=None):
        t_n = t_next - dt
        u_n = self.displacement(t_n)
        du_b = self.displacement(t_next) - u_n
        vertices = self.vertices + u_n[None, :]  # where it is at the step's start (as the explicit step)
        spec = model.spec
        phi, normal = signed_distance(spec, vertices, self.edge_normal, self.vertex_normal)
        con = contact_constraint(spec, vertices, phi, normal, jnp.any(free_I > 0, axis=1), jnp.zeros_like(normal),
                                 self.rough)
        return implicit_contact(con, free_I, s["push"], du_b)

    def implicit_terms(self, model, setup, du, x, force, k_row) -> ImplicitTerms:
        c = setup
        D, O, on = c["driven"], c["other"], c["on"][:, None]
        gap = c["w_D"][:, None] * du[D] + c["w_O"][:, None] * du[O] - c["du_b"][None, :]
        f_D = force[D]
        F = c["free_D"]  # the driven node's components with a force balance
        n = c["normal"]
        if self.rough:  # both (free) components: lambda = -f_D / w_D there
            lam = -on * F * f_D / c["w_D"][:, None]
            rows = k_row * F * gap
        else:  # along the normal: n_f . (f_D + w_D lambda n) = 0, n_f = F n
            n_f = F * n
            nn = jnp.sum(n_f * n, axis=1)
            ok = jnp.abs(nn) > 1e-12
            lam = -on * (jnp.where(ok, jnp.sum(n_f * f_D, axis=1) / jnp.where(ok, nn, 1.0) / c["w_D"], 0.0))[:, None] * n
            size = jnp.linalg.norm(n_f, axis=1, keepdims=True)
            n_hat = n_f / jnp.where(size > 0, size, 1.0)
            # the gap on the normal, the tangential balance (the part the smooth contact does not push) beside it
            tangential = F * f_D - n_hat * jnp.sum(n_hat * f_D, axis=1, keepdims=True)
            rows = k_row * jnp.sum(n * gap, axis=1, keepdims=True) * n_hat - tangential
        # rows on the driven nodes' components, the other node's share w_O lambda of the multiplier
        row_I = jnp.zeros_like(force).at[D].add(on * rows)
        share = jnp.zeros_like(force).at[O].add(-c["w_O"][:, None] * lam)
        aux = dict(reaction=-jnp.sum(lam, axis=0), push=jnp.sum(lam * n, axis=1))
        return ImplicitTerms(rows=row_I, row_scale=k_row * jnp.max(jnp.abs(c["du_b"])), balance=share, aux=aux)

    def implicit_update(self, model, s, setup, aux, x, du_I, dt):
        # the impulse by the trapezoid over the step (a step may be long against the force's change)
        return dict(u=s["u"] + setup["du_b"], impulse=s["impulse"] + 0.5 * dt * (s["reaction"] + aux["reaction"]),
                    reaction=aux["reaction"], push=aux["push"])


@pytree
class Contact:
    """The explicit step's contact constraint on the nodal accelerations (`RigidBody.constraint`,
    `contact_constraint`): each node is in at most one of

    * a pair (``pair`` (n_nodes,) 1 on its outer node L, ``partner`` (n_nodes,) int32 its inner node
      U, ``xi`` (n_nodes,) the surface's fraction from L to U): one multiplier lambda that makes the
      increment interpolated at the surface point, (1 - xi) du_L + xi du_U, move with the body, its
      force spread as (1 - xi) lambda on L and xi lambda on U;
    * a node constraint (``node`` (n_nodes,) 1): the node's own increment moves with the body;

    along ``normal`` (n_nodes, 2) (smooth) or in both components (``rough``, static).  ``target``
    (n_nodes, 2) the accelerations [m/s2] at which a node's increment is the body's."""

    pair: object
    partner: object
    xi: object
    node: object
    normal: object
    target: object
    rough: bool = static(default=False)
    release: bool = static(default=True)

    def _force(self, minv_I, a_I, target, release):
        """The multipliers' nodal force (n_nodes, 2) [kN/m] that brings a_I to the target; with
        `release`, 0 on the constraints whose force would pull (n . lambda < 0)."""
        n, U = self.normal, self.partner
        # the constraint's value and the weighted inverse mass, per constraint (at its L or its node)
        w_L, w_U = _weights(self)
        gap = w_L * (target - a_I) + w_U * (target[U] - a_I[U])  # (n_nodes, 2)
        s = w_L**2 * minv_I + w_U**2 * minv_I[U]
        on = (self.pair + self.node)[:, None]
        if self.rough:  # per free component
            lam = on * jnp.where(s > 0, gap / jnp.where(s > 0, s, 1.0), 0.0)
        else:  # along the normal: lambda = n . gap / (n . S n)
            s_n = jnp.sum(n * n * s, axis=1)
            lam = on * jnp.where(s_n > 0, jnp.sum(n * gap, axis=1) / jnp.where(s_n > 0, s_n, 1.0), 0.0)[:, None] * n
        if release:
            lam = jnp.where((jnp.sum(lam * n, axis=1) > 0)[:, None], lam, 0.0)
        # spread: w_L lambda on L (or the node), w_U lambda on U
        return w_L * lam + jnp.zeros_like(lam).at[U].add(w_U * lam), jnp.sum(lam * n, axis=1)

    def accelerations(self, spec, minv_I, a_I):
        """The accelerations (n_nodes, 2) meeting the contact and the multipliers {force: (n_nodes, 2)
        the contact's force on the soil [kN/m], push: (n_nodes,) n . lambda of each constraint, at its L
        or its node}: with ``release`` (a scene without a pressure solve) a constraint whose force would
        pull is released (with one, the active set is the step's `contact_active`)."""
        f, push = self._force(minv_I, a_I, self.target, release=self.release)
        return a_I + minv_I * f, dict(force=f, push=push)

    def change(self, spec, minv_I, f_I):
        """(P - I) M^-1 f (n_nodes, 2), P the projection on the homogeneous constraint (every candidate
        held to zero relative motion: the pressure solve's linear form)."""
        return minv_I * self._force(minv_I, minv_I * f_I, jnp.zeros_like(f_I), release=False)[0]


def _weights(con):
    """Each constraint's interpolation weights (n_nodes, 1) on its L (or its node) and on its U: (1 - xi,
    xi) for a pair, (1, 0) for a node constraint."""
    xi = con.xi[:, None]
    return jnp.where(con.pair[:, None] > 0, 1.0 - xi, 1.0), jnp.where(con.pair[:, None] > 0, xi, 0.0)


def implicit_contact(con, free_I, push, du_b):
    """The implicit step's form of the contact `con` (`contact_constraint`), constant within the step:
    per constraint (indexed by its L or its node, (n_nodes,) arrays) the driven node D whose rows it
    replaces and the other one O, with their weights w_D, w_O in the interpolated increment
    w_D du_D + w_O du_O (a node constraint: D the node, w_O = 0).  D is the pair's node of the larger
    weight among those with a force balance (`free_I` (n_nodes, 2), `Boundary.reads_free_components`),
    so that the multiplier, lambda = -(its balance) / w_D, is not amplified.  The active set (the
    contact is one-sided; an implicit step keeps it fixed): a node inside the body always; a pair
    where it pushed in the step before (push (n_nodes,) > 0) or where the body's increment du_b (2,)
    [m] moves towards its outer node (n . du_b > 0); released otherwise (a pull lasts one step), and
    where a smooth constraint's normal lies along the driven node's held components.
    Returns a dict: on, driven, other (int32), w_D, w_O, free_D (n_nodes, 2), normal, mask (n_nodes,
    2) (the driven components), du_b."""
    idx = jnp.arange(con.pair.shape[0], dtype=jnp.int32)
    pair = con.pair > 0
    U = con.partner
    has = jnp.any(free_I > 0, axis=1)
    take_U = pair & has[U] & (~has | (con.xi > 0.5))
    driven = jnp.where(take_U, U, idx)
    other = jnp.where(take_U, idx, U)
    w_L, w_U = _weights(con)
    w_D = jnp.where(take_U, w_U[:, 0], w_L[:, 0])
    w_O = jnp.where(pair, 1.0 - w_D, 0.0)
    toward = jnp.sum(con.normal * du_b[None, :], axis=1) > 0
    free_D = free_I[driven]
    on = ((pair & ((push > 0) | toward)) | (con.node > 0)) & has[driven]
    if not con.rough:  # a smooth constraint along a held direction (a normal across the axis) holds nothing more
        on = on & (jnp.sum(free_D * con.normal**2, axis=1) > 1e-12)
    on = on.astype(free_I.dtype)
    mask = jnp.zeros_like(free_I).at[driven].max(on[:, None] * free_D)
    return dict(on=on, driven=driven, other=other, w_D=w_D, w_O=w_O, free_D=free_D, normal=con.normal, mask=mask,
                du_b=du_b)


def contact_active(con, push, free, du_b):
    """`con` with its active set for a step with a pressure solve (the constraint linear within the
    step, `Contact.release` off): a constraint stays held where it pushed in the step before (push
    (n_nodes,) > 0, n . lambda at its L or node) and is taken up where the body would overtake the
    soil's free motion, n . ((1 - xi) d_L + xi d_U) < n . du_b, d_I = free (n_nodes, 2) the Newmark
    increment without this step's acceleration [m], du_b (2,) the body's [m]; else released (a pull
    lasts one step)."""
    n, U = con.normal, con.partner
    w_L, w_U = _weights(con)
    trial = jnp.sum(n * (w_L * free + w_U * free[U] - du_b[None, :]), axis=1)
    active = (push > 0) | (trial < 0)
    return Contact(pair=con.pair * active, partner=con.partner, xi=con.xi, node=con.node * active, normal=con.normal,
                   target=con.target, rough=con.rough, release=False)


def signed_distance(spec, vertices, edge_normal, vertex_normal):
    """The grid nodes' signed distance to the outline `vertices` (n_v, 2) [m] (counter-clockwise;
    edge_normal, vertex_normal (n_v, 2) as `RigidBody`'s), positive outside, and each node's outward
    unit normal (n_nodes, 2): the direction from the closest surface point to the node (outside) or
    from the node to it (inside), the edge's normal on the surface (within 1e-9 h), the vertex's
    bisector at a vertex.  Returns (phi (n_nodes,) [m], normal)."""
    dtype = vertices.dtype
    ix = jnp.arange(spec.n_nodes) % (spec.nx + 1)
    iy = jnp.arange(spec.n_nodes) // (spec.nx + 1)
    x = jnp.stack([spec.x0 + ix * spec.h, spec.y0 + iy * spec.h], axis=1).astype(dtype)
    a = vertices[None, :, :]
    d = jnp.roll(vertices, -1, axis=0)[None, :, :] - a
    t = jnp.clip(jnp.sum((x[:, None, :] - a) * d, axis=2) / jnp.sum(d * d, axis=2), 0.0, 1.0)
    gap = x[:, None, :] - (a + t[:, :, None] * d)  # (n_nodes, n_v, 2): node minus closest point of each edge
    dist2 = jnp.sum(gap * gap, axis=2)
    k = jnp.argmin(dist2, axis=1)
    g = jnp.take_along_axis(gap, k[:, None, None], axis=1)[:, 0]
    dist = jnp.sqrt(jnp.take_along_axis(dist2, k[:, None], axis=1)[:, 0])
    tk = jnp.take_along_axis(t, k[:, None], axis=1)[:, 0]
    inside = _inside(x, vertices)
    tiny = 1e-9 * spec.h
    on_surface = edge_normal[k]
    n_v = vertices.shape[0]
    on_surface = jnp.where((tk <= 0.0)[:, None], vertex_normal[k], on_surface)
    on_surface = jnp.where((tk >= 1.0)[:, None], vertex_normal[(k + 1) % n_v], on_surface)
    direction = jnp.where(inside[:, None], -g, g) / jnp.where(dist > tiny, dist, 1.0)[:, None]
    normal = jnp.where((dist > tiny)[:, None], direction, on_surface)
    return jnp.where(inside, -dist, dist), normal


def _crossing(p, q, vertices):
    """Where each segment p -> q (n, 2) [m] first crosses the outline `vertices` (n_v, 2): the fraction
    t in [0, 1] along it (n,) (1 where it does not cross: q on the surface within rounding)."""
    e = (q - p)[:, None, :]
    a = vertices[None, :, :]
    d = jnp.roll(vertices, -1, axis=0)[None, :, :] - a
    r = a - p[:, None, :]

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    den = cross(e, d)
    ok = jnp.abs(den) > 1e-12 * jnp.sum(e * e, axis=2)
    safe = jnp.where(ok, den, 1.0)
    t, u = cross(r, d) / safe, cross(r, e) / safe
    hit = ok & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    return jnp.min(jnp.where(hit, t, 1.0), axis=1)


def contact_constraint(spec, vertices, phi, normal, has_mass, target, rough):
    """The contact's constraints (`Contact`) from the nodes' signed distances phi (n_nodes,) [m] and
    normals (`signed_distance`), has_mass (n_nodes,) bool, target (n_nodes, 2) [m/s2].

    Pairs: a node L outside (0 < phi_L) whose neighbour U along the grid axis nearest its normal,
    towards the body, is inside or on the surface (phi_U <= 0) pairs with it, the surface at the
    fraction xi from L to U where the grid line L -> U crosses the outline `vertices`; a node U
    claimed by several such L keeps one pair: a vertical one before a horizontal one (a body pushed
    down bears on its faces that look down; beside a footing's edge the soil's horizontal pair with
    the side would otherwise take the edge column's node), then the nearest L (the smallest phi_L).
    Nodes: every other node with mass inside or on the surface."""
    nxp, h = spec.nx + 1, spec.h
    idx = jnp.arange(spec.n_nodes)
    ix, iy = idx % nxp, idx // nxp
    horizontal = jnp.abs(normal[:, 0]) > jnp.abs(normal[:, 1]) + 1e-12
    ux = ix - jnp.where(horizontal, jnp.sign(normal[:, 0]), 0).astype(ix.dtype)
    uy = iy - jnp.where(horizontal, 0, jnp.sign(normal[:, 1])).astype(iy.dtype)
    valid = (ux >= 0) & (ux <= spec.nx) & (uy >= 0) & (uy <= spec.ny)
    U = (jnp.clip(uy, 0, spec.ny) * nxp + jnp.clip(ux, 0, spec.nx)).astype(jnp.int32)
    tiny = 1e-9 * h
    phi_U = phi[U]
    cand = valid & (phi > tiny) & (phi_U <= tiny) & (has_mass | has_mass[U]) & (U != idx)
    # one pair per U: a vertical pair first (the push's direction), then the nearest L, then the lower index
    key = phi + 2 * h * horizontal + 1e-9 * h * idx / spec.n_nodes
    key = jnp.where(cand, key, jnp.inf)
    best = jnp.full((spec.n_nodes,), jnp.inf, phi.dtype).at[U].min(key)
    pair = cand & (key == best[U])
    is_U = jnp.zeros((spec.n_nodes,), bool).at[U].max(pair)
    node = has_mass & (phi <= tiny) & ~is_U
    dtype = target.dtype
    x = jnp.stack([spec.x0 + ix * h, spec.y0 + iy * h], axis=1).astype(dtype)
    xi = jnp.where(pair, _crossing(x, x[U], vertices), 0.0)
    return Contact(pair=pair.astype(dtype), partner=jnp.where(pair, U, idx).astype(jnp.int32), xi=xi,
                   node=node.astype(dtype), normal=normal, target=target, rough=rough)


def _inside(x, vertices):
    """Even-odd rule: which points x (n, 2) lie strictly inside the polygon `vertices` (n_v, 2)."""
    xa, ya = vertices[None, :, 0], vertices[None, :, 1]
    b = jnp.roll(vertices, -1, axis=0)
    xb, yb = b[None, :, 0], b[None, :, 1]
    px, py = x[:, 0:1], x[:, 1:2]
    crosses = (ya > py) != (yb > py)
    dy = jnp.where(crosses, yb - ya, 1.0)
    x_at = xa + (py - ya) * (xb - xa) / dy
    return (jnp.sum(crosses & (px < x_at), axis=1) % 2) == 1


__all__ = ["Contact", "RigidBody", "contact_active", "contact_constraint", "implicit_contact", "signed_distance"]
