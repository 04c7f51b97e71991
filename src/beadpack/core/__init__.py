"""Foundations shared by every stage: errors, input validation, units, materials, JSON records.

May import: the standard library, numpy and numba only; nothing else of beadpack.
"""
