"""Making states: the series recipes A, A0, B, C, D, Z (§III), quasistatic compression, pressure cycles,
releasing sliding contacts, and regular lattices with known answers.

May import: ``beadpack.core``, ``beadpack.engine``, ``beadpack.io``, ``beadpack.structure``.
"""
