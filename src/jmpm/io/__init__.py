"""Run files: HDF5 results with their scene, parameters and units, checkpoints, VTK export
(written by `jmpm.io.hdf5`)."""

from jmpm.io.hdf5 import export_vtk, load, save

__all__ = ["export_vtk", "load", "save"]
