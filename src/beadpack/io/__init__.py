"""State files and interop: versioned HDF5 states, LAMMPS data files, GSD, VTK, atomic writes, and
the one validator every reader applies to a loaded state.

May import: ``beadpack.core``, ``beadpack.engine``.
"""
