"""Boundary conditions that carry state of their own: rigid footings (`jmpm.boundary.footing`)."""
