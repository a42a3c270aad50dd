"""The seam every boundary contribution plugs into: one object, its own state, the hooks a step asks.

A contribution (a subclass of `Boundary`) is a pytree: static configuration (hashable, part of the
compiled program) and arrays (leaves).  The scene holds the host form (`Scene.boundary`, plus the
rigid footings of `Scene.footings`, `jmpm.boundary.footing.Footings`); `discretise` turns it into
the form the compiled step reads (`Model.boundary`), its state lives in ``State.boundary[name]``
(`init`), and the explicit and implicit steps loop over the model's contributions, asking each
the questions below.  Every hook has a default that contributes nothing, so a contribution
answers only those it needs; hooks run at trace time (plain Python), so a scene without a given
contribution compiles to the program it had without it.

Units: forces [kN/m] (per metre out of plane; in an axisymmetric scene per radian, [kN/rad]),
displacements [m], times [s]; node arrays are
(n_nodes, 2) in node-major order (`jmpm.kernels.grid.GridSpec`), y up.

Explicit step (`jmpm.integrators.explicit.explicit_step`), in its order:

* `hold`: node components held still this step (inverse mass, velocity and last acceleration 0);
* `force`: external nodal forces at t^{n+1}, added after gravity, before local damping;
* `constraint`: a linear constraint on the nodal accelerations (an object with ``accelerations``
  and ``change``, see `constraint`), which the pressure solve keeps (`PressureSystem.constraints`)
  and which the accelerations after the solve are projected on; its target may hold free
  parameters that the step solves for with the pressure (a force-controlled footing's rate);
* `explicit_update`: the contribution's state after the step (from the constraint's multipliers
  and the step's displacement increment).

Implicit step (`jmpm.integrators.implicit`):

* `implicit_setup`: what is constant within the step; its ``"mask"`` entry, if any, names the node
  components whose residual rows the contribution replaces by constraint rows;
* `implicit_force`: external nodal forces as a function of the step's increment du (a spring);
* `implicit_terms`: the constraint rows, the change of the force balance (a multiplier eliminated),
  the rows of its own unknowns (`n_unknowns` of them, after du and p in the Newton unknowns);
* `implicit_update`: its state after the converged step.

Both steps, and the frames' sensors: `sealed_cells`, the empty cells an impermeable body fills at
the step's start, whose faces to the soil carry no flow (the pressure field's free surface is
elsewhere: `jmpm.solvers.pressure.transmissibilities`).

Frames (`jmpm.run.simulate`): `frame_start` at the start of each output interval, `report` at
its end (arrays that become ``Result.boundary[name][key]``, one row per frame); `sensor_points`,
points it carries where each frame reads the pore pressure (``Result.boundary[name]["pore_pressure"]``).
"""

from __future__ import annotations

from jmpm.kernels.pytree import pytree, static
from jmpm.problem.checks import ConfigError


@pytree
class Motion:
    """What the explicit step knows of the grid's motion when it asks for constraints (`Boundary.constraint`).

    Attributes:
        step: int32 steps taken (t^n = step dt).  dt [s]; beta: the Newmark constant.
        m_I: (n_nodes,) lumped nodal mass [Mg/m].  v_I: (n_nodes, 2) nodal velocity v^n [m/s].
        a_n: (n_nodes, 2) last nodal acceleration a^n [m/s2] (0 on held components).
    """

    step: object
    m_I: object
    v_I: object
    a_n: object
    dt: float = static()
    beta: float = static()


@pytree
class ImplicitTerms:
    """A contribution's part of the implicit residual (`Boundary.implicit_terms`).

    Attributes:
        rows: (n_nodes, 2) the residual rows of the components of its setup's ``"mask"`` [kN/m]
            (a constraint gap times the rows' stiffness), or None.
        row_scale: the magnitude of those rows' terms (the convergence test's scale), or None.
        balance: (n_nodes, 2) what the force balance of the other rows loses to it [kN/m] (a
            multiplier's share on neighbouring nodes), or None.
        extra: (n_unknowns,) the rows of its own unknowns [kN/m], or None.
        extra_scale: their magnitude, or None.
        aux: anything it wants back in `implicit_update` (e.g. its reaction).
    """

    rows: object = None
    row_scale: object = None
    balance: object = None
    extra: object = None
    extra_scale: object = None
    aux: object = None


