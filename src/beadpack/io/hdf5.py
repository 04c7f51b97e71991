"""The versioned HDF5 state file: :func:`save_packing` / :func:`load_packing` hold every field of a
:class:`~beadpack.engine.state.Packing` bit for bit, including the tangential contact history, so a
run continued from a saved state equals the uninterrupted run exactly; :func:`read_metadata` reads
the header only.  Saves are atomic (:func:`~beadpack.io.atomic.atomic_write`); both directions go
through :func:`~beadpack.io.validate.validate_state`.

The layout is described in ``docs/file-format.md``.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
from pathlib import Path
from typing import Any

import numpy as np

from beadpack.core.errors import BeadpackError, ParameterError, StateFileError
from beadpack.core.material import Material
from beadpack.core.records import to_json
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.state import Packing
from beadpack.io.atomic import PathLike, atomic_write
from beadpack.io.validate import check_box, check_radius, validate_state

#: value of the root ``format`` attribute of every beadpack state file
FORMAT_NAME = "beadpack-state"
#: version written by this beadpack; files with a larger version are refused
FORMAT_VERSION = 1


# Fields of Packing that a version-1 file must hold.  Fields added to Packing
# later are saved too; a v1 file that lacks one loads with the field's default.
_V1_FIELDS = (
    "pos", "radius", "L", "vel", "omega", "L_dot", "material", "law", "seed",
    "pair_i", "pair_j", "tangential", "h_prev", "nbr_pos", "nbr_L", "skin",
    "force", "torque", "step", "time", "dt", "meta",
)  # fmt: skip


# ---------------------------------------------------------------------------
# HDF5 state files
# ---------------------------------------------------------------------------


def _require_h5py():
    import h5py  # core dependency; imported lazily to keep `import beadpack` light

    return h5py


def _encode_scalar(value: Any) -> tuple[str, Any]:
    if isinstance(value, bool | np.bool_):
        return "bool", np.int8(bool(value))
    if isinstance(value, int | np.integer):
        v = int(value)
        if -(2**63) <= v < 2**63:
            return "int", np.int64(v)
        return "bigint", str(v)  # e.g. 128-bit entropy of a SeedSequence
    if isinstance(value, float | np.floating):
        return "float", np.float64(value)
    if isinstance(value, str):
        return "str", value
    raise TypeError(type(value).__name__)


def _decode_scalar(kind: str, raw: Any) -> Any:
    """The value of a scalar attribute saved as ``kind``; ValueError if ``raw`` is not of that kind
    (a float where an integer belongs is refused, not truncated)."""
    if isinstance(raw, np.ndarray) and raw.shape == ():
        raw = raw[()]
    is_int = isinstance(raw, int | np.integer) and not isinstance(raw, bool | np.bool_)
    if kind == "bool":
        if not is_int or int(raw) not in (0, 1):
            raise ValueError(f"expected 0 or 1, got {raw!r}")
        return bool(raw)
    if kind == "int":
        if not is_int:
            raise ValueError(f"expected an integer, got {raw!r}")
        return int(raw)
    if kind == "bigint":
        text = raw.decode() if isinstance(raw, bytes) else raw
        if not isinstance(text, str) or not text.strip().lstrip("-").isdigit():
            raise ValueError(f"expected a decimal integer, got {raw!r}")
        return int(text)
    if kind == "float":
        if not (is_int or isinstance(raw, float | np.floating)):
            raise ValueError(f"expected a number, got {raw!r}")
        return float(raw)
    if kind == "str":
        if isinstance(raw, bytes):
            return raw.decode()
        if not isinstance(raw, str):
            raise ValueError(f"expected text, got {raw!r}")
        return raw
    raise ValueError(f"unknown scalar kind {kind!r}")


def _write_array(group, name: str, arr: np.ndarray) -> None:
    arr = np.asarray(arr)
    if arr.dtype == object:
        raise TypeError("object arrays cannot be stored")
    if arr.ndim >= 1 and arr.size > 0:
        # chunked so the Fletcher-32 checksum can catch corrupted bytes on read
        group.create_dataset(name, data=arr, chunks=True, fletcher32=True)
    else:
        group.create_dataset(name, data=arr)


def save_packing(packing: Packing, path: PathLike, *, extra: dict | None = None) -> Path:
    """Save ``packing`` to a versioned HDF5 state file, atomically and exactly.

    Every field of :class:`Packing` is stored: arrays with their dtype and shape (``None`` stays
    ``None``), scalars with their type, the material and contact law (``mu`` may be ``inf``) and
    ``meta`` as JSON.  ``extra`` is provenance (e.g. the parameters of the run that made the
    state), stored as JSON and returned by :func:`read_metadata`.  The packing is first checked by
    :func:`~beadpack.io.validate.validate_state`, so a saved state always loads.  An existing
    ``path`` is replaced (checkpoints overwrite themselves; the exporters of
    :func:`~beadpack.io.convert.export_packing` refuse to).  Returns the path.
    """
    from beadpack.core.version import __version__

    path = Path(path)
    # a state that load_packing would refuse is never written (a checkpoint must be resumable)
    packing = validate_state(packing, f"packing to save to {path}")
    extra_json = to_json({} if extra is None else extra, name="extra")
    h5py = _require_h5py()

    def writer(tmp: Path) -> None:
        manifest: dict[str, str] = {}
        with h5py.File(tmp, "w", track_order=True) as f:
            f.attrs["format"] = FORMAT_NAME
            f.attrs["format_version"] = np.int64(FORMAT_VERSION)
            f.attrs["beadpack_version"] = __version__
            f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            f.attrs["n"] = np.int64(packing.n)
            f.attrs["extra"] = extra_json
            arrays = f.create_group("arrays")
            scalars = f.create_group("scalars")
            for fld in dataclasses.fields(packing):
                name = fld.name
                value = getattr(packing, name)
                if value is None:
                    manifest[name] = "none"
                elif isinstance(value, Material | ContactLaw):
                    kind = "material" if isinstance(value, Material) else "law"
                    g = f.create_group(kind)
                    kinds = {}
                    for k, v in dataclasses.asdict(value).items():
                        kinds[k], g.attrs[k] = _encode_scalar(v)
                    g.attrs["_kinds"] = json.dumps(kinds)
                    manifest[name] = kind
                elif isinstance(value, dict):
                    f.attrs[f"json:{name}"] = to_json(value, name=f"packing.{name}")
                    manifest[name] = "json"
                elif isinstance(value, np.ndarray):
                    try:
                        _write_array(arrays, name, value)
                    except TypeError as exc:
                        raise ParameterError(f"packing.{name} cannot be saved: {exc}") from None
                    manifest[name] = "array"
                else:
                    try:
                        kind, raw = _encode_scalar(value)
                    except TypeError:
                        raise ParameterError(
                            f"packing.{name} has type {type(value).__name__}, which save_packing cannot store"
                        ) from None
                    scalars.attrs[name] = raw
                    manifest[name] = kind
            f.attrs["fields"] = json.dumps(manifest)

    return atomic_write(path, writer)


def _open_state(path: Path):
    """Open ``path`` read-only and check that it is a readable beadpack state."""
    h5py = _require_h5py()
    if not path.exists():
        raise StateFileError(f"state file {path} does not exist")
    if path.is_dir():
        raise StateFileError(f"state file {path} is a folder, not a file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        if not h5py.is_hdf5(path):
            raise StateFileError(f"{path} is not an HDF5 file (corrupt, truncated or of another type)") from exc
        raise StateFileError(f"{path} is a corrupt or truncated HDF5 file: {exc}") from exc
    try:
        fmt = f.attrs.get("format")
        if isinstance(fmt, bytes):
            fmt = fmt.decode(errors="replace")
        if fmt != FORMAT_NAME:
            what = "has no 'format' attribute" if fmt is None else f"has format {fmt!r}"
            raise StateFileError(
                f"{path} is an HDF5 file but not a beadpack state: it {what}, expected {FORMAT_NAME!r}"
            )
        ver = f.attrs.get("format_version")
        try:
            ver_int = int(ver)
            if ver_int != ver:
                raise ValueError
        except (TypeError, ValueError):
            raise StateFileError(f"{path} has an invalid format_version {ver!r}; expected an integer") from None
        if ver_int > FORMAT_VERSION:
            raise StateFileError(
                f"{path} has format_version {ver_int}, newer than this beadpack supports "
                f"(1..{FORMAT_VERSION}); upgrade beadpack to read it"
            )
        if ver_int < 1:
            raise StateFileError(
                f"{path} has format_version {ver_int}, outside the supported range 1..{FORMAT_VERSION}"
            )
    except BeadpackError:
        f.close()
        raise
    except Exception as exc:  # noqa: BLE001 - a header h5py cannot decode is a corrupt file
        f.close()
        raise StateFileError(f"{path} is corrupt: its header cannot be read ({type(exc).__name__}: {exc})") from None
    return f


def _manifest(f, path: Path) -> dict[str, str]:
    raw = f.attrs.get("fields")
    if raw is None:
        raise StateFileError(f"{path} is damaged: the 'fields' manifest attribute is missing")
    try:
        manifest = json.loads(raw)
    except (TypeError, ValueError) as exc:
        raise StateFileError(f"{path} is damaged: the 'fields' manifest is not valid JSON ({exc})") from None
    if not isinstance(manifest, dict) or not all(isinstance(v, str) for v in manifest.values()):
        raise StateFileError(f"{path} is damaged: the 'fields' manifest is not a mapping of field names to kinds")
    missing = [k for k in _V1_FIELDS if k not in manifest]
    if missing:
        raise StateFileError(f"{path} is incomplete: the fields manifest lacks {', '.join(missing)}")
    return manifest


def _json_attr(f, key: str, path: Path) -> Any:
    raw = f.attrs.get(key)
    if raw is None:
        raise StateFileError(f"{path} is incomplete: attribute {key!r} is missing")
    try:
        return json.loads(raw)
    except (TypeError, ValueError) as exc:
        raise StateFileError(f"{path} is damaged: attribute {key!r} is not valid JSON ({exc})") from None


def load_packing(path: PathLike) -> Packing:
    """Load a state written by :func:`save_packing`, exactly (a foreign float32 array comes back float64).

    Raises :class:`~beadpack.core.errors.StateFileError` naming the file and the
    problem if it is missing, not HDF5, truncated or corrupt, foreign (no or
    another ``format`` attribute), of a newer format version, incomplete, or
    not a sensible state (:func:`~beadpack.io.validate.validate_state`).
    """
    path = Path(path)
    with _open_state(path) as f:
        try:
            values = _read_fields(f, path)
        except BeadpackError:
            raise
        except Exception as exc:  # noqa: BLE001 - damaged bytes make h5py raise OSError, RuntimeError, KeyError...
            raise StateFileError(f"{path} is corrupt: {type(exc).__name__}: {exc}") from None
    for name in ("pos", "radius", "L"):
        if values.get(name) is None:
            raise StateFileError(f"{path} is incomplete: required array {name!r} is missing")
    return validate_state(_packing_from_fields(values), str(path))


def _read_fields(f, path: Path) -> dict[str, Any]:
    """The saved value of every field in the manifest of the open state ``f``."""
    manifest = _manifest(f, path)
    known = {fld.name for fld in dataclasses.fields(Packing)}
    unknown = sorted(set(manifest) - known)
    if unknown:
        raise StateFileError(
            f"{path} holds fields {unknown} that this beadpack's Packing does not know; upgrade beadpack"
        )
    values: dict[str, Any] = {}
    for name, kind in manifest.items():
        try:
            if kind == "none":
                values[name] = None
            elif kind == "array":
                if "arrays" not in f or name not in f["arrays"]:
                    raise StateFileError(f"{path} is incomplete: dataset 'arrays/{name}' is missing")
                values[name] = f["arrays"][name][()]
            elif kind in ("material", "law"):
                if kind not in f:
                    raise StateFileError(f"{path} is incomplete: group {kind!r} is missing")
                attrs = _read_record(f[kind], path)
                cls = Material if kind == "material" else ContactLaw
                try:
                    values[name] = cls(**attrs)
                except (TypeError, ParameterError) as exc:
                    raise StateFileError(f"{path}: group {kind!r} does not match {cls.__name__}: {exc}") from None
            elif kind == "json":
                values[name] = _json_attr(f, f"json:{name}", path)
            else:
                if "scalars" not in f or name not in f["scalars"].attrs:
                    raise StateFileError(f"{path} is incomplete: scalar 'scalars/{name}' is missing")
                values[name] = _decode_scalar(kind, f["scalars"].attrs[name])
        except BeadpackError:
            raise
        except Exception as exc:  # noqa: BLE001 - see load_packing
            raise StateFileError(
                f"{path} is corrupt: cannot read field {name!r} ({type(exc).__name__}: {exc})"
            ) from None
    return values


def _packing_from_fields(values: dict[str, Any]) -> Packing:
    """A Packing holding exactly ``values`` (fields absent from the file get their defaults).

    ``Packing.__post_init__`` is not run: it would replace saved ``None`` fields by defaults and
    convert arrays before :func:`validate_state` could name a bad field.
    """
    p = object.__new__(Packing)
    for fld in dataclasses.fields(Packing):
        if fld.name in values:
            v = values[fld.name]
        elif fld.default is not dataclasses.MISSING:
            v = fld.default
        elif fld.default_factory is not dataclasses.MISSING:
            v = fld.default_factory()
        else:  # pragma: no cover - pos, radius and L are checked above
            raise StateFileError(f"required field {fld.name!r} is missing")
        setattr(p, fld.name, v)
    return p


def _read_record(group, path: Path) -> dict[str, Any]:
    """Attributes of a material or law group, decoded with their saved types."""
    try:
        kinds = json.loads(group.attrs["_kinds"])
        return {k: _decode_scalar(kinds[k], v) for k, v in group.attrs.items() if k != "_kinds"}
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise StateFileError(f"{path} is damaged: group {group.name!r} cannot be decoded ({exc})") from None


def read_metadata(path: PathLike) -> dict:
    """Cheap header read of a state file: format, versions, provenance and a summary.

    Returns ``format``, ``format_version``, ``beadpack_version``, ``created``,
    ``n``, ``n_pairs``, ``L``, ``phi``, ``step``, ``time``, ``seed``,
    ``material``, ``law``, ``meta`` and ``extra`` (the provenance passed to
    :func:`save_packing`).  Per-grain arrays other than the radii are not read.
    """
    path = Path(path)
    with _open_state(path) as f:
        try:
            return _read_header(f, path)
        except BeadpackError:
            raise
        except Exception as exc:  # noqa: BLE001 - as in load_packing: a damaged file is one clear error
            raise StateFileError(f"{path} is incomplete or corrupt: {type(exc).__name__}: {exc}") from None


def _read_header(f, path: Path) -> dict[str, Any]:
    manifest = _manifest(f, path)
    out: dict[str, Any] = {
        "path": str(path),
        "format": FORMAT_NAME,
        "format_version": int(f.attrs["format_version"]),
        "beadpack_version": str(f.attrs.get("beadpack_version", "")),
        "created": str(f.attrs.get("created", "")),
        "n": int(f.attrs.get("n", -1)),
        "extra": _json_attr(f, "extra", path) if "extra" in f.attrs else {},
    }
    arrays = f["arrays"]
    radius = check_radius(str(path), arrays["radius"][()])
    L = check_box(str(path), arrays["L"][()], radius)
    out["L"] = L.tolist()
    out["phi"] = float((4.0 / 3.0) * np.pi * np.sum(radius**3) / np.prod(L))
    shape = arrays["pair_i"].shape if "pair_i" in arrays else (0,)
    out["n_pairs"] = int(shape[0]) if len(shape) == 1 else -1  # -1: not a list (load_packing says why)
    for name in ("step", "time", "dt", "seed", "skin"):
        if name in f["scalars"].attrs:
            out[name] = _decode_scalar(manifest[name], f["scalars"].attrs[name])
    for kind in ("material", "law"):
        out[kind] = _read_record(f[kind], path)
    out["meta"] = _json_attr(f, "json:meta", path) if manifest.get("meta") == "json" else None
    return out
