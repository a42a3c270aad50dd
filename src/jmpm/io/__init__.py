"""Run files: HDF5 results with their scene, parameters and units, checkpoints, VTK export
(written by `jmpm.io.hdf5`, read back as a `RunFile`); a run as an xarray Dataset or a pandas DataFrame (`jmpm.io.tables`)."""

from jmpm.io.hdf5 import RunFile, export_vtk, load, save
from jmpm.io.tables import to_dataframe, to_xarray

__all__ = ["RunFile", "export_vtk", "load", "save", "to_dataframe", "to_xarray"]
