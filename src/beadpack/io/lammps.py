"""TODO docstring (io)."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from beadpack.core.errors import ParameterError, StateFileError
from beadpack.core.material import GLASS, Material
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.state import Packing
from beadpack.io.atomic import PathLike, atomic_write_text

# ---------------------------------------------------------------------------
# LAMMPS data files
# ---------------------------------------------------------------------------

# factors from LAMMPS units to SI: length, mass density, velocity (rad/s is common)
_LAMMPS_UNITS = {
    "si": (1.0, 1.0, 1.0),
    "cgs": (1e-2, 1e3, 1e-2),
}


def _units_factors(units: str) -> tuple[float, float, float]:
    try:
        return _LAMMPS_UNITS[units]
    except KeyError:
        raise ParameterError(f"units = {units!r} is not supported; allowed: {sorted(_LAMMPS_UNITS)}") from None


def _fmt_block(cols: Sequence[np.ndarray], int_cols: int) -> str:
    """Rows of ``int_cols`` integer columns then float columns at repr precision."""
    fmt = " ".join(["%d"] * int_cols + ["%.17g"] * (len(cols) - int_cols))
    table = np.column_stack([np.asarray(c, dtype=object) for c in cols]) if cols else np.zeros((0, 0))
    lines = [fmt % tuple(row) for row in table]
    return "\n".join(lines)


def export_lammps_data(packing: Packing, path: PathLike, *, units: str = "si", velocities: bool = True) -> Path:
    """Write a LAMMPS data file: ``atom_style sphere``, orthogonal periodic box ``0..L``.

    Atoms: ``atom-ID atom-type diameter density x y z`` (density is the mass
    density of the beads); Velocities: ``atom-ID vx vy vz wx wy wz``.  Atom IDs
    are grain index + 1.  Velocities are the grains' velocities relative to the
    affine flow of the cell (the full velocities when the cell is at rest).
    Numbers are written with 17 significant digits, so positions, radii and
    velocities read back exactly in SI units.  Returns the path.
    """
    from beadpack.core.version import __version__

    fl, fr, fv = _units_factors(units)
    n = packing.n
    L = packing.L / fl
    ids = np.arange(1, n + 1)
    mat, law = packing.material, packing.law
    header = (
        f"LAMMPS data file written by beadpack {__version__} (units {units}, atom_style sphere): "
        f"n = {n}, phi = {packing.phi:.6f}, E = {mat.E:g} Pa, nu = {mat.nu:g}, rho = {mat.rho:g} kg/m^3, "
        f"mu = {law.mu:g}, zeta = {law.zeta:g}, seed = {packing.seed}, step = {packing.step}"
    )
    parts = [
        header,
        "",
        f"{n} atoms",
        "1 atom types",
        "",
        f"0 {L[0]:.17g} xlo xhi",
        f"0 {L[1]:.17g} ylo yhi",
        f"0 {L[2]:.17g} zlo zhi",
        "",
        "Atoms # sphere",
        "",
        _fmt_block(
            [ids, np.ones(n, np.int64), 2.0 * packing.radius / fl, np.full(n, mat.rho / fr), *(packing.pos / fl).T],
            2,
        ),
    ]
    if velocities:
        vel = np.zeros((n, 3)) if packing.vel is None else packing.vel / fv
        omega = np.zeros((n, 3)) if packing.omega is None else packing.omega
        parts += ["", "Velocities", "", _fmt_block([ids, *vel.T, *omega.T], 1)]
    text = "\n".join(parts) + "\n"
    return atomic_write_text(path, text)


_SECTION_WORDS = (
    "Atoms", "Velocities", "Masses", "Ellipsoids", "Lines", "Triangles", "Bodies", "Bonds", "Angles",
    "Dihedrals", "Impropers", "Pair Coeffs", "PairIJ Coeffs", "Bond Coeffs", "Angle Coeffs",
    "Dihedral Coeffs", "Improper Coeffs", "BondBond Coeffs", "BondAngle Coeffs", "MiddleBondTorsion Coeffs",
    "EndBondTorsion Coeffs", "AngleTorsion Coeffs", "AngleAngleTorsion Coeffs", "BondBond13 Coeffs",
    "AngleAngle Coeffs", "Atom Type Labels", "Bond Type Labels", "Angle Type Labels",
    "Dihedral Type Labels", "Improper Type Labels",
)  # fmt: skip


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _parse_lammps_data(path: Path) -> tuple[dict, dict[str, tuple[str, list[str]]]]:
    """Split a data file into header values and sections ``name -> (style hint, lines)``."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise StateFileError(f"LAMMPS data file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise StateFileError(f"cannot read LAMMPS data file {path}: {exc}") from exc
    lines = text.splitlines()
    if not lines:
        raise StateFileError(f"{path} is empty, not a LAMMPS data file")
    header: dict[str, list[str]] = {}
    sections: dict[str, tuple[str, list[str]]] = {}
    current: str | None = None
    for lineno, raw in enumerate(lines[1:], start=2):  # the first line is always a comment
        body, _, comment = raw.partition("#")
        body = body.strip()
        if not body:
            continue
        toks = body.split()
        if current is None and _is_number(toks[0]):
            # header line: numbers followed by a keyword
            k = next((idx for idx, t in enumerate(toks) if not _is_number(t)), len(toks))
            if k == len(toks):
                raise StateFileError(f"{path}:{lineno}: header line {raw.strip()!r} has no keyword")
            header[" ".join(toks[k:])] = toks[:k]
            continue
        if not _is_number(toks[0]):
            name = " ".join(toks)
            if name not in _SECTION_WORDS:
                raise StateFileError(f"{path}:{lineno}: unknown line {raw.strip()!r} (not a LAMMPS data file?)")
            if name in sections:
                raise StateFileError(f"{path}:{lineno}: section {name!r} appears twice")
            current = name
            sections[name] = (comment.strip(), [])
            continue
        sections[current][1].append(body)
    return header, sections


