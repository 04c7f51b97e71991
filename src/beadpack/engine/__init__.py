"""The simulated physics: the Hertz–Mindlin contact law, the periodic cell, neighbour lists, MD, the
contact network (contacts, rattlers, backbone), equilibrium criteria and the enthalpy minimiser.

May import: ``beadpack.core``.
"""
