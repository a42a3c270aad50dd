"""Run files: HDF5 results with their scene, parameters and units, checkpoints, VTK export
(written by `jmpm.io.hdf5`); a run as an xarray Dataset or a pandas DataFrame (`jmpm.io.tables`)."""

from jmpm.io.hdf5 import export_vtk, load, save
from jmpm.io.tables import to_dataframe, to_xarray

__all__ = ["export_vtk", "load", "save", "to_dataframe", "to_xarray"]
