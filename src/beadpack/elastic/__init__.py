"""Elastic moduli of a state: stiffness assembly, null space, linear solvers (CHOLMOD, AMG, CG), the
moduli and their corrections, the estimates (effective medium, Voigt, Reuss, LRJ, g_a) and the spectrum.

Modules: ``options`` (StiffnessModel, SolverOptions), ``stiffness`` (G and 𝒦, eqs. 6–9),
``assembly`` (K, eq. 14), ``geometric`` (K⁽²⁾, App. B), ``nullspace``, ``solvers`` (and
``amg``), ``moduli`` (the entry point), ``corrections`` (App. A), ``tensors``, ``spectrum``;
the estimates: ``estimates`` (statistics and every estimate of a state), ``effective_medium``
(eqs. 23–24), ``voigt`` (eq. 26, D6–D8), ``reuss`` (eq. 27, D14), ``lrj`` (App. E).

May import: ``beadpack.core``, ``beadpack.engine``, ``beadpack.structure``.
"""

from beadpack.core.jit_cache import install as _stamp_kernel_cache

# before any kernel of this stage loads from numba's cache: an edit of any kernel module invalidates them all
_stamp_kernel_cache()
