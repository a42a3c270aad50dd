"""Axisymmetric geometry (`Scene(geometry="axisymmetric")`): x is the radius, every extensive quantity
per radian.  Checked against what is known independently of the solver: the energy of the hoop
strain (the internal force is its derivative), the divergence of radial fields (the coupling G), the
plane-strain column and Terzaghi (an oedometric column has no radial motion, so the geometry must not
matter), Lame's thick cylinder under internal pressure and Barron's radial consolidation to a drain
(`jmpm.analytic.BarronEqualStrain`), and central finite differences of a gradient through the implicit
and the explicit step."""

import dataclasses
import functools
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_footing import column_under_footing

import jmpm
from jmpm.analysis.analytic import BarronEqualStrain, Terzaghi
from jmpm.analysis.bearing import footing_pressure, loaded_area
from jmpm.boundary.base import ImplicitTerms
from jmpm.discretisation import gimp_volumes
from jmpm.integrators.explicit import cell_averaged_mean_stress, cell_fields, point_strain
from jmpm.integrators.step import initial_state
from jmpm.kernels.grid import GridSpec
from jmpm.kernels.shape import support
from jmpm.kernels.transfer import internal_force, interpolate, interpolate_gradient
from jmpm.laws import Soil, register
from jmpm.laws.cam_clay import CamClay
from jmpm.laws.kinematics import elastic_increment, with_hoop
from jmpm.laws.mohr_coulomb import MohrCoulomb
from jmpm.problem.scenes import terzaghi
from jmpm.solvers.pressure import apply_GT

# -- contributions of the tests' own (`jmpm.Boundary`): forces per radian [kN/rad] -------------------


@functools.partial(jax.tree_util.register_dataclass, data_fields=["length"], meta_fields=["name", "p", "t_ramp"])
@dataclasses.dataclass(frozen=True)
class InnerPressure(jmpm.Boundary):
    """A pressure p [kPa] on the grid's left wall (the inner face r = x0 of a hollow cylinder), ramped
    over t_ramp [s] (0: at once): the nodal forces p r_0 L_I [kN/rad] outward, L_I the node's share of
    the face's height (h inside, h / 2 at the ends)."""

    p: float
    t_ramp: float = 0.0
    length: object = None
    name: str = "inner_pressure"

    def discretise(self, scene, spec):
        xy = spec.node_xy()
        on = np.abs(xy[:, 0] - spec.x0) < 1e-9
        end = (np.abs(xy[:, 1] - spec.y0) < 1e-9) | (np.abs(xy[:, 1] - (spec.y0 + spec.ny * spec.h)) < 1e-9)
        return dataclasses.replace(self, length=np.where(on, np.where(end, 0.5, 1.0) * spec.h * spec.x0, 0.0))

    def init(self, model, dtype):
        return {}

    def _force(self, t):
        ramp = 1.0 if self.t_ramp <= 0 else jnp.minimum(t / self.t_ramp, 1.0)
        fx = self.p * ramp * self.length
        return jnp.stack([fx, jnp.zeros_like(fx)], axis=1)

    def force(self, model, s, t, du):
        return self._force(t)

    def implicit_setup(self, model, s, t_next, dt):
        return {"t": t_next}

    def implicit_force(self, model, s, setup, du):
        return self._force(setup["t"])


@functools.partial(jax.tree_util.register_dataclass, data_fields=["slave"],
                   meta_fields=["name", "radial", "master", "node_reach", "cell_reach"])
@dataclasses.dataclass(frozen=True)
class EqualStrainCell(jmpm.Boundary):
    """Barron's unit cell (implicit step): no radial displacement anywhere (``radial=True``: the soil
    deforms vertically only) and a rigid smooth top, every top node moving down with the first one
    (the others' rows tie them to it, their force balance joins its own)."""

    radial: bool = True
    slave: object = None
    master: int = 0
    node_reach: int = 0
    cell_reach: int = 1
    name: str = "equal_strain"

    def discretise(self, scene, spec):
        top = np.abs(spec.node_xy()[:, 1] - (spec.y0 + spec.ny * spec.h)) < 1e-9
        master = int(np.flatnonzero(top)[0])
        slave = top.copy()
        slave[master] = False
        # the master's row reads every top node's force: the implicit Jacobian's pattern reaches the row
        return dataclasses.replace(self, slave=slave.astype(float), master=master, node_reach=spec.nx + 1,
                                   cell_reach=spec.nx + 1)

    def init(self, model, dtype):
        return {}

    def implicit_setup(self, model, s, t_next, dt):
        held = jnp.ones_like(self.slave) if self.radial else jnp.zeros_like(self.slave)
        return {"mask": jnp.stack([held, self.slave], axis=1)}

    def implicit_terms(self, model, setup, du, x, force, k_row):
        rows = k_row * jnp.stack([du[:, 0], du[:, 1] - du[self.master, 1]], axis=1)
        balance = jnp.zeros_like(force).at[self.master, 1].set(-jnp.sum(self.slave * force[:, 1]))
        return ImplicitTerms(rows=rows, balance=balance)


