"""Microstructure of a state: Φ, z, z*, x_k, z**, H, Z(α), force statistics, fabric, bond order (§III).

May import: ``beadpack.core``, ``beadpack.engine``.
"""
