"""beadpack: the computational laboratory of granular elasticity.

Frictional Hertz–Mindlin bead packings in a stress-controlled periodic cell,
their microstructure, and their exact elastic moduli from the contact stiffness
matrix, after Agnolin & Roux, *Internal states of model isotropic granular
packings III: elastic properties*, Phys. Rev. E 76, 061304 (2007).
"""

from beadpack.core.material import GLASS, Material
from beadpack.core.version import __version__
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.state import Contacts, Packing

__all__ = ["ContactLaw", "Contacts", "GLASS", "Material", "Packing", "__version__"]