# -- the scene and its checks -----------------------------------------------------------------------


def _column_scene(integrator, x0, geometry):
    """`terzaghi` on 1 m cells, two cells wide, its left wall at x = x0 [m] (0: the axis)."""
    base = terzaghi(cell_size=1.0, t_end=200.0, output_interval=50.0, width_cells=2, integrator=integrator,
                    **({"dt": 10.0} if integrator == "implicit" else {}))
    if x0 == 0:
        return base.replace(geometry=geometry)
    return base.replace(grid=jmpm.Grid(cell_size=1.0, shape=base.grid.shape, origin=(x0, 0.0)),
                        bodies=(jmpm.Rectangle(x0, 0.0, x0 + 2.0, 10.0),),
                        loads=(jmpm.SurfaceLoad(x0, x0 + 2.0, base.loads[0].q),),
                        gauges=(jmpm.SettlementGauge(x0, x0 + 2.0, name="top"),),
                        sensors=tuple((x0 + 1.0, y) for _, y in base.sensors), geometry=geometry)


def test_the_geometry_is_checked():
    base = terzaghi(cell_size=1.0, t_end=100.0)
    assert base.geometry == "plane_strain" and not base.axisymmetric
    with pytest.raises(jmpm.ConfigError, match="geometry must be one of"):
        base.replace(geometry="axisymetric")
    with pytest.raises(jmpm.ConfigError, match="walls.left must be 'roller'"):
        base.replace(geometry="axisymmetric", walls=jmpm.Walls(left="free"))
    with pytest.raises(jmpm.ConfigError, match="drainage.left must be false"):
        base.replace(geometry="axisymmetric", drainage=jmpm.Drainage(left=True))
    with pytest.raises(jmpm.ConfigError, match="x is the radius r >= 0"):
        base.replace(geometry="axisymmetric", grid=jmpm.Grid(1.0, (2, 11), origin=(-1.0, 0.0)))
    with pytest.raises(jmpm.ConfigError, match="reaches x = -0.5 m < 0"):
        base.replace(geometry="axisymmetric", grid=jmpm.Grid(1.0, (2, 11), origin=(0.0, 0.0)),
                     bodies=(jmpm.Polygon(((-0.5, 0.0), (1.0, 0.0), (1.0, 10.0))),))
    # an inner face (x0 > 0) takes any condition: a drain
    inner = _column_scene("explicit", 5.0, "axisymmetric").replace(drainage=jmpm.Drainage(left=True),
                                                                    walls=jmpm.Walls(left="free"))
    assert inner.axisymmetric


@dataclasses.dataclass(frozen=True)
class _PlaneOnly:
    """A law that does not declare `geometries` (plane strain only)."""

    param_names = ("E", "nu")
    state_variables = ()

    def init_state(self, params, n_p, dtype):
        return {}

    def update(self, params, state, sigma, grad_du, dt):
        return state, sigma + elastic_increment(params.E, params.nu, grad_du)


@register("axisymmetric_test_plane_only", law=_PlaneOnly)
@dataclasses.dataclass(frozen=True)
class _PlaneOnlySoil(Soil):
    E: float = jmpm.laws.parameter(1000.0, "kPa", "Young's modulus", lower=0.0, lower_open=True)
    nu: float = jmpm.laws.parameter(0.3, "-", "Poisson's ratio", lower=0.0, upper=0.5)

    @classmethod
    def time_step_stiffness(cls, values):
        return values["E"], values["nu"]


def test_a_law_that_does_not_declare_the_geometry_is_refused_in_axisymmetry():
    base = terzaghi(cell_size=1.0, t_end=100.0, material=_PlaneOnlySoil())
    with pytest.raises(jmpm.ConfigError, match="does not declare 'axisymmetric'"):
        base.replace(geometry="axisymmetric")


def test_the_geometry_goes_through_scene_files(tmp_path):
    scene = _column_scene("explicit", 5.0, "axisymmetric")
    text = jmpm.dump_scene(scene)
    assert 'geometry = "axisymmetric"' in text
    assert "geometry" not in jmpm.dump_scene(scene.replace(geometry="plane_strain"))
    path = tmp_path / "cell.toml"
    path.write_text(text)
    assert jmpm.load_scene(path) == scene
    path.write_text(text.replace('geometry = "axisymmetric"', 'geometry = "spherical"'))
    with pytest.raises(jmpm.ConfigError, match="geometry must be one of"):
        jmpm.load_scene(path)


