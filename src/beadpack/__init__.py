"""beadpack: the computational laboratory of granular elasticity.

Frictional Hertz–Mindlin bead packings in a stress-controlled periodic cell,
their microstructure, and their exact elastic moduli from the contact stiffness
matrix, after Agnolin & Roux, *Internal states of model isotropic granular
packings III: elastic properties*, Phys. Rev. E 76, 061304 (2007).

The pipeline in a few names (``import beadpack as bp``)::

    p = bp.prepare("A", n=500, seed=1)      # a new state (series A, 10 kPa)
    bp.compress(p, 100e3)                   # advances p in place; returns a report
    rec = bp.analyse(p)                     # microstructure record (dict)
    res = bp.moduli(p)                      # ModuliResult: B, G, C, S, every estimate

Steps that make a state return a new :class:`Packing`; steps that advance one change it in place
and return a report. Nothing else of the package is needed for ordinary use; the stages are
``beadpack.core``, ``engine``, ``io``, ``structure``, ``protocols``, ``elastic``, ``experiments``
and ``study``.
"""

from beadpack.core.errors import BeadpackError, NotEquilibrated, ParameterError, StateFileError
from beadpack.core.material import DEFAULT_DIAMETER, GLASS, Material
from beadpack.core.units import parse_pressure
from beadpack.core.version import __version__
from beadpack.elastic.estimates import estimates
from beadpack.elastic.moduli import ModuliResult, moduli
from beadpack.elastic.options import SolverOptions, StiffnessModel
from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.dynamics import Simulation
from beadpack.engine.equilibrium import EquilibriumCriteria, equilibrium_report
from beadpack.engine.network import ContactNetwork
from beadpack.engine.state import Contacts, Packing
from beadpack.experiments.triaxial import triaxial_test as triaxial
from beadpack.io.convert import export_packing as export
from beadpack.io.hdf5 import load_packing as load
from beadpack.io.hdf5 import save_packing as save
from beadpack.io.lammps import import_lammps_data as import_lammps
from beadpack.protocols.compression import compress_to as compress
from beadpack.protocols.cycle import run_cycle as cycle
from beadpack.protocols.series import SERIES, PrepareOptions, prepare
from beadpack.structure.microstructure import analyse
from beadpack.study.runner import run_campaign
from beadpack.study.spec import load_spec

__all__ = [
    "DEFAULT_DIAMETER",
    "GLASS",
    "SERIES",
    "BeadpackError",
    "CellControl",
    "ContactLaw",
    "ContactNetwork",
    "Contacts",
    "EquilibriumCriteria",
    "Material",
    "ModuliResult",
    "NotEquilibrated",
    "Packing",
    "PrepareOptions",
    "ParameterError",
    "Simulation",
    "SolverOptions",
    "StateFileError",
    "StiffnessModel",
    "__version__",
    "analyse",
    "compress",
    "cycle",
    "equilibrium_report",
    "estimates",
    "export",
    "import_lammps",
    "load",
    "load_spec",
    "moduli",
    "parse_pressure",
    "prepare",
    "run_campaign",
    "save",
    "triaxial",
]
