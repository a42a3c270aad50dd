"""Kinematics every law shares: the elastic increment, the mid-step gradient, the Jaumann rotation.

Stress is tension-positive and stored per particle as ``(xx, yy, xy, zz)`` [kPa]; strain is the
small-strain (tensor) increment of one step.  Large rotations are handled with the Jaumann
correction, so a rigidly rotating body keeps its stress invariants.

The displacement-increment gradient a law receives is (2, 2) in plane strain (the out-of-plane
strain is zero) and (3, 3) in axisymmetry: its in-plane block d(du_i)/dx_j (x = r, y = z axial),
the hoop strain increment du_r / r [-] at [2, 2], zeros elsewhere (`with_hoop`, `hoop_strain`,
`in_plane`).  The stored ``zz`` is then the hoop stress.
"""

from __future__ import annotations

import jax.numpy as jnp

from jmpm.kernels.fusion import matrix_parts, parts


def lame(E, nu):
    """Lame constants (lambda, mu) [kPa] from Young's modulus E [kPa] and Poisson's ratio nu."""
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    return lam, mu


def constrained_modulus(E, nu):
    """Oedometric (P-wave) modulus M = lambda + 2 mu = E (1 - nu) / ((1 + nu)(1 - 2 nu)) [kPa]; the
    one definition in the package (floats or arrays)."""
    return E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))


def current_porosity(n0, vol0, vol):
    """Porosity of a volume of soil whose grains are incompressible: n = 1 - (1 - n0) V0 / V [-]
    (the grains keep their volume (1 - n0) V0; the pores take the rest)."""
    return 1.0 - (1.0 - n0) * vol0 / vol


def in_plane(grad_du):
    """The in-plane block (..., 2, 2) of a law's gradient (itself in plane strain)."""
    return grad_du if grad_du.shape[-1] == 2 else grad_du[..., :2, :2]


def hoop_strain(grad_du):
    """The out-of-plane (hoop) strain increment du_r / r (...,) [-] of a law's gradient: its [2, 2]
    entry in axisymmetry, None in plane strain (where it is zero)."""
    return None if grad_du.shape[-1] == 2 else grad_du[..., 2, 2]


def with_hoop(grad_du, hoop):
    """The (..., 3, 3) gradient of an axisymmetric point: the in-plane block ``grad_du`` (..., 2, 2)
    and the hoop strain increment ``hoop`` (...,) = du_r / r [-] at [2, 2]."""
    zero = jnp.zeros_like(hoop)
    top = jnp.concatenate([grad_du, jnp.zeros(grad_du.shape[:-1] + (1,), grad_du.dtype)], axis=-1)
    bottom = jnp.stack([zero, zero, hoop], axis=-1)[..., None, :]
    return jnp.concatenate([top, bottom], axis=-2)


def elastic_increment(E, nu, grad_du):
    """Effective-stress increment of one particle from its displacement gradient increment.

    Args:
        E: Young's modulus [kPa].  nu: Poisson's ratio.
        grad_du: (2, 2) increment of the displacement gradient, d(du_i)/dx_j [-] (plane strain:
            zero out-of-plane strain), or (3, 3) with the hoop strain du_r / r at [2, 2]
            (axisymmetry).

    Returns:
        (4,) increment (xx, yy, xy, zz) [kPa].
    """
    lam, mu = lame(E, nu)
    exx, g01, g10, eyy = matrix_parts(in_plane(grad_du))
    ezz = hoop_strain(grad_du)
    tr = exx + eyy
    if ezz is not None:  # (plane strain keeps its own expressions, bit for bit)
        tr = tr + ezz
        return lam * jnp.stack([tr, tr, jnp.zeros_like(tr), tr]) + 2 * mu * jnp.stack(
            [exx, eyy, 0.5 * (g01 + g10), ezz])
    zero = jnp.zeros_like(tr)
    # lam and mu once each (in reverse mode each product with them is a sum over the points)
    return lam * jnp.stack([tr, tr, zero, tr]) + 2 * mu * jnp.stack([exx, eyy, 0.5 * (g01 + g10), zero])


def midpoint_gradient(grad_du):
    """The displacement-increment gradient taken on the mid-step configuration, (..., 2, 2):
    d(du)/dx^{n+1/2} = G (I + G/2)^-1 with G = d(du)/dx^n (Hughes and Winget 1980).  In one
    dimension its increments du/(l + du/2) add up to ln(l_end / l_start) to third order per step,
    where du/l alone drifts by (du/l)^2/2 per step.  A (..., 3, 3) axisymmetric gradient keeps
    its form: the hoop entry g becomes g / (1 + g/2) (the hoop stretch is decoupled)."""
    hoop = hoop_strain(grad_du)
    if hoop is not None:
        return with_hoop(midpoint_gradient(in_plane(grad_du)), hoop / (1 + 0.5 * hoop))
    g00, g01, g10, g11 = matrix_parts(grad_du)
    a, b, c, d = 1 + 0.5 * g00, 0.5 * g01, 0.5 * g10, 1 + 0.5 * g11
    det = a * d - b * c
    inv = jnp.stack([jnp.stack([d, -b], -1), jnp.stack([-c, a], -1)], -2) / det[..., None, None]
    return matmul2(grad_du, inv)


def matmul2(a, b):
    """Batched 2 x 2 matrix product (..., 2, 2) x (..., 2, 2), written out: elementwise, so it fuses
    with its neighbours (a batched dot of 2 x 2 blocks is a kernel launch of its own)."""
    a00, a01, a10, a11 = matrix_parts(a)
    b00, b01, b10, b11 = matrix_parts(b)
    return jnp.stack([jnp.stack([a00 * b00 + a01 * b10, a00 * b01 + a01 * b11], -1),
                      jnp.stack([a10 * b00 + a11 * b10, a10 * b01 + a11 * b11], -1)], -2)


def jaumann_rotation(sigma, grad_du):
    """Objective correction W sigma - sigma W for the spin increment W of one step; (4,) -> (4,)
    (an axisymmetric gradient spins in its plane only)."""
    _, g01, g10, _ = matrix_parts(in_plane(grad_du))
    omega = 0.5 * (g01 - g10)
    sxx, syy, sxy, _ = parts(sigma)
    return jnp.stack([2 * omega * sxy, -2 * omega * sxy, omega * (syy - sxx), jnp.zeros_like(omega)])


def as_tensor(sigma):
    """(..., 4) stored stress -> (..., 2, 2) in-plane tensor."""
    sxx, syy, sxy, _ = parts(sigma)
    return jnp.stack([jnp.stack([sxx, sxy], -1), jnp.stack([sxy, syy], -1)], -2)