def _law_update(material, grad, sigma0):
    """One particle's update by `material`'s law from the stress sigma0 (4,) [kPa] at rest."""
    law = material.law
    params = jmpm.Params(**material.values()).resolve(terzaghi(cell_size=1.0, t_end=100.0, material=material),
                                                      jnp.float64)
    state = jax.tree_util.tree_map(lambda v: v[0], law.init_state(params, 1, jnp.float64))
    if hasattr(law, "at_rest"):
        state = law.at_rest(params, state, sigma0)
    return law.update(params, state, sigma0, grad, 1.0)[1]


@pytest.mark.parametrize("material", [jmpm.Material(E=3000.0, nu=0.3),
                                      MohrCoulomb(E=3000.0, nu=0.3, cohesion=5.0, friction_angle=30.0),
                                      CamClay(nu=0.3, preconsolidation=100.0, OCR=1.5)],
                         ids=["linear_elastic", "mohr_coulomb", "cam_clay"])
def test_every_law_reads_the_hoop_strain(material):
    """Without hoop strain the (3, 3) gradient gives the plane-strain update; an increment equal in the
    three directions is isotropic: no deviator appears (it would, were the hoop strain left out)."""
    sigma0 = jnp.array([-50.0, -60.0, 3.0, -50.0])
    g2 = jnp.array([[-2e-4, 1e-4], [0.5e-4, -3e-4]])
    plane = _law_update(material, g2, sigma0)
    np.testing.assert_allclose(_law_update(material, with_hoop(g2, jnp.asarray(0.0)), sigma0), plane,
                               rtol=1e-12, atol=1e-10)
    e = -1e-4
    iso = _law_update(material, with_hoop(e * jnp.eye(2), jnp.asarray(e)), jnp.array([-50.0, -50.0, 0.0, -50.0]))
    ds = iso - jnp.array([-50.0, -50.0, 0.0, -50.0])
    assert float(ds[0]) < -1e-3  # compressed
    np.testing.assert_allclose(ds, ds[0] * jnp.array([1.0, 1.0, 0.0, 1.0]), rtol=1e-10, atol=1e-12)
    if type(material) is jmpm.Material:  # by hand: (lambda e, lambda e, 0, (lambda + 2 mu) e)
        lam, mu = 3000.0 * 0.3 / (1.3 * 0.4), 3000.0 / 2.6
        hoop_only = _law_update(material, with_hoop(jnp.zeros((2, 2)), jnp.asarray(e)), jnp.zeros(4))
        np.testing.assert_allclose(hoop_only, [lam * e, lam * e, 0.0, (lam + 2 * mu) * e], rtol=1e-13)


def _scattered_points(rng, x0, n=40):
    """(spec, x (n, 2), area (n,), sup): n points at random on a 4 x 3 grid of 0.5 m cells whose left
    wall is at x0 [m], with random in-plane areas [m2] and their GIMP support."""
    spec = GridSpec(nx=4, ny=3, h=0.5, x0=x0, y0=0.0)
    x = jnp.asarray(np.stack([rng.uniform(x0 + 0.05, x0 + 1.95, n), rng.uniform(0.05, 1.45, n)], axis=1))
    area = jnp.asarray(rng.uniform(0.01, 0.06, n))
    return spec, x, area, support("gimp", spec, x, jnp.broadcast_to(jnp.eye(2), (n, 2, 2)), area, area)


def _work(g, s):
    """sigma : eps per point of (n, 3, 3) gradients and (n, 4) stresses (xx, yy, xy, zz = hoop)."""
    return s[:, 0] * g[:, 0, 0] + s[:, 1] * g[:, 1, 1] + s[:, 2] * (g[:, 0, 1] + g[:, 1, 0]) + s[:, 3] * g[:, 2, 2]


@pytest.mark.parametrize("x0", [0.0, 1.0])
def test_the_internal_force_is_the_derivative_of_the_elastic_energy(rng, x0):
    """f_I = -dW/du_I with W = sum_p V_p eps : C eps / 2, eps holding the hoop strain u_r / r and V_p
    per radian: the hoop stress's radial force and the hoop strain are each other's transpose."""
    spec, x, area, sup = _scattered_points(rng, x0)
    vol = area * x[:, 0]
    E, nu = 2000.0, 0.3

    def strain_and_stress(du):
        g = with_hoop(interpolate_gradient(spec, sup, du), interpolate(spec, sup, du)[:, 0] / x[:, 0])
        return g, jax.vmap(lambda gp: elastic_increment(E, nu, gp))(g)

    def energy(du):
        return 0.5 * jnp.sum(vol * _work(*strain_and_stress(du)))

    du = jnp.asarray(rng.normal(size=(spec.n_nodes, 2))) * 1e-3
    f = internal_force(spec, sup, vol, strain_and_stress(du)[1], radius_p=x[:, 0])
    np.testing.assert_allclose(f, -jax.grad(energy)(du), rtol=1e-10, atol=1e-12 * float(jnp.max(jnp.abs(f))))
    assert float(jnp.max(jnp.abs(internal_force(spec, sup, vol, strain_and_stress(du)[1]) - f))) > 1e-3 * float(
        jnp.max(jnp.abs(f)))  # (the hoop term matters)


