"""Making states: the series recipes A, A0, B, C, D, Z (§III), quasistatic compression, pressure cycles,
releasing sliding contacts, and regular lattices with known answers.

Return convention (docs/protocols.md): make steps (``granular_gas``, ``compress_gas``, ``prepare``,
``simple_cubic``, ``fcc``, ``relaxed_random``, ``add_tangential_self_stress``) return a new ``Packing`` and
leave their arguments unchanged; advance steps (``equilibrate``, ``creep``, ``jam``, ``compress_to``, ``vibrate``,
``release_sliding``, ``unload_sliding``, ``run_cycle`` level by level) change the ``Packing`` they are given
in place and return a ``StageReport`` (``set_friction`` returns None); every stage's report is also
appended to ``packing.meta["stages"]`` and logged at INFO.

May import: ``beadpack.core``, ``beadpack.engine``, ``beadpack.io``, ``beadpack.structure``.
"""
