"""Boundary conditions behind one seam: the hooks of a contribution (`jmpm.boundary.base`, `jmpm.Boundary`),
the rigid footings, one contribution (`jmpm.boundary.footing`), rigid bodies in contact with the
material points (`jmpm.boundary.rigid_body`), and the contributions of a scene in
the order the steps ask them (`jmpm.boundary.contributions`)."""