def test_the_coupling_gives_the_divergence_of_radial_fields():
    """G^T v over each cell is the integral of div v = dv_r/dr + v_r / r + dv_z/dz per radian: v_r = 1
    gives the cell's area, v_r = r twice its volume, v_z = z its volume (exactly, for full cells)."""
    scene = _column_scene("explicit", 0.0, "axisymmetric").replace(grid=jmpm.Grid(1.0, (3, 11)),
                                                                   bodies=(jmpm.Rectangle(0.0, 0.0, 3.0, 10.0),),
                                                                   loads=(), gauges=(), sensors=())
    model = jmpm.discretize(scene)
    params = jmpm.Params().resolve(scene, jnp.float64)
    state = initial_state(params, model)
    x_p = model.x0_p + state.u_p
    sup = support(model.shape_functions, model.spec, x_p, state.F_p, *gimp_volumes(model, x_p, state.vol_p))
    cf = cell_fields(params, model, state, sup)
    spec = model.spec
    xy = jnp.asarray(spec.node_xy())
    active = np.asarray(cf.active_E)
    V = np.asarray(cf.V_E)[active]
    area = np.full(V.shape, 1.0)  # full 1 m cells
    np.testing.assert_allclose(V, (np.arange(spec.n_cells) % spec.nx + 0.5)[active], rtol=1e-12)  # V = A r_c
    for v, expected in (((1.0, 0.0), area), ((xy[:, 0], 0.0), 2 * V), ((0.0, xy[:, 1]), V)):
        v_I = jnp.stack([jnp.broadcast_to(jnp.asarray(c, jnp.float64), (spec.n_nodes,)) for c in v], axis=1)
        np.testing.assert_allclose(np.asarray(apply_GT(spec, cf.G_E, v_I))[active], expected, rtol=1e-12)


@pytest.mark.parametrize("integrator", ["explicit", pytest.param("implicit", marks=pytest.mark.slow)])  # CI time
def test_an_axisymmetric_column_is_the_plane_strain_column(integrator):
    """A laterally confined column (rollers on the axis and the outer wall, or on both faces of a ring
    at r = 5..7 m) has no radial motion: its settlement and pressures are the plane-strain column's to
    0.1% (and to Terzaghi's as closely as it is)."""
    plane = jmpm.simulate(jmpm.Params(), _column_scene(integrator, 0.0, "plane_strain"))
    th = Terzaghi.for_scene(_column_scene(integrator, 0.0, "plane_strain"))
    s_plane = np.asarray(plane.settlement)[1:]
    err_plane = np.max(np.abs(s_plane / th.settlement(np.asarray(plane.times)[1:]) - 1))
    for x0 in (0.0, 5.0):
        axi = jmpm.simulate(jmpm.Params(), _column_scene(integrator, x0, "axisymmetric"))
        s_axi = np.asarray(axi.settlement)[1:]
        assert np.max(np.abs(s_axi / s_plane - 1)) < 1e-3, (x0, s_axi, s_plane)
        np.testing.assert_allclose(axi.pore_pressure, plane.pore_pressure, atol=1e-3 * 50.0)
        err_axi = np.max(np.abs(s_axi / th.settlement(np.asarray(axi.times)[1:]) - 1))
        assert err_axi < err_plane + 1e-3, (x0, err_axi, err_plane)
    assert err_plane < 0.03  # (1 m cells, 200 s)


