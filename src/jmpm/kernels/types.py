"""Shape aliases for reading signatures (jaxtyping style, without the dependency): the string is
the array's shape in the package's location suffixes (n_p particles, n_nodes grid nodes, n_cells
cells, K a point's nodes: 9 with GIMP, whose domain reaches the 3 x 3 nodes around it, 4 with linear
shape functions); they are annotations only, nothing checks them at run time."""

from typing import Annotated

import jax

ParticleScalar = Annotated[jax.Array, "n_p"]
ParticleVector = Annotated[jax.Array, "n_p 2"]
ParticleStress = Annotated[jax.Array, "n_p 4"]  # effective stress (xx, yy, xy, zz) [kPa], tension positive
ParticleGradient = Annotated[jax.Array, "n_p 2 2"]  # d(.)_i / d x_j
ParticleNodes = Annotated[jax.Array, "n_p K"]  # int32 node indices, or shape-function values per node
ParticleNodeGradients = Annotated[jax.Array, "n_p K 2"]
NodeScalar = Annotated[jax.Array, "n_nodes"]
NodeVector = Annotated[jax.Array, "n_nodes 2"]
CellScalar = Annotated[jax.Array, "n_cells"]

__all__ = ["ParticleScalar", "ParticleVector", "ParticleStress", "ParticleGradient", "ParticleNodes",
           "ParticleNodeGradients", "NodeScalar", "NodeVector", "CellScalar"]
