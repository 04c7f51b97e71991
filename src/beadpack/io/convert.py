"""One entry point per direction for the command line: :func:`export_packing` writes a packing in
any of :data:`EXPORT_FORMATS` (refusing to overwrite without ``force``, and always refusing to
write onto the state's own source file), :func:`load_any` reads an HDF5 state or a LAMMPS data file.
Both go through :func:`~beadpack.io.validate.validate_state`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from beadpack.core.errors import ParameterError
from beadpack.engine.state import Packing
from beadpack.io.atomic import PathLike
from beadpack.io.gsd import export_gsd
from beadpack.io.hdf5 import _require_h5py, load_packing, save_packing
from beadpack.io.lammps import export_lammps_data, import_lammps_data
from beadpack.io.validate import prepare_export
from beadpack.io.vtk import export_vtk

#: formats accepted by :func:`export_packing`
EXPORT_FORMATS = ("hdf5", "lammps-data", "gsd", "vtk")


def export_packing(
    packing: Packing, path: PathLike, fmt: str, *, force: bool = False, source: PathLike | None = None
) -> list[Path]:
    """Export ``packing`` in one of :data:`EXPORT_FORMATS`; returns the files written.

    Before any work: ``fmt`` is known, every output file's folder exists and is writable, an
    existing output is replaced only with ``force``, no output is the ``source`` file the state
    was loaded from (not even with ``force``), and the packing passes
    :func:`~beadpack.io.validate.validate_state`.  ``vtk`` writes ``<path>_grains.vtk`` and
    ``<path>_contacts.vtk``.
    """
    try:
        if fmt == "hdf5":
            packing = prepare_export(packing, [path], force=force, source=source)
            return [save_packing(packing, path)]
        if fmt == "lammps-data":
            return [export_lammps_data(packing, path, force=force, source=source)]
        if fmt == "gsd":
            return [export_gsd(packing, path, force=force, source=source)]
        if fmt == "vtk":
            return list(export_vtk(packing, path, force=force, source=source))
    except OSError as exc:  # disk full, permission lost mid-write: the target is untouched (atomic writes)
        raise ParameterError(f"output = {os.fspath(path)} cannot be written: {exc.strerror or exc}") from None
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