@pytest.mark.parametrize("x0", [0.0, 1.0])
def test_the_bbar_forces_are_the_derivative_of_the_bbar_energy(rng, x0):
    """Axisymmetric B-bar: f_I = -dW/du_I with W = sum_p V_p eps_bar : C eps_bar / 2, eps_bar the
    strain with its volumetric part (hoop strain included) replaced by the cells' V0-weighted mean,
    the forces built from the cells' mean of all three normal stresses (V0 != V: the weights of the
    strain's mean and of the stress's are not the same); the averaged strain keeps each point's
    deviator and has the cells' mean volumetric strain."""
    spec, x, area, sup = _scattered_points(rng, x0)
    vol0, vol = area * x[:, 0], area * x[:, 0] * jnp.asarray(rng.uniform(0.8, 1.2, len(area)))
    model = types.SimpleNamespace(spec=spec, anti_locking="bbar")
    E, nu = 2000.0, 0.3

    def strain_and_stress(du):
        g, hoop = point_strain(model, sup, vol0, interpolate_gradient(spec, sup, du), interpolate(spec, sup, du),
                               x[:, 0])
        g3 = with_hoop(g, hoop)
        return g3, jax.vmap(lambda gp: elastic_increment(E, nu, gp))(g3)

    def energy(du):
        return 0.5 * jnp.sum(vol * _work(*strain_and_stress(du)))

    du = jnp.asarray(rng.normal(size=(spec.n_nodes, 2))) * 1e-3
    sigma = strain_and_stress(du)[1]
    f = internal_force(spec, sup, vol, cell_averaged_mean_stress(spec, sup, vol0, vol, sigma, axisymmetric=True),
                       radius_p=x[:, 0])
    np.testing.assert_allclose(f, -jax.grad(energy)(du), rtol=1e-10, atol=1e-12 * float(jnp.max(jnp.abs(f))))
    # the averaged strain: each point's deviator, the cells' mean trace (a point in one cell: that cell's)
    g_own = with_hoop(interpolate_gradient(spec, sup, du), interpolate(spec, sup, du)[:, 0] / x[:, 0])
    g_bar = strain_and_stress(du)[0]
    dev = np.asarray(g_bar - g_own)
    np.testing.assert_allclose(dev - dev[:, :1, :1] * np.eye(3)[None], 0.0, atol=1e-15)
    # the cells' mean, by hand: each cell's sum of V0 f ev over its pieces, over its sum of V0 f
    frac, cell = np.asarray(sup.frac), np.asarray(sup.cell)
    own = np.trace(np.asarray(g_own), axis1=1, axis2=2)
    w = np.asarray(vol0)[:, None] * frac
    mean_E = np.bincount(cell.ravel(), (w * own[:, None]).ravel(), spec.n_cells) / np.maximum(
        np.bincount(cell.ravel(), w.ravel(), spec.n_cells), 1e-300)
    np.testing.assert_allclose(np.trace(np.asarray(g_bar), axis1=1, axis2=2), np.sum(frac * mean_E[cell], axis=1),
                               rtol=1e-10, atol=1e-15)


@pytest.mark.parametrize("integrator", ["implicit", pytest.param("explicit", marks=pytest.mark.slow)])  # (CI time:
# the explicit step at nu = 0.4999 takes ~1e5 steps; its B-bar forces are checked by the energy test above)
def test_bbar_lifts_the_locking_of_a_nearly_incompressible_thick_cylinder(integrator):
    """Lame's cylinder at nu = 0.4999 (an isochoric displacement u = C / r): with the axisymmetric
    B-bar within 1% of Lame's at every point; without it the Q4 strain, whose hoop part is not in
    the cells' volumetric mean, locks (more than 10% off)."""
    for anti_locking, worst in (("bbar", 0.01), ("none", None)):
        scene = _cylinder(integrator, nu=0.4999).replace(anti_locking=anti_locking)
        r = jmpm.simulate(jmpm.Params(), scene)
        x = np.asarray(jmpm.discretize(scene).x0_p)
        err = np.max(np.abs(np.asarray(r.final.u_p)[:, 0] / _lame(x[:, 0], nu=0.4999)[0] - 1))
        assert (err < worst) if worst else (err > 0.1), (anti_locking, err)


def test_a_circular_footing_over_a_whole_column_gives_the_oedometric_force_per_radian():
    """A rigid disc over the whole top of a dry column of radius R = 1 m (the axis and the outer
    wall rollers: no radial motion), pushed to 10% strain in 100 implicit steps: its force per
    radian is (R^2 / 2) M ln(H / (H - s)), its mean pressure M ln(H / (H - s)), to the Newton
    tolerance's order as the plane-strain strip's (a force counted per unit width, or over the
    annulus's radii instead of their squares, would be off by 2 or more)."""
    sc = column_under_footing(0.04, 0.1, h=0.25).replace(geometry="axisymmetric")
    assert loaded_area(sc) == 0.5
    r = jmpm.simulate(jmpm.Params(), sc.replace(dt=sc.t_end / 100, integrator="implicit"))
    t = np.asarray(r.times)
    np.testing.assert_allclose(np.asarray(r.footing_settlement[:, 0]), 0.04 * t, rtol=1e-12, atol=1e-15)
    tau = t[1:, None] - sc.output_interval * (np.arange(1000) + 0.5)[None, :] / 1000  # the frames' means
    expected = sc.material.constrained_modulus * np.mean(np.log(4.0 / (4.0 - 0.04 * tau)), axis=1)
    for got, scale in ((np.asarray(r.footing_force[1:, 0]), 0.5), (footing_pressure(r)[1:], 1.0)):
        err = np.abs(got / (scale * expected) - 1)
        assert np.median(err) < 1e-4 and err.max() < 2e-3, (np.median(err), err.max())