def _table(path: Path, section: str, rows: list[str], ncols: tuple[int, ...]) -> np.ndarray:
    if not rows:
        raise StateFileError(f"{path}: section {section!r} is empty")
    toks = [r.split() for r in rows]
    widths = {len(t) for t in toks}
    if len(widths) != 1 or widths.pop() not in ncols:
        bad = next((r for r, t in zip(rows, toks, strict=True) if len(t) not in ncols), rows[0] if rows else "")
        raise StateFileError(
            f"{path}: section {section!r} must have {' or '.join(map(str, ncols))} columns per line; "
            f"found the line {bad!r}"
        )
    try:
        return np.array(toks, dtype=str)
    except ValueError as exc:  # pragma: no cover - dtype=str never fails
        raise StateFileError(f"{path}: section {section!r}: {exc}") from exc


def import_lammps_data(
    path: PathLike,
    *,
    material: Material | None = None,
    law: ContactLaw | None = None,
    units: str = "si",
    skin: float = 0.0,
    seed: int = 0,
) -> Packing:
    """Read a LAMMPS data file (``atom_style sphere``, orthogonal periodic box) into a :class:`Packing`.

    Atoms may come in any order (they are sorted by atom ID); the Velocities
    section is optional; the box may start anywhere (positions are shifted
    and wrapped into ``[0, L)``).  ``material`` defaults to glass with the
    density read from the file; if a material is given and the file's density
    differs, a warning is issued and the material wins.  The Verlet list is
    built with ``skin`` and the tangential history starts at zero (data files
    carry none).  Tilted (triclinic) boxes and other atom styles are refused
    with a :class:`~beadpack.errors.StateFileError`.
    """
    from beadpack.engine.neighbours import build_pairs

    path = Path(path)
    fl, fr, fv = _units_factors(units)
    header, sections = _parse_lammps_data(path)
    tilt = header.get("xy xz yz")
    if tilt is not None and any(float(t) != 0.0 for t in tilt):
        raise StateFileError(
            f"{path}: the box is triclinic (tilt factors xy xz yz = {' '.join(tilt)}); "
            "beadpack supports only orthogonal boxes"
        )
    for key in ("avec", "bvec", "cvec", "abc origin"):
        if key in header:
            raise StateFileError(f"{path}: general triclinic box ({key!r}); beadpack supports only orthogonal boxes")
    lo, hi = np.zeros(3), np.zeros(3)
    for ax, key in enumerate(("xlo xhi", "ylo yhi", "zlo zhi")):
        if key not in header or len(header[key]) != 2:
            raise StateFileError(f"{path}: header line '{key}' is missing or malformed")
        lo[ax], hi[ax] = (float(t) for t in header[key])
    L = (hi - lo) * fl
    if np.any(~np.isfinite(L)) or np.any(L <= 0.0):
        raise StateFileError(f"{path}: box lengths {L.tolist()} must be positive")
    if "Atoms" not in sections:
        raise StateFileError(f"{path}: no Atoms section")
    style, rows = sections["Atoms"]
    if style and style.split()[0] != "sphere":
        raise StateFileError(f"{path}: atom style {style.split()[0]!r} is not supported; only 'sphere' is")
    if "Ellipsoids" in sections or "Lines" in sections or "Triangles" in sections or "Bodies" in sections:
        raise StateFileError(f"{path}: non-spherical particles are not supported; atom style must be 'sphere'")
    n_decl = int(header["atoms"][0]) if "atoms" in header else None
    if n_decl is not None and n_decl != len(rows):
        raise StateFileError(f"{path}: header declares {n_decl} atoms but the Atoms section has {len(rows)} lines")
    if len(rows) < 2:
        raise ParameterError(f"n = {len(rows)} grains in {path} is outside the allowed range [2, inf]")
    tab = _table(path, "Atoms", rows, (7, 10))  # optional image flags ix iy iz
    try:
        ids = tab[:, 0].astype(np.int64)
        diameter = tab[:, 2].astype(np.float64)
        density = tab[:, 3].astype(np.float64)
        xyz = tab[:, 4:7].astype(np.float64)
    except ValueError as exc:
        raise StateFileError(f"{path}: bad number in the Atoms section ({exc})") from None
    if np.unique(ids).size != ids.size:
        raise StateFileError(f"{path}: duplicate atom IDs in the Atoms section")
    order = np.argsort(ids, kind="stable")
    ids, diameter, density, xyz = ids[order], diameter[order], density[order], xyz[order]
    if np.any(~(diameter > 0.0)) or np.any(~(density > 0.0)):
        raise StateFileError(
            f"{path}: every atom needs a positive diameter and density (atom_style sphere with finite spheres)"
        )
    rho_file = density * fr
    if material is None:
        if np.ptp(rho_file) > 1e-12 * rho_file.max():
            raise StateFileError(
                f"{path}: atom densities range over [{rho_file.min():g}, {rho_file.max():g}] kg/m^3; "
                "beadpack needs one material: pass material= to override"
            )
        material = Material(E=GLASS.E, nu=GLASS.nu, rho=float(rho_file[0]))
    elif np.any(np.abs(rho_file - material.rho) > 1e-12 * material.rho):
        warnings.warn(
            f"{path}: densities in the file ({rho_file.min():g}..{rho_file.max():g} kg/m^3) differ from "
            f"material.rho = {material.rho:g}; the material's density is used",
            stacklevel=2,
        )
    pos = (xyz - lo) * fl
    pos = np.mod(pos, L)
    pos = np.where(pos >= L, pos - L, pos)  # np.mod of a tiny negative number can round up to L
    vel = np.zeros_like(pos)
    omega = np.zeros_like(pos)
    if "Velocities" in sections:
        vrows = sections["Velocities"][1]
        vt = _table(path, "Velocities", vrows, (7,))
        try:
            vid = vt[:, 0].astype(np.int64)
            vv = vt[:, 1:].astype(np.float64)
        except ValueError as exc:
            raise StateFileError(f"{path}: bad number in the Velocities section ({exc})") from None
        where = np.searchsorted(ids, vid)
        where = np.clip(where, 0, ids.size - 1)
        if np.any(ids[where] != vid) or np.unique(vid).size != vid.size:
            raise StateFileError(f"{path}: the Velocities section names atom IDs absent from Atoms, or repeats one")
        vel[where] = vv[:, :3] * fv
        omega[where] = vv[:, 3:]
    p = Packing(
        pos=pos,
        radius=0.5 * diameter * fl,
        L=L,
        vel=vel,
        omega=omega,
        material=material,
        law=ContactLaw() if law is None else law,
        seed=seed,
        meta={"imported_from": str(path), "lammps_units": units},
    )
    try:
        p.pair_i, p.pair_j = build_pairs(p.pos, p.radius, p.L, float(skin))
    except ValueError as exc:
        raise StateFileError(f"{path}: {exc}") from None
    m = p.pair_i.shape[0]
    p.tangential = np.zeros((m, 3))
    b = p.branch_vectors(p.pair_i.astype(np.int64), p.pair_j.astype(np.int64))
    p.h_prev = p.radius[p.pair_i] + p.radius[p.pair_j] - np.linalg.norm(b, axis=1)
    p.nbr_pos = p.pos.copy()
    p.nbr_L = p.L.copy()
    p.skin = float(skin)
    return p
