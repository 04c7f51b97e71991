"""The simulated physics: the Hertz–Mindlin contact law, the periodic cell, neighbour lists, MD, the
contact network (contacts, rattlers, backbone), equilibrium criteria and the enthalpy minimiser.

Engine steps that run a state (``Simulation.run``/``relax``, ``minimize_enthalpy``) change the
``Packing`` they are given in place and return a report dataclass (``RunReport``, ``MinimizeReport``);
``equilibrium_report``, ``ContactNetwork.of``, ``Packing.contacts`` and ``Packing.stress`` only read it.
The ``Simulation`` owns the integrator's state (``IntegratorState``, kept in ``Packing.integrator`` for
exact restarts). Kernels take typed records (``Grains``, ``PairList``, ``CellState``, ``Buffers``,
``ContactParams``, ``StepParams``).

May import: ``beadpack.core``.
"""

from beadpack.core.jit_cache import install as _stamp_kernel_cache

# before any kernel of this stage loads from numba's cache: an edit of any kernel module invalidates them all
_stamp_kernel_cache()
