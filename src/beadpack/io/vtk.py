"""Legacy VTK export for ParaView (:func:`export_vtk`): grains as points with their fields, the
contact network as lines to the nearest periodic image.  Written by hand (binary big-endian or
ASCII), so it needs no extra package.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from beadpack.engine.state import Packing
from beadpack.io.atomic import PathLike, atomic_write_bytes
from beadpack.io.gsd import net_contact_force
from beadpack.io.validate import prepare_export


def _vtk_array(arr: np.ndarray, binary: bool, dtype: str) -> bytes:
    arr = np.ascontiguousarray(arr)
    if binary:
        # legacy VTK binary data is big-endian
        return arr.astype(">" + dtype).tobytes() + b"\n"
    flat = arr.reshape(arr.shape[0], -1) if arr.ndim > 1 else arr.reshape(-1, 1)
    buf = io.BytesIO()
    np.savetxt(buf, flat, fmt="%d" if dtype.startswith("i") else "%.17g")
    return buf.getvalue()


def _vtk_polydata(title: str, points: np.ndarray, cells: str, conn: np.ndarray, point_data, cell_data, binary: bool):
    out = [b"# vtk DataFile Version 3.0\n", title[:255].encode() + b"\n", b"BINARY\n" if binary else b"ASCII\n"]
    out.append(b"DATASET POLYDATA\n")
    out.append(f"POINTS {points.shape[0]} double\n".encode())
    out.append(_vtk_array(points, binary, "f8"))
    ncell = conn.shape[0]
    out.append(f"{cells} {ncell} {conn.size}\n".encode())
    out.append(_vtk_array(conn, binary, "i4"))
    for kind, count, data in (("POINT_DATA", points.shape[0], point_data), ("CELL_DATA", ncell, cell_data)):
        if not data or count == 0:
            continue
        out.append(f"{kind} {count}\n".encode())
        for name, arr in data.items():
            arr = np.asarray(arr)
            if arr.ndim == 2:
                out.append(f"VECTORS {name} double\n".encode())
                out.append(_vtk_array(arr.astype(np.float64), binary, "f8"))
            elif arr.dtype.kind in "iu":
                out.append(f"SCALARS {name} int 1\nLOOKUP_TABLE default\n".encode())
                out.append(_vtk_array(arr.astype(np.int32), binary, "i4"))
            else:
                out.append(f"SCALARS {name} double 1\nLOOKUP_TABLE default\n".encode())
                out.append(_vtk_array(arr.astype(np.float64), binary, "f8"))
    return b"".join(out)


def vtk_paths(path_prefix: PathLike) -> tuple[Path, Path]:
    """The two files :func:`export_vtk` writes for ``path_prefix`` (a trailing ``.vtk`` is dropped)."""
    prefix = Path(path_prefix)
    if prefix.suffix == ".vtk":
        prefix = prefix.with_suffix("")
    return prefix.with_name(prefix.name + "_grains.vtk"), prefix.with_name(prefix.name + "_contacts.vtk")


def export_vtk(
    packing: Packing,
    path_prefix: PathLike,
    *,
    binary: bool = True,
    force: bool = False,
    source: PathLike | None = None,
) -> tuple[Path, Path]:
    """Write legacy VTK files for ParaView: ``<prefix>_grains.vtk`` and ``<prefix>_contacts.vtk``.

    Grains: POLYDATA points (one VERTEX each) with point data ``radius``,
    ``id``, ``velocity``, ``omega`` and ``force`` (net contact force); show them
    as spheres with the *Point Gaussian* representation scaled by ``radius``,
    or a Glyph filter.  Contacts: one LINE per contact from the centre of i to
    the nearest periodic image of j (so lines never span the cell), with cell
    data ``normal_force``, ``tangential_force`` (|T|), ``overlap`` and the
    vector ``force``.  ``binary`` selects legacy binary (big-endian) or ASCII.
    Needs no extra package.  Existing files are replaced only with ``force``, never the
    ``source`` file; the packing is checked before anything is written.  Returns both paths.
    """
    from beadpack.core.version import __version__

    grains_path, contacts_path = vtk_paths(path_prefix)
    packing = prepare_export(packing, [grains_path, contacts_path], force=force, source=source)
    n = packing.n
    c = packing.contacts()
    m = len(c)
    title = f"beadpack {__version__} packing n={n} phi={packing.phi:.6f} step={packing.step} (SI units)"
    verts = np.column_stack([np.ones(n, np.int64), np.arange(n)])
    grains = _vtk_polydata(
        title + " grains",
        packing.pos,
        "VERTICES",
        verts,
        {
            "radius": packing.radius,
            "id": np.arange(n, dtype=np.int64),
            "velocity": packing.vel,
            "omega": packing.omega,
            "force": net_contact_force(packing),
        },
        {},
        binary,
    )
    pts = np.empty((2 * m, 3))
    pts[0::2] = packing.pos[c.i]
    pts[1::2] = packing.pos[c.i] + c.branch
    lines = np.column_stack([np.full(m, 2, np.int64), 2 * np.arange(m), 2 * np.arange(m) + 1])
    contacts = _vtk_polydata(
        title + " contacts",
        pts,
        "LINES",
        lines,
        {},
        {
            "normal_force": c.N,
            "tangential_force": np.linalg.norm(c.T, axis=1) if m else np.zeros(0),
            "overlap": c.overlap,
            "grain_i": c.i.astype(np.int64),
            "grain_j": c.j.astype(np.int64),
            "force": c.force,
        },
        binary,
    )
    atomic_write_bytes(grains_path, grains)
    atomic_write_bytes(contacts_path, contacts)
    return grains_path, contacts_path
