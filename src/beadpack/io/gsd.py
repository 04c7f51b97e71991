"""GSD export for OVITO (:func:`export_gsd`, HOOMD schema, contacts as bonds with their forces) and
the net elastic contact force on each grain that the GSD and VTK files show (:func:`net_contact_force`).
Needs the optional ``gsd`` package (``pip install 'beadpack[export]'``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from beadpack.core.errors import ParameterError
from beadpack.engine.geometry import net_force_torque
from beadpack.engine.state import Packing
from beadpack.io.atomic import PathLike, atomic_write
from beadpack.io.validate import check_export_targets, validate_state

# ---------------------------------------------------------------------------
# visualisation exports
# ---------------------------------------------------------------------------


def net_contact_force(packing: Packing) -> np.ndarray:
    """Resultant elastic contact force on each grain, (n, 3): the force part of
    :func:`beadpack.engine.geometry.net_force_torque` (j receives ``N n + T``, i its opposite)."""
    return net_force_torque(packing.contacts(), packing.n)[0]


def _require_gsd():
    try:
        import gsd.hoomd
    except ImportError:
        # ParameterError, as for the other optional extras (solver = 'cholmod' without scikit-sparse)
        raise ParameterError(
            "format = 'gsd' needs the 'gsd' package, which is not installed: "
            "pip install 'beadpack[export]'  (or pip install gsd)"
        ) from None
    return gsd.hoomd


def _gsd_frame(packing: Packing, length_unit: float):
    hoomd = _require_gsd()
    c = packing.contacts()
    n = packing.n
    s = 1.0 / length_unit
    fr = hoomd.Frame()
    fr.configuration.step = int(packing.step)
    fr.configuration.dimensions = 3
    fr.configuration.box = [*(packing.L * s), 0.0, 0.0, 0.0]
    fr.particles.N = n
    fr.particles.types = ["bead"]
    fr.particles.typeid = np.zeros(n, np.uint32)
    # HOOMD boxes are centred on the origin
    fr.particles.position = (packing.pos - 0.5 * packing.L) * s
    fr.particles.diameter = 2.0 * packing.radius * s
    fr.particles.mass = packing.mass
    fr.particles.moment_inertia = np.repeat(packing.inertia[:, None], 3, axis=1) * s**2
    fr.particles.velocity = packing.vel * s
    fr.bonds.N = len(c)
    fr.bonds.types = ["contact"]
    fr.bonds.typeid = np.zeros(len(c), np.uint32)
    fr.bonds.group = np.column_stack([c.i, c.j]).astype(np.uint32).reshape(-1, 2)
    # OVITO reads log/particles/* and log/bonds/* as particle and bond properties
    fr.log["particles/force"] = net_contact_force(packing)
    fr.log["particles/omega"] = np.asarray(packing.omega, dtype=np.float64)
    fr.log["particles/radius"] = packing.radius * s
    fr.log["bonds/normal_force"] = c.N
    fr.log["bonds/force"] = c.force
    fr.log["bonds/tangential_force"] = c.T
    fr.log["bonds/overlap"] = c.overlap * s
    fr.log["bonds/normal"] = c.normal
    fr.log["beadpack/phi"] = np.array([packing.phi])
    fr.log["beadpack/stress"] = packing.stress().reshape(9)
    fr.log["beadpack/time"] = np.array([packing.time])
    fr.log["beadpack/length_unit"] = np.array([length_unit])
    return fr


def export_gsd(
    packing: Packing | Sequence[Packing],
    path: PathLike,
    *,
    length_unit: float = 1.0,
    force: bool = False,
    source: PathLike | None = None,
) -> Path:
    """Write a GSD file (HOOMD schema) for OVITO: one frame per packing.

    Particles: ``position`` (box centred on the origin, HOOMD's convention),
    ``diameter``, ``mass``, ``moment_inertia``, ``velocity``; the box is
    ``[Lx, Ly, Lz, 0, 0, 0]``.  Contacts are bonds (type ``contact``) whose
    forces are in the log chunks ``bonds/normal_force`` (N), ``bonds/force``
    (N n + T, exerted by the first grain of the bond on the second),
    ``bonds/tangential_force``, ``bonds/overlap`` and ``bonds/normal``; the
    grains' net contact force and spin are ``particles/force`` and
    ``particles/omega``.  Lengths are divided by ``length_unit`` (1 = metres;
    pass the mean diameter to write in diameters).  Needs ``gsd``
    (``pip install 'beadpack[export]'``); without it a :class:`~beadpack.core.errors.ParameterError`
    says so.  An existing ``path`` is replaced only with ``force``, never when it is the ``source``
    file; every packing is checked before anything is written.
    """
    from beadpack.core.validate import check_range

    check_range("length_unit", length_unit, 0.0, math.inf, low_open=True)
    packings = [packing] if isinstance(packing, Packing) else list(packing)
    if not packings:
        raise ParameterError("packing = [] is empty: export_gsd needs at least one Packing")
    hoomd = _require_gsd()
    check_export_targets([path], force=force, source=source)
    packings = [validate_state(p, f"packing {k} to write to {path}") for k, p in enumerate(packings)]
    frames = [_gsd_frame(p, length_unit) for p in packings]

    def writer(tmp: Path) -> None:
        with hoomd.open(name=str(tmp), mode="w") as traj:
            for fr in frames:
                traj.append(fr)

    return atomic_write(path, writer)
