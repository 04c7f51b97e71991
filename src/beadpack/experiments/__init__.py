"""Numerical experiments on a state: small-strain triaxial tests (§VII) and DEM strain probes.

May import: ``beadpack.core``, ``beadpack.engine``, ``beadpack.io``, ``beadpack.structure``,
``beadpack.protocols``, ``beadpack.elastic``.
"""
