"""TODO docstring (io)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from beadpack.core.errors import ParameterError
from beadpack.engine.state import Packing
from beadpack.io.atomic import PathLike
from beadpack.io.gsd import export_gsd
from beadpack.io.hdf5 import _require_h5py, load_packing, save_packing
from beadpack.io.lammps import export_lammps_data, import_lammps_data
from beadpack.io.vtk import export_vtk

# ---------------------------------------------------------------------------
# dispatch for the command line
# ---------------------------------------------------------------------------

#: formats accepted by :func:`export_packing`
EXPORT_FORMATS = ("hdf5", "lammps-data", "gsd", "vtk")


def export_packing(packing: Packing, path: PathLike, fmt: str) -> list[Path]:
    """Export ``packing`` in one of :data:`EXPORT_FORMATS`; returns the files written."""
    if fmt == "hdf5":
        return [save_packing(packing, path)]
    if fmt == "lammps-data":
        return [export_lammps_data(packing, path)]
    if fmt == "gsd":
        return [export_gsd(packing, path)]
    if fmt == "vtk":
        return list(export_vtk(packing, path))
    raise ParameterError(f"format = {fmt!r} is not supported; allowed: {', '.join(EXPORT_FORMATS)}")


def load_any(path: PathLike, **lammps_options: Any) -> Packing:
    """Load a beadpack HDF5 state, or import a LAMMPS data file (anything that is not HDF5)."""
    path = Path(path)
    h5py = _require_h5py()
    if path.is_file() and h5py.is_hdf5(path):
        return load_packing(path)
    if path.suffix in (".h5", ".hdf5"):
        return load_packing(path)  # raises a clear StateFileError
    return import_lammps_data(path, **lammps_options)
