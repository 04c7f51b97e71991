"""LAMMPS data files: :func:`export_lammps_data` writes ``atom_style sphere`` in an orthogonal periodic
box (``units si`` or ``cgs``), :func:`import_lammps_data` reads one back into a checked
:class:`~beadpack.engine.state.Packing`.  Every malformed or nonsensical file gives one
:class:`~beadpack.core.errors.StateFileError` line naming the file, the line and the token.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from beadpack.core.errors import BeadpackError, ParameterError, StateFileError
from beadpack.core.material import GLASS, Material
from beadpack.core.validate import check_grain_count, show
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.state import Packing
from beadpack.io.atomic import PathLike, atomic_write_text
from beadpack.io.validate import prepare_export, validate_state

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


def export_lammps_data(
    packing: Packing,
    path: PathLike,
    *,
    units: str = "si",
    velocities: bool = True,
    force: bool = False,
    source: PathLike | None = None,
) -> Path:
    """Write a LAMMPS data file: ``atom_style sphere``, orthogonal periodic box ``0..L``.

    Atoms: ``atom-ID atom-type diameter density x y z`` (density is the mass
    density of the beads); Velocities: ``atom-ID vx vy vz wx wy wz``.  Atom IDs
    are grain index + 1.  Velocities are the grains' velocities relative to the
    affine flow of the cell (the full velocities when the cell is at rest).
    Numbers are written with 17 significant digits, so positions, radii and
    velocities read back exactly in SI units.  An existing ``path`` is replaced only with
    ``force``, and never when it is the ``source`` file the state came from; the packing is
    checked (:func:`~beadpack.io.validate.validate_state`) before anything is written.  Returns the path.
    """
    from beadpack.core.version import __version__

    fl, fr, fv = _units_factors(units)
    packing = prepare_export(packing, [path], force=force, source=source)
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

_INT_TOKEN = re.compile(r"[+-]?[0-9]+")
_ATOM_COLUMNS = ("atom-ID", "atom-type", "diameter", "density", "x", "y", "z", "ix", "iy", "iz")
_VELOCITY_COLUMNS = ("atom-ID", "vx", "vy", "vz", "wx", "wy", "wz")
_INT_COLUMNS = {"atom-ID", "atom-type", "ix", "iy", "iz"}

#: a data-file line: (line number, text without its comment)
Row = tuple[int, str]


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise StateFileError(f"LAMMPS data file {path} does not exist") from None
    except IsADirectoryError:
        raise StateFileError(f"LAMMPS data file {path} is a folder, not a file") from None
    except OSError as exc:
        raise StateFileError(f"cannot read LAMMPS data file {path}: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise StateFileError(
            f"{path}:{line}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
            "a LAMMPS data file is plain text"
        ) from None


def _parse_lammps_data(path: Path) -> tuple[dict[str, tuple[int, list[str]]], dict[str, tuple[int, str, list[Row]]]]:
    """Split a data file into header values ``keyword -> (line, numbers)`` and sections
    ``name -> (line, style hint, rows)``."""
    text = _read_text(path)
    if not text.strip():
        raise StateFileError(f"{path} is empty, not a LAMMPS data file")
    header: dict[str, tuple[int, list[str]]] = {}
    sections: dict[str, tuple[int, str, list[Row]]] = {}
    current: str | None = None
    # split on newlines only: str.splitlines would also split on form feeds etc. and shift line numbers
    for lineno, raw in enumerate(text.split("\n")[1:], start=2):  # the first line is always a comment
        body, _, comment = raw.partition("#")
        toks = body.split()
        if not toks:
            continue
        if current is None and _is_number(toks[0]):
            # header line: numbers followed by a keyword
            k = next((idx for idx, t in enumerate(toks) if not _is_number(t)), len(toks))
            if k == len(toks):
                raise StateFileError(
                    f"{path}:{lineno}: a line of numbers, {show(body.strip())}, outside any section and with no "
                    "header keyword (is a section title such as 'Atoms' missing?)"
                )
            key = " ".join(toks[k:])
            if key in header:
                raise StateFileError(f"{path}:{lineno}: header keyword {key!r} appears twice (first on line "
                                     f"{header[key][0]})")  # fmt: skip
            header[key] = (lineno, toks[:k])
            continue
        if not _is_number(toks[0]):
            name = " ".join(toks)
            if name not in _SECTION_WORDS:
                raise StateFileError(f"{path}:{lineno}: unknown line {show(raw.strip())} (not a LAMMPS data file?)")
            if name in sections:
                raise StateFileError(f"{path}:{lineno}: section {name!r} appears twice")
            current = name
            sections[name] = (lineno, comment.strip(), [])
            continue
        sections[current][2].append((lineno, " ".join(toks)))
    return header, sections


def _header_int(path: Path, header: dict, key: str) -> int | None:
    """The integer of header line ``key`` (``64 atoms``), or None if the line is absent."""
    if key not in header:
        return None
    lineno, toks = header[key]
    if len(toks) != 1 or not _INT_TOKEN.fullmatch(toks[0]):
        raise StateFileError(f"{path}:{lineno}: header '{' '.join(toks)} {key}': the number of {key} must be "
                             "one whole number")  # fmt: skip
    return int(toks[0])


def _columns(path: Path, section: str, rows: list[Row], names: tuple[str, ...], widths: tuple[int, ...]) -> dict:
    """The columns of a section, by name: integer columns as int64, the others as float64."""
    if not rows:
        raise StateFileError(f"{path}: section {section!r} is empty")
    toks = [r.split() for _, r in rows]
    width = len(toks[0])
    for (lineno, r), t in zip(rows, toks, strict=True):
        if len(t) not in widths or len(t) != width:
            want = " or ".join(map(str, widths))
            raise StateFileError(
                f"{path}:{lineno}: {section} line {show(r)} has {len(t)} columns, expected {want} "
                "(the same on every line; truncated file?)"
            )
    table = np.array(toks, dtype=str)
    out = {}
    for c, name in enumerate(names[:width]):
        col = table[:, c]
        try:
            with np.errstate(over="ignore"):  # a number beyond float64's range becomes inf, refused later
                out[name] = col.astype(np.int64 if name in _INT_COLUMNS else np.float64)
            if name in _INT_COLUMNS and not all(_INT_TOKEN.fullmatch(t) for t in col):
                raise ValueError  # int() accepts '1_0' and non-ASCII digits; LAMMPS does not
        except (ValueError, OverflowError):
            k = _first_bad_token(col, name in _INT_COLUMNS)
            what = "an integer" if name in _INT_COLUMNS else "a number"
            raise StateFileError(
                f"{path}:{rows[k][0]}: {section}, {name} = {show(str(col[k]))} is not {what}"
            ) from None
    return out


def _first_bad_token(col: np.ndarray, integer: bool) -> int:
    for k, t in enumerate(col):
        t = str(t)
        if integer:
            if not _INT_TOKEN.fullmatch(t) or not -(2**63) <= int(t) < 2**63:
                return k
        elif not _is_number(t):
            return k
    return 0  # pragma: no cover - numpy and Python disagree on a token


def _check_column(path: Path, section: str, rows: list[Row], ids: np.ndarray, name: str, v: np.ndarray,
                  *, positive: bool = False) -> None:  # fmt: skip
    bad = ~np.isfinite(v) | (~(v > 0.0) if positive else False)
    if bad.any():
        k = int(np.argmax(bad))
        rule = "must be positive and finite" if positive else "is not finite"
        raise StateFileError(f"{path}:{rows[k][0]}: {section}, atom-ID {ids[k]}: {name} = {show(float(v[k]))} {rule}")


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

    Atoms may come in any order (they are sorted by atom ID); the Velocities section is optional
    but, if present, has one line per atom; the box may start anywhere (positions are shifted and
    wrapped into ``[0, L)``).  ``material`` defaults to glass with the density read from the file;
    if a material is given and the file's density differs, a warning is issued and the material
    wins.  The Verlet list is built with ``skin`` and the tangential history starts at zero (data
    files carry none).  Anything else (tilted boxes, other atom styles, a count that is not a
    whole number or too large for this machine, a missing or truncated section, a non-finite
    number, a non-positive diameter, density or box length, a box under 4 radii) is refused with
    one :class:`~beadpack.core.errors.StateFileError` line naming the file and line, and the
    state is then checked by :func:`~beadpack.io.validate.validate_state`.
    """
    from beadpack.core.validate import check_range
    from beadpack.engine.neighbours import build_pairs

    path = Path(path)
    fl, fr, fv = _units_factors(units)
    skin = check_range("skin", skin, 0.0)
    header, sections = _parse_lammps_data(path)
    if "xy xz yz" in header:
        lineno, tilt = header["xy xz yz"]
        if len(tilt) != 3 or any(float(t) != 0.0 for t in tilt):
            raise StateFileError(
                f"{path}:{lineno}: the box is triclinic (tilt factors xy xz yz = {' '.join(tilt)}); "
                "beadpack supports only orthogonal boxes"
            )
    for key in ("avec", "bvec", "cvec", "abc origin"):
        if key in header:
            raise StateFileError(f"{path}: general triclinic box ({key!r}); beadpack supports only orthogonal boxes")
    lo, L = np.zeros(3), np.zeros(3)
    for ax, key in enumerate(("xlo xhi", "ylo yhi", "zlo zhi")):
        if key not in header or len(header[key][1]) != 2:
            raise StateFileError(f"{path}: header line '{key}' is missing or malformed (two numbers, then {key})")
        lineno, (a, b) = header[key]
        lo[ax], hi = float(a), float(b)
        with np.errstate(over="ignore"):
            L[ax] = (hi - lo[ax]) * fl
        if not (math.isfinite(lo[ax]) and math.isfinite(hi) and math.isfinite(L[ax]) and L[ax] > 0.0):
            raise StateFileError(
                f"{path}:{lineno}: box {key} = {a} {b}: the box length {key[0]}hi - {key[0]}lo must be "
                "positive and finite"
            )
    if "Atoms" not in sections:
        raise StateFileError(f"{path}: no Atoms section (truncated file, or not a LAMMPS data file?)")
    _, style, rows = sections["Atoms"]
    if style and style.split()[0] != "sphere":
        raise StateFileError(f"{path}: atom style {style.split()[0]!r} is not supported; only 'sphere' is")
    if "Ellipsoids" in sections or "Lines" in sections or "Triangles" in sections or "Bodies" in sections:
        raise StateFileError(f"{path}: non-spherical particles are not supported; atom style must be 'sphere'")
    # the count bounds every allocation below, so it is checked first
    n_decl = _header_int(path, header, "atoms")
    n_types = _header_int(path, header, "atom types")
    try:
        check_grain_count("atoms", len(rows) if n_decl is None else n_decl)
    except BeadpackError as exc:
        raise StateFileError(f"{path}: {exc}") from None
    if n_decl is not None and n_decl != len(rows):
        more = " (truncated file?)" if len(rows) < n_decl else ""
        raise StateFileError(
            f"{path}: header declares {n_decl} atoms but the Atoms section has {len(rows)} lines{more}"
        )
    at = _columns(path, "Atoms", rows, _ATOM_COLUMNS, (7, 10))  # optional image flags ix iy iz
    ids = at["atom-ID"]
    _check_ids(path, "Atoms", rows, ids)
    if np.any(at["atom-type"] < 1) or (n_types is not None and np.any(at["atom-type"] > n_types)):
        k = int(np.argmax((at["atom-type"] < 1) | (at["atom-type"] > (n_types or np.iinfo(np.int64).max))))
        raise StateFileError(
            f"{path}:{rows[k][0]}: Atoms, atom-ID {ids[k]}: atom-type = {at['atom-type'][k]} is outside "
            f"[1, {n_types if n_types is not None else 'inf'}]"
        )
    for name in ("diameter", "density"):
        _check_column(path, "Atoms", rows, ids, name, at[name], positive=True)
    for name in ("x", "y", "z"):
        _check_column(path, "Atoms", rows, ids, name, at[name])
    order = np.argsort(ids, kind="stable")
    ids = ids[order]
    diameter, density = at["diameter"][order], at["density"][order]
    xyz = np.column_stack([at["x"], at["y"], at["z"]])[order]
    rho_file = density * fr
    if material is None:
        if np.ptp(rho_file) > 1e-12 * rho_file.max():
            raise StateFileError(
                f"{path}: atom densities range over [{rho_file.min():g}, {rho_file.max():g}] kg/m^3; "
                "beadpack needs one material: pass material= to override"
            )
        try:
            material = Material(E=GLASS.E, nu=GLASS.nu, rho=float(rho_file[0]))
        except BeadpackError as exc:
            raise StateFileError(f"{path}: the atoms' density gives no valid material ({exc})") from None
    elif np.any(np.abs(rho_file - material.rho) > 1e-12 * material.rho):
        warnings.warn(
            f"{path}: densities in the file ({rho_file.min():g}..{rho_file.max():g} kg/m^3) differ from "
            f"material.rho = {material.rho:g}; the material's density is used",
            stacklevel=2,
        )
    with np.errstate(over="ignore", invalid="ignore"):
        pos = (xyz - lo) * fl
        radius = 0.5 * diameter * fl
    far = ~np.isfinite(pos)
    if far.any():
        k, a = (int(t) for t in np.argwhere(far)[0])
        raise StateFileError(
            f"{path}:{rows[order[k]][0]}: Atoms, atom-ID {ids[k]}: {'xyz'[a]} = {show(float(xyz[k, a]))} "
            "lies too far from the box to be wrapped into it"
        )
    pos = np.mod(pos, L)
    pos = np.where(pos >= L, pos - L, pos)  # np.mod of a tiny negative number can round up to L
    vel = np.zeros_like(pos)
    omega = np.zeros_like(pos)
    if "Velocities" in sections:
        vrows = sections["Velocities"][2]
        if len(vrows) != ids.size:
            raise StateFileError(
                f"{path}: the Velocities section has {len(vrows)} lines but there are {ids.size} atoms "
                "(one line per atom; truncated file?)"
            )
        vt = _columns(path, "Velocities", vrows, _VELOCITY_COLUMNS, (7,))
        vid = vt["atom-ID"]
        _check_ids(path, "Velocities", vrows, vid)
        where = np.clip(np.searchsorted(ids, vid), 0, ids.size - 1)
        missing = ids[where] != vid
        if missing.any():
            k = int(np.argmax(missing))
            raise StateFileError(f"{path}:{vrows[k][0]}: Velocities, atom-ID {vid[k]} is not in the Atoms section")
        for name in _VELOCITY_COLUMNS[1:]:
            _check_column(path, "Velocities", vrows, vid, name, vt[name])
        with np.errstate(over="ignore"):
            vel[where] = np.column_stack([vt["vx"], vt["vy"], vt["vz"]]) * fv
        omega[where] = np.column_stack([vt["wx"], vt["wy"], vt["wz"]])
        far = ~np.isfinite(vel)
        if far.any():
            raise StateFileError(f"{path}: a velocity overflows in SI units (units {units})")
    p = Packing(
        pos=pos,
        radius=radius,
        L=L,
        vel=vel,
        omega=omega,
        material=material,
        law=ContactLaw() if law is None else law,
        seed=seed,
        meta={"imported_from": str(path), "lammps_units": units},
    )
    # before the pair list: build_pairs needs finite positions and a box above 4 radii
    p = validate_state(p, str(path))
    try:
        p.pair_i, p.pair_j = build_pairs(p.pos, p.radius, p.L, skin)
    except (ValueError, MemoryError, OverflowError) as exc:
        raise StateFileError(
            f"{path}: cannot build the neighbour list of this box (L = {p.L.tolist()} m for {p.n} grains of "
            f"largest radius {p.radius.max():g} m): {exc}"
        ) from None
    m = p.pair_i.shape[0]
    p.tangential = np.zeros((m, 3))
    b = p.branch_vectors(p.pair_i.astype(np.int64), p.pair_j.astype(np.int64))
    p.h_prev = p.radius[p.pair_i] + p.radius[p.pair_j] - np.linalg.norm(b, axis=1)
    p.nbr_pos = p.pos.copy()
    p.nbr_L = p.L.copy()
    p.skin = skin
    return validate_state(p, str(path))


def _check_ids(path: Path, section: str, rows: list[Row], ids: np.ndarray) -> None:
    low = ids < 1
    if low.any():
        k = int(np.argmax(low))
        raise StateFileError(f"{path}:{rows[k][0]}: {section}, atom-ID = {ids[k]} must be a positive integer")
    order = np.argsort(ids, kind="stable")
    dup = np.flatnonzero(ids[order][1:] == ids[order][:-1])
    if dup.size:
        k = int(order[dup + 1].min())
        first = int(order[np.searchsorted(ids[order], ids[k])])
        raise StateFileError(
            f"{path}:{rows[k][0]}: {section}, atom-ID {ids[k]} appears twice (first on line {rows[first][0]})"
        )
