"""Elastic moduli of a state: stiffness assembly, null space, linear solvers (CHOLMOD, AMG, CG), the
moduli and their corrections, the estimates (effective medium, Voigt, Reuss, LRJ, g_a) and the spectrum.

May import: ``beadpack.core``, ``beadpack.engine``, ``beadpack.structure``.
"""