# Lame: a thick cylinder a <= r <= b under the internal pressure P, plane strain in z (rollers on top and
# bottom), dry and linear elastic (small strain: P / E = 1e-4)
A_IN, B_OUT, P_IN, E_CYL, NU_CYL = 1.0, 3.0, 10.0, 1.0e5, 0.3


def _lame(r, nu=NU_CYL):
    """(u_r [m], sigma_rr, sigma_tt [kPa], tension positive) of Lame's thick cylinder in plane strain."""
    c = P_IN * A_IN**2 / (B_OUT**2 - A_IN**2)
    u = c * (1 + nu) * (1 - 2 * nu) / E_CYL * r + c * B_OUT**2 * (1 + nu) / E_CYL / r
    return u, c * (1 - B_OUT**2 / r**2), c * (1 + B_OUT**2 / r**2)


def _cylinder(integrator, h=0.1, nu=NU_CYL):
    nx = round((B_OUT - A_IN) / h)
    implicit = integrator == "implicit"
    timing = dict(dt=1.0, t_end=1.0, output_interval=1.0) if implicit else dict(t_end=0.6, output_interval=0.1)
    return jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(nx, 2), origin=(A_IN, 0.0)),
                      bodies=(jmpm.Rectangle(A_IN, 0.0, B_OUT, 2 * h),),
                      material=jmpm.Material(E=E_CYL, nu=nu, rho=1.8), water=False,
                      walls=jmpm.Walls(left="free", right="free", bottom="roller", top="roller"),
                      boundary=(InnerPressure(P_IN, 0.0 if implicit else 0.1),), geometry="axisymmetric",
                      integrator="implicit" if implicit else jmpm.Explicit(damping=0.5), **timing)


@pytest.mark.parametrize("integrator", ["implicit", "explicit"])
def test_a_thick_cylinder_under_internal_pressure_is_lames(integrator):
    """The radial displacement at every point and the cells' mean radial and hoop stresses within 1% of
    Lame's (the stresses against the internal pressure and the hoop stress itself; the axial stress
    nu (sigma_rr + sigma_tt) of plane strain too).  Explicit: damped to rest (local damping 0.5)."""
    scene = _cylinder(integrator)
    r = jmpm.simulate(jmpm.Params(), scene)
    x = np.asarray(jmpm.discretize(scene).x0_p)
    u, sig = np.asarray(r.final.u_p), np.asarray(r.final.sigma_p)
    u_ex, _, _ = _lame(x[:, 0])
    assert np.max(np.abs(u[:, 0] / u_ex - 1)) < 0.01
    assert np.max(np.abs(u[:, 1])) < 1e-3 * np.max(u_ex)  # plane strain in z
    h = scene.grid.cell_size
    cell = np.floor((x[:, 0] - A_IN) / h).astype(int)
    n_c = int(cell.max()) + 1

    def mean(q):
        return np.bincount(cell, q, n_c) / np.bincount(cell, None, n_c)

    _, srr, stt = _lame(A_IN + (np.arange(n_c) + 0.5) * h)
    assert np.max(np.abs(mean(sig[:, 0]) - srr)) < 0.01 * P_IN
    assert np.max(np.abs(mean(sig[:, 3]) / stt - 1)) < 0.01
    assert np.max(np.abs(mean(sig[:, 1]) - NU_CYL * (srr + stt))) < 0.01 * P_IN


def _unit_cell(r_e, h, k=1e-7, n_out=40, per=4, q=10.0, t_end=None):
    """Barron's unit cell around a drain of radius 0.1 m out to r_e [m]: one row of cells of h [m],
    drained at the drain, impermeable elsewhere, a load q [kPa] at t = 0 on a rigid smooth top
    (`EqualStrainCell`), implicit steps of 1/per of an output interval, to U_h = 0.95 (or t_end [s]).
    Water nearly incompressible (Barron's theory has none).  Returns (scene, theory, final settlement)."""
    mat = jmpm.Material(E=1000.0, nu=0.3, k=k, Kf=1e9)
    th = BarronEqualStrain(0.1, r_e, k, mat.constrained_modulus, mat.rho_w * 9.81)
    dt_out = (t_end or th.time_for(0.95)) / n_out
    scene = jmpm.Scene(grid=jmpm.Grid(cell_size=h, shape=(round((r_e - 0.1) / h), 1), origin=(0.1, 0.0)),
                       bodies=(jmpm.Rectangle(0.1, 0.0, r_e, h),), material=mat,
                       walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                       drainage=jmpm.Drainage(left=True, right=False, bottom=False, top=False),
                       loads=(jmpm.SurfaceLoad(0.1, r_e, jmpm.Step(q)),),
                       gauges=(jmpm.SettlementGauge(0.1, r_e, name="top"),), boundary=(EqualStrainCell(),),
                       geometry="axisymmetric", integrator="implicit", dt=dt_out / per, t_end=dt_out * n_out,
                       output_interval=dt_out)
    return scene, th, q * h / mat.constrained_modulus