class Boundary:
    """Base class of a boundary contribution (module docstring): subclass it as a pytree (e.g.
    ``@jmpm.kernels.pytree.pytree`` or `jax.tree_util.register_dataclass` on a frozen dataclass) and
    override the hooks it needs.

    Attributes:
        name: the key of its state in ``State.boundary`` and of its outputs in ``Result.boundary``
            (unique in a scene; "footings" is the scene's rigid footings').
        node_reach: how many more nodes apart a row of the implicit Jacobian reaches through it.
        cell_reach: how many cells apart a node's row reaches (1: the four cells around it).
        reads_free_components: the implicit step passes `implicit_setup` the node components that
            have a force balance in the step, ``free_I`` (n_nodes, 2) (1: free and over enough
            material, `jmpm.integrators.implicit.thin_nodes`; 0: held by a wall or thin).
    """

    name: str = ""
    node_reach: int = 0
    cell_reach: int = 1
    reads_free_components: bool = False

    # -- on the host --------------------------------------------------------------------------

    def validate(self, scene) -> None:
        """Refuse a scene it cannot act in (raise `jmpm.ConfigError`); called by `Scene`."""

    def discretise(self, scene, spec) -> Boundary:
        """The form the compiled step reads, for `scene` on the grid `spec`: array fields as numpy
        arrays (`jmpm.discretize` casts floats to the run's dtype, integers to int32)."""
        return self

    def at_rest(self) -> Boundary:
        """Its host form in the settling phase under gravity (`jmpm.run.geostatic`): itself by
        default; a body that moves is held still there."""
        return self

    def kinks(self, scene) -> tuple[float, ...]:
        """Times [s] where its history bends: graded implicit steps restart there."""
        return ()

    def n_unknowns(self) -> int:
        """How many unknowns of its own the implicit Newton system carries (static)."""
        return 0

    # -- state and frames ---------------------------------------------------------------------

    def init(self, model, dtype):
        """Its state at t = 0 (a pytree of arrays of `dtype`)."""
        return {}

    def frame_start(self, s):
        """Its state at the start of an output interval (e.g. a time integral reset)."""
        return s

    def report(self, model, s) -> dict:
        """{key: array} it reports at each frame (`Result.boundary[name]`)."""
        return {}

    def sensor_points(self, model, s, t):
        """(n, 2) points [m] where the frame at time `t` [s] reads the excess pore pressure for it
        (``Result.boundary[name]["pore_pressure"]``, (n_frames, n) [kPa], as the scene's sensors
        read it: `jmpm.solvers.pressure.sample_cell_field`), or None."""
        return None

    def report_attrs(self, axisymmetric: bool) -> dict:
        """{key: (units, description)} of the reports, for the run file's dataset attributes
        (`jmpm.io.hdf5.dataset_attrs`; a key not given reads "unknown"); `axisymmetric`: the scene's
        geometry (forces per radian there)."""
        return {}

    # -- both steps -----------------------------------------------------------------------------

    def surface_pressure(self, model, t):
        """A pressure [kPa] it puts on the soil's whole surface at time `t` [s] (a triaxial cell's), or
        None: both steps take the forces of the stress its value adds to the points' normal stresses,
        and the points start at the effective stress of its value at t = 0
        (`jmpm.boundary.cell_pressure`)."""
        return None

    def sealed_cells(self, model, s, t):
        """(n_cells,) bool: the cells it fills at time `t` [s] as an impermeable body, or None.  A face
        from a soil cell to an empty cell it fills carries no flow (a face to an empty cell is
        otherwise the drained free surface)."""
        return None

    # -- the explicit step --------------------------------------------------------------------

    def hold(self, model, s):
        """(n_nodes, 2) bool: the node components it holds still this step, or None."""
        return None

    def force(self, model, s, t, du):
        """(n_nodes, 2) external nodal force at t^{n+1} = `t` [kN/m] given the Newmark predictor's
        displacement increment du (n_nodes, 2) [m], or None."""
        return None

    def constraint(self, model, s, motion: Motion):
        """(constraint, record): a constraint on this step's nodal accelerations, or None, and what
        `explicit_update` needs of it.  A constraint is a pytree with the methods
        ``accelerations(spec, minv_I, a_I) -> (a_I, multipliers)``: the accelerations a + M^-1 N^T lam
        that meet it, and ``change(spec, minv_I, f_I) -> (n_nodes, 2)``: (P - I) M^-1 f, P the
        projection on its homogeneous form (the pressure system's correction).  Constraints of
        several contributions must act on different nodes.

        A constraint may have free parameters theta: ``n_free`` (a static int) of them, its target
        affine in them, ``accelerations(spec, minv_I, a_I, theta)`` taking them, and
        ``balance(multipliers, theta) -> (n_free,)`` its equations, affine in the multipliers and
        theta (e.g. a footing's reaction minus its force).  The step solves them within the step,
        with the pressure's response to each (one more pressure solve per parameter,
        `jmpm.integrators.explicit`), and calls ``accelerations`` with the solution."""
        return None, None

    def explicit_update(self, model, s, record, multipliers, du_I):
        """Its state after the explicit step: `record` from `constraint`, its constraint's multipliers
        (None without one), du_I (n_nodes, 2) the step's nodal displacement increment [m]."""
        return s

    # -- the implicit step --------------------------------------------------------------------

    def implicit_setup(self, model, s, t_next, dt):
        """What is constant within the implicit step of length dt [s] that ends at t_next [s] (a dict,
        or None); a ``"mask"`` entry (n_nodes, 2), 1 on the node components whose rows it replaces
        (`implicit_terms`).  With ``reads_free_components`` it is called with ``free_I=`` too."""
        return None

    def implicit_force(self, model, s, setup, du):
        """(n_nodes, 2) external nodal force at the step's end for the increment du [kN/m], or None."""
        return None

    def implicit_terms(self, model, setup, du, x, force, k_row) -> ImplicitTerms | None:
        """Its rows of the residual (`ImplicitTerms`) for the increment du (n_nodes, 2), its own unknowns
        x (`n_unknowns`,), the nodal force balance `force` (n_nodes, 2) [kN/m] and the constraint rows'
        stiffness k_row [kPa]; None for none."""
        return None

    def implicit_update(self, model, s, setup, aux, x, du_I, dt):
        """Its state after the converged implicit step: `aux` from `implicit_terms`, x its unknowns,
        du_I (n_nodes, 2) the increment [m], dt [s]."""
        return s


def check_contributions(items) -> tuple:
    """`Scene.boundary` checked: a tuple of `Boundary` with distinct names, none "footings".

    Raises:
        ConfigError: naming the entry.
    """
    items = tuple(items) if isinstance(items, (tuple, list)) else (items,)
    names = set()
    for i, c in enumerate(items):
        if not isinstance(c, Boundary):
            raise ConfigError(f"boundary[{i}] must be a jmpm.Boundary (a boundary contribution), got {type(c).__name__}")
        if not isinstance(c.name, str) or not c.name:
            raise ConfigError(f"boundary[{i}] ({type(c).__name__}) needs a name (a non-empty string)")
        if c.name == "footings" or c.name in names:
            raise ConfigError(f"boundary[{i}]: the name {c.name!r} is taken (names are unique; 'footings' is the "
                              "scene's rigid footings')")
        try:
            hash(c)
        except TypeError:
            raise ConfigError(f"boundary[{i}] ({type(c).__name__}) must be hashable (a frozen dataclass of numbers "
                              "and tuples; arrays belong in the form `discretise` returns)") from None
        names.add(c.name)
    return items