@pytest.mark.parametrize("r_e, h", [(0.5, 0.025), (1.0, 0.05)], ids=["n5", "n10"])
def test_radial_consolidation_to_a_drain_is_barrons(r_e, h):
    """The average degree of consolidation (settlement over its final value) within 2% of Barron's
    equal-strain U_h wherever U_h is 10-90% (and within 0.01 of it), at spacing ratios n = 5 and 10."""
    scene, th, s_final = _unit_cell(r_e, h)
    r = jmpm.simulate(jmpm.Params(), scene)
    t = np.asarray(r.times)
    U, U_b = np.asarray(r.settlement) / s_final, th.degree_of_consolidation(t)
    sel = (U_b >= 0.1) & (U_b <= 0.9)
    assert sel.sum() >= 20
    assert np.max(np.abs(U[sel] / U_b[sel] - 1)) < 0.02, (U[sel], U_b[sel])
    assert np.max(np.abs(U[sel] - U_b[sel])) < 0.01


def _gradient_matches_central_differences(f, v):
    g = float(jax.grad(f)(v))
    step = v * 1e-5
    fd = (float(f(v + step)) - float(f(v - step))) / (2 * step)
    assert g != 0 and abs(g / fd - 1) < 1e-6, (g, fd)


@pytest.mark.slow  # CI time (minutes on 2 cores); the explicit cylinder's gradient check stays in CI
def test_the_gradient_through_an_implicit_drain_cell_matches_finite_differences():
    """d/dk of the mean settlement of Barron's cell over its first hour (the r-weighted
    transmissibilities and G, the hoop strain of the implicit residual) against central differences."""
    cell, _, _ = _unit_cell(0.3, 0.05, n_out=2, per=2, t_end=2000.0)
    _gradient_matches_central_differences(
        lambda k: jnp.mean(jmpm.simulate(jmpm.Params(k=k), cell).settlements[:, 0]), 1e-7)


def test_the_gradient_through_an_explicit_cylinder_matches_finite_differences():
    """d/dE of the thick cylinder's inner radial displacement early in its loading (explicit: the hoop
    strain and the hoop stress's force) against central differences."""
    cyl = _cylinder("explicit", h=0.25).replace(t_end=0.02, output_interval=0.01)
    inner = int(np.argmin(np.asarray(jmpm.discretize(cyl).x0_p)[:, 0]))
    _gradient_matches_central_differences(lambda E: jmpm.simulate(jmpm.Params(E=E), cyl).final.u_p[inner, 0], E_CYL)


# -- the FEM reference in axisymmetry (`jmpm.fem.biot`: r-weighted forms with the hoop strain) --------


def _free_cylinder(integrator="implicit"):
    """A solid cylinder r <= 2 m, 4 m high, on a smooth base (roller), its outer face free and drained,
    under 10 kPa on its whole top: drained, it ends in uniaxial stress, settling q H / E (E = 10 MPa:
    0.1% strain, where the MPM's finite strain and the FEM's small strain agree)."""
    return jmpm.Scene(grid=jmpm.Grid(0.5, (6, 9)), bodies=(jmpm.Rectangle(0.0, 0.0, 2.0, 4.0),),
                      material=jmpm.Material(E=10000.0, nu=0.3, k=1e-4),
                      walls=jmpm.Walls(left="roller", right="roller", bottom="roller", top="free"),
                      drainage=jmpm.Drainage(top=True), loads=(jmpm.SurfaceLoad(0.0, 2.0, jmpm.Step(10.0)),),
                      gauges=(jmpm.SettlementGauge(0.0, 2.0, name="top"),), sensors=((0.5, 1.0),),
                      geometry="axisymmetric", integrator=integrator, dt=10.0, t_end=200.0, output_interval=50.0)


def _circular_load():
    """A circular load of radius 1 m (4 cells of 0.25 m), 20 kPa ramped over 20 s, on a cylinder of clay
    5 m in radius and depth (fixed base, rollers on the axis and the outer wall, drained top), to 1000 s
    (E = 5 MPa: below 0.5% strain, where finite and small strain agree)."""
    return jmpm.Scene(grid=jmpm.Grid(0.25, (20, 21)), bodies=(jmpm.Rectangle(0.0, 0.0, 5.0, 5.0),),
                      material=jmpm.Material(E=5000.0, nu=0.3, k=2e-6),
                      walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                      drainage=jmpm.Drainage(top=True), loads=(jmpm.SurfaceLoad(0.0, 1.0, jmpm.Ramp(20.0, 20.0)),),
                      gauges=(jmpm.SettlementGauge(0.0, 1.0, name="under the load"),),
                      sensors=((0.25, 4.0), (0.5, 3.0), (1.0, 2.0)), geometry="axisymmetric", integrator="implicit",
                      dt=10.0, t_end=1000.0, output_interval=50.0)


def test_the_fem_reference_in_axisymmetry():
    """The FEM's axisymmetric column is its plane-strain column (no radial motion), and its free
    cylinder ends in uniaxial stress: q H / E (the hoop strain nu q / E free; Q2 holds the linear
    field exactly)."""
    fem = pytest.importorskip("jmpm.fem")
    col = [fem.simulate(jmpm.Params(), _column_scene("implicit", 0.0, g)) for g in ("axisymmetric", "plane_strain")]
    np.testing.assert_allclose(col[0].settlements[1:], col[1].settlements[1:], rtol=1e-9)
    np.testing.assert_allclose(col[0].pore_pressure, col[1].pore_pressure, atol=1e-8)
    r = fem.simulate(jmpm.Params(), _free_cylinder())
    assert abs(float(r.settlement[-1]) / (10.0 * 4.0 / 10000.0) - 1) < 1e-6


def test_mpm_against_the_axisymmetric_fem():
    """MPM (implicit) against the FEM: the free cylinder's drained settlement q H / E, and the
    settlement under a circular load and the pore pressures beneath it through loading and
    consolidation."""
    fem = pytest.importorskip("jmpm.fem")
    r = jmpm.simulate(jmpm.Params(), _free_cylinder())
    assert abs(float(r.settlement[-1]) / (10.0 * 4.0 / 10000.0) - 1) < 0.01
    scene = _circular_load()
    m, f = jmpm.simulate(jmpm.Params(), scene), fem.simulate(jmpm.Params(), scene, refine=2)
    s_m, s_f = np.asarray(m.settlement), np.asarray(f.settlement)
    assert np.max(np.abs(s_m - s_f)) < 0.03 * np.max(np.abs(s_f)), (s_m, s_f)
    assert np.max(np.abs(np.asarray(m.pore_pressure) - np.asarray(f.pore_pressure))) < 0.03 * 20.0


@pytest.mark.slow
def test_the_axisymmetric_seed_column_matches_terzaghi():
    """The paper's column (0.5 m cells, implicit dt = 10 s) in axisymmetry, about the axis: its
    settlement within 0.5% of Terzaghi's through the consolidation and within 0.1% of the plane-strain
    column's, as `tests/verification/test_implicit.py` asks of the plane-strain one."""
    plane = jmpm.scenes.seed_column(integrator="implicit", dt=10.0, output_interval=50.0)
    axi = plane.replace(geometry="axisymmetric")
    r_p, r_a = jmpm.simulate(jmpm.Params(), plane), jmpm.simulate(jmpm.Params(), axi)
    th = Terzaghi.for_scene(axi)
    t = np.asarray(r_a.times)
    for T in (250.0, 500.0, 1000.0, 2000.0):
        i = int(np.argmin(np.abs(t - T)))
        assert abs(float(r_a.settlements[i, 0]) / th.settlement(T)[0] - 1) < 0.005
        assert abs(float(r_a.settlements[i, 0]) / float(r_p.settlements[i, 0]) - 1) < 1e-3


def test_explicit_flow_to_a_drain_is_the_implicit_one():
    """The explicit step's pressure system (the hoop part of G, the r-weighted storage and faces)
    against the implicit step (checked against Barron above): a ring of soil r = 0.1..0.5 m, 0.2 m
    high, drained at the drain and at its free top, under a flexible load ramped over 0.2 s; their
    settlement histories within 1% of the final settlement."""
    def ring(integrator):
        return jmpm.Scene(grid=jmpm.Grid(cell_size=0.05, shape=(8, 5), origin=(0.1, 0.0)),
                          bodies=(jmpm.Rectangle(0.1, 0.0, 0.5, 0.2),), material=jmpm.Material(E=1000.0, nu=0.3, k=1e-3),
                          walls=jmpm.Walls(left="roller", right="roller", bottom="fixed", top="free"),
                          drainage=jmpm.Drainage(left=True, right=False, bottom=False, top=True),
                          loads=(jmpm.SurfaceLoad(0.1, 0.5, jmpm.Ramp(10.0, 0.2)),),
                          gauges=(jmpm.SettlementGauge(0.1, 0.5, name="top"),), geometry="axisymmetric",
                          integrator=integrator, t_end=1.0, output_interval=0.05,
                          **({"dt": 0.005} if integrator == "implicit" else {}))

    s_e = np.asarray(jmpm.simulate(jmpm.Params(), ring("explicit")).settlement)
    s_i = np.asarray(jmpm.simulate(jmpm.Params(), ring("implicit")).settlement)
    assert s_i[-1] > 1.3 * s_i[4]  # consolidating: it grows by more than 30% after the ramp
    assert np.max(np.abs(s_e - s_i)) < 0.01 * s_i[-1], (s_e, s_i)
