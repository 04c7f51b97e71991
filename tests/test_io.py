"""State files and interop: exact HDF5 round trip, atomic saves, bad files, LAMMPS, GSD, VTK."""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import beadpack
from beadpack.core.errors import ParameterError, StateFileError
from beadpack.core.material import Material
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.neighbours import build_pairs
from beadpack.engine.state import Packing
from beadpack.io.atomic import atomic_write, atomic_write_json, atomic_write_text
from beadpack.io.convert import export_packing, load_any
from beadpack.io.gsd import export_gsd, net_contact_force
from beadpack.io.hdf5 import FORMAT_VERSION, load_packing, read_metadata, save_packing
from beadpack.io.lammps import export_lammps_data, import_lammps_data
from beadpack.io.vtk import export_vtk

A = 1.0e-3  # mean diameter (m)


def make_packing(seed: int = 1, n_side: int = 4, mu: float = 0.3) -> Packing:
    """A slightly compressed, jittered simple-cubic packing with random history arrays."""
    rng = np.random.default_rng(seed)
    s = 0.998 * A
    g = np.arange(n_side) * s
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + 0.25 * s
    pos += rng.normal(scale=2e-4 * A, size=pos.shape)
    L = np.full(3, n_side * s) * np.array([1.0, 1.0 + 1e-4, 1.0 - 1e-4])
    n = pos.shape[0]
    radius = 0.5 * A * (1.0 + 0.002 * rng.uniform(-1, 1, n))
    p = Packing(pos=np.mod(pos, L), radius=radius, L=L, law=ContactLaw(mu=mu, zeta=0.5), seed=seed)
    skin = 0.05 * A
    p.pair_i, p.pair_j = build_pairs(p.pos, p.radius, p.L, skin)
    m = p.pair_i.size
    b = p.branch_vectors(p.pair_i.astype(np.int64), p.pair_j.astype(np.int64))
    p.h_prev = p.radius[p.pair_i] + p.radius[p.pair_j] - np.linalg.norm(b, axis=1)
    p.tangential = rng.normal(scale=1e-3, size=(m, 3))
    p.vel = rng.normal(scale=1e-3, size=(n, 3))
    p.omega = rng.normal(scale=1.0, size=(n, 3))
    p.force = rng.normal(size=(n, 3))
    p.torque = rng.normal(size=(n, 3)) * 1e-6
    p.L_dot = rng.normal(size=3) * 1e-9
    p.nbr_pos = p.pos + rng.normal(scale=1e-6 * A, size=p.pos.shape)
    p.nbr_L = p.L * (1 + 1e-7)
    p.skin = skin
    p.step = 123_456_789_012
    p.time = 0.1 + 1e-17 * rng.uniform()
    p.dt = 1.234567890123e-8
    p.meta = {"protocol": "A", "P": 1.0e4, "levels": [1e3, 1e4], "nested": {"ok": True, "none": None}}
    return p


def assert_packings_identical(a: Packing, b: Packing) -> None:
    for fld in dataclasses.fields(Packing):
        va, vb = getattr(a, fld.name), getattr(b, fld.name)
        if isinstance(va, np.ndarray):
            assert isinstance(vb, np.ndarray), fld.name
            assert va.dtype == vb.dtype, fld.name
            assert va.shape == vb.shape, fld.name
            # bitwise, so that -0.0 and NaN payloads would be caught too
            assert va.tobytes() == vb.tobytes(), fld.name
        else:
            assert type(va) is type(vb), (fld.name, type(va), type(vb))
            assert va == vb, fld.name


# --------------------------------------------------------------------------- HDF5


def test_roundtrip_is_bitwise_exact(tmp_path):
    p = make_packing(mu=math.inf)
    p.seed = 2**100 + 7  # SeedSequence entropy can exceed 64 bits
    p.nbr_L = None  # None must stay None
    path = tmp_path / "state.h5"
    assert save_packing(p, path, extra={"spec": {"n": p.n}, "P": np.float64(1e4)}) == path
    q = load_packing(path)
    assert_packings_identical(p, q)
    assert q.nbr_L is None
    assert q.law.mu == math.inf
    # derived physics is then identical too: stress (eq. 1) and the contact list
    assert np.array_equal(p.stress(), q.stress())
    assert np.array_equal(p.contacts().N, q.contacts().N)
    assert len(p.contacts()) > p.n  # the test packing has real contacts


def test_roundtrip_defaults_and_empty_pairs(tmp_path):
    p = Packing(pos=[[0.1, 0.2, 0.3], [0.5, 0.5, 0.5]], radius=[0.01, 0.02], L=[1.0, 1.0, 1.0])
    save_packing(p, tmp_path / "s.h5")
    q = load_packing(tmp_path / "s.h5")
    assert_packings_identical(p, q)
    assert q.nbr_pos is None and q.cell_gain is None  # "not set yet" stays None
    assert q.pair_i.dtype == np.int32 and q.pair_i.shape == (0,)
    assert q.tangential.shape == (0, 3)


def test_read_metadata(tmp_path):
    p = make_packing()
    save_packing(p, tmp_path / "s.h5", extra={"params": {"P": 1e4, "mu": math.inf}})
    md = read_metadata(tmp_path / "s.h5")
    assert md["format"] == "beadpack-state"
    assert md["format_version"] == FORMAT_VERSION == 1
    assert md["beadpack_version"] == beadpack.__version__
    assert md["n"] == p.n and md["n_pairs"] == p.pair_i.size
    assert md["extra"]["params"]["mu"] == math.inf
    assert md["phi"] == pytest.approx(p.phi, rel=1e-14)
    assert md["step"] == p.step and md["seed"] == p.seed
    assert md["material"] == p.material.to_dict()
    assert md["meta"] == p.meta
    assert md["created"].endswith("+00:00")


def test_save_over_existing_file_is_atomic(tmp_path):
    path = tmp_path / "state.h5"
    p = make_packing(seed=1)
    save_packing(p, path)
    before = path.read_bytes()
    q = make_packing(seed=2)
    q.meta = {"bad": object()}  # fails while writing, after the arrays are written
    with pytest.raises(ParameterError, match="meta"):
        save_packing(q, path)
    assert path.read_bytes() == before
    assert_packings_identical(p, load_packing(path))
    assert sorted(os.listdir(tmp_path)) == ["state.h5"]  # no temporary left behind


def test_atomic_write_helpers(tmp_path):
    target = tmp_path / "a.json"
    atomic_write_json(target, {"x": np.arange(3), "y": np.float64(2.5), "z": math.inf})
    assert target.read_text().strip().startswith("{")
    import json

    assert json.loads(target.read_text()) == {"x": [0, 1, 2], "y": 2.5, "z": math.inf}

    def half_then_fail(tmp):
        Path(tmp).write_text("partial")
        raise KeyboardInterrupt  # even a BaseException leaves the target intact

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, half_then_fail)
    assert json.loads(target.read_text())["y"] == 2.5
    assert sorted(os.listdir(tmp_path)) == ["a.json"]
    atomic_write_text(tmp_path / "t.txt", "héllo\n")
    assert (tmp_path / "t.txt").read_text(encoding="utf-8") == "héllo\n"
    with pytest.raises(FileNotFoundError, match="does not exist"):
        atomic_write_text(tmp_path / "missing" / "t.txt", "x")


def test_missing_and_non_hdf5_files(tmp_path):
    with pytest.raises(StateFileError, match="does not exist"):
        load_packing(tmp_path / "nope.h5")
    txt = tmp_path / "notes.h5"
    txt.write_text("this is not HDF5\n" * 100)
    with pytest.raises(StateFileError, match=r"notes\.h5 is not an HDF5 file"):
        load_packing(txt)
    with pytest.raises(StateFileError, match="not an HDF5 file"):
        read_metadata(txt)


def test_truncated_file(tmp_path):
    path = tmp_path / "s.h5"
    save_packing(make_packing(), path)
    data = path.read_bytes()
    for keep in (len(data) // 2, 100):
        bad = tmp_path / f"trunc{keep}.h5"
        bad.write_bytes(data[:keep])
        with pytest.raises(StateFileError, match=f"trunc{keep}.h5"):
            load_packing(bad)


def test_corrupted_bytes_are_caught_by_checksum(tmp_path):
    path = tmp_path / "s.h5"
    save_packing(make_packing(), path)
    with h5py.File(path, "r") as f:
        info = f["arrays/tangential"].id.get_chunk_info(0)
    raw = bytearray(path.read_bytes())
    raw[info.byte_offset + 17] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(StateFileError, match="tangential"):
        load_packing(path)


def test_foreign_hdf5_file(tmp_path):
    plain = tmp_path / "foreign.h5"
    with h5py.File(plain, "w") as f:
        f["pos"] = np.zeros((3, 3))
    with pytest.raises(StateFileError, match="not a beadpack state: it has no 'format' attribute"):
        load_packing(plain)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["format"] = "hoomd-trajectory"
    with pytest.raises(StateFileError, match="has format 'hoomd-trajectory'"):
        read_metadata(other)


@pytest.mark.parametrize("version, match", [(2, "newer than this beadpack supports"), (0, "outside the supported"),
                                            ("one", "invalid format_version")])  # fmt: skip
def test_unsupported_version(tmp_path, version, match):
    path = tmp_path / "s.h5"
    save_packing(make_packing(), path)
    with h5py.File(path, "r+") as f:
        f.attrs["format_version"] = version
    with pytest.raises(StateFileError, match=match):
        load_packing(path)


@pytest.mark.parametrize("victim", ["arrays/tangential", "arrays/pos", "scalars", "law"])
def test_missing_datasets(tmp_path, victim):
    path = tmp_path / "s.h5"
    save_packing(make_packing(), path)
    with h5py.File(path, "r+") as f:
        del f[victim]
    with pytest.raises(StateFileError, match=r"s\.h5 is incomplete: .*" + victim.split("/")[0]):
        load_packing(path)


def test_inconsistent_shapes_and_manifest(tmp_path):
    path = tmp_path / "s.h5"
    save_packing(make_packing(), path)
    with h5py.File(path, "r+") as f:
        t = f["arrays/h_prev"][()]
        del f["arrays/h_prev"]
        f["arrays/h_prev"] = t[:-1]
    with pytest.raises(StateFileError, match=r"h_prev has shape"):
        load_packing(path)
    with h5py.File(path, "r+") as f:
        del f.attrs["fields"]
    with pytest.raises(StateFileError, match="manifest"):
        load_packing(path)


def test_unsavable_field_and_extra(tmp_path):
    p = make_packing()
    with pytest.raises(ParameterError, match="extra"):
        save_packing(p, tmp_path / "s.h5", extra={"f": object()})
    with pytest.raises(ParameterError, match="packing must be"):
        save_packing({"pos": 1}, tmp_path / "s.h5")
    assert not (tmp_path / "s.h5").exists()


# --------------------------------------------------------------------------- LAMMPS


def test_lammps_roundtrip_exact(tmp_path):
    p = make_packing()
    path = export_lammps_data(p, tmp_path / "p.data")
    text = path.read_text()
    assert "units si" in text.splitlines()[0]
    assert f"\n{p.n} atoms\n" in text and "\n1 atom types\n" in text and "\nAtoms # sphere\n" in text
    q = import_lammps_data(path, law=p.law)
    # %.17g is a round-trip format: every number comes back bit for bit
    assert np.array_equal(q.pos, p.pos) and np.array_equal(q.radius, p.radius) and np.array_equal(q.L, p.L)
    assert np.array_equal(q.vel, p.vel) and np.array_equal(q.omega, p.omega)
    assert q.material == p.material
    # the imported pair list is the one build_pairs gives, with zero history
    i, j = build_pairs(p.pos, p.radius, p.L, 0.0)
    assert np.array_equal(q.pair_i, i) and np.array_equal(q.pair_j, j)
    assert not q.tangential.any()
    cp, cq = p.contacts(), q.contacts()
    assert np.array_equal(cp.i, cq.i) and np.array_equal(cp.N, cq.N)
    # the atom_style sphere density column gives the grain masses of the packing
    rows = text.split("Atoms # sphere\n\n")[1].split("\n\n")[0].splitlines()
    d, rho = np.array([r.split()[2:4] for r in rows], float).T
    assert np.allclose(rho * np.pi * d**3 / 6.0, p.mass, rtol=1e-15)


def _write_data(path, p, order, lo, velocities=True, extra_header="", style="sphere"):
    hi = lo + p.L
    lines = ["LAMMPS data file by hand", "", f"{p.n} atoms", "1 atom types", extra_header]
    lines += [f"{float(lo[a])!r} {float(hi[a])!r} {ax}lo {ax}hi" for a, ax in enumerate("xyz")]
    lines += ["", f"Atoms # {style}", ""]
    for k in order:
        x = [float(v) for v in p.pos[k] + lo]
        lines.append(f"{k + 11} 1 {float(2 * p.radius[k])!r} 2500 {x[0]!r} {x[1]!r} {x[2]!r}  # comment")
    if velocities:
        lines += ["", "Velocities", ""]
        for k in order[::-1]:
            lines.append(f"{k + 11} " + " ".join(repr(float(v)) for v in (*p.vel[k], *p.omega[k])))
    Path(path).write_text("\n".join(lines) + "\n")


def test_lammps_import_shuffled_shifted(tmp_path):
    p = make_packing(seed=3)
    rng = np.random.default_rng(0)
    lo = np.array([-0.5, 0.25, -1e-3]) * p.L
    f = tmp_path / "shuffled.data"
    _write_data(f, p, rng.permutation(p.n), lo)
    q = import_lammps_data(f)
    scale = np.max(p.L)
    d = q.pos - p.pos
    d -= p.L * np.rint(d / p.L)
    assert np.max(np.abs(d)) < 4e-16 * scale
    assert np.all((q.pos >= 0) & (q.pos < q.L))
    assert np.allclose(q.L, p.L, rtol=1e-15, atol=0)
    assert np.array_equal(q.vel, p.vel) and np.array_equal(q.omega, p.omega)
    assert np.array_equal(q.radius, p.radius)
    assert q.material.rho == 2500.0
    # no Velocities section: grains at rest
    _write_data(f, p, np.arange(p.n), np.zeros(3), velocities=False)
    q = import_lammps_data(f)
    assert not q.vel.any() and not q.omega.any()
    # zero tilt factors are an orthogonal box
    _write_data(f, p, np.arange(p.n), np.zeros(3), extra_header="0 0 0 xy xz yz")
    assert import_lammps_data(f).n == p.n


def test_lammps_bad_files(tmp_path):
    p = make_packing()
    f = tmp_path / "bad.data"
    _write_data(f, p, np.arange(p.n), np.zeros(3), extra_header="1e-4 0 0 xy xz yz")
    with pytest.raises(StateFileError, match="triclinic"):
        import_lammps_data(f)
    _write_data(f, p, np.arange(p.n), np.zeros(3), style="atomic")
    with pytest.raises(StateFileError, match="atom style 'atomic'"):
        import_lammps_data(f)
    text = f.read_text().replace("Atoms # atomic", "Atoms")
    f.write_text(text.replace(" 1 0.00", " 1 7 0.00", 1))
    with pytest.raises(StateFileError, match="columns"):
        import_lammps_data(f)
    f.write_text(text.replace(f"{p.n} atoms", f"{p.n + 1} atoms"))
    with pytest.raises(StateFileError, match="declares"):
        import_lammps_data(f)
    f.write_text(text.replace(" 2500 ", " 2600 ", 1))
    with pytest.raises(StateFileError, match="densities"):
        import_lammps_data(f)
    with pytest.warns(UserWarning, match="differ from material.rho"):
        q = import_lammps_data(f, material=Material())
    assert q.material.rho == 2500.0
    f.write_text("just a comment\nhello world\n")
    with pytest.raises(StateFileError, match="unknown line"):
        import_lammps_data(f)
    with pytest.raises(StateFileError, match="does not exist"):
        import_lammps_data(tmp_path / "none.data")
    with pytest.raises(ParameterError, match="units"):
        export_lammps_data(p, f, units="metal")


@pytest.mark.skipif(shutil.which("lmp") is None, reason="LAMMPS (lmp) is not installed")
def test_lammps_reads_and_rewrites_our_file(tmp_path):
    """LAMMPS itself reads the file (mass from the sphere density) and its write_data imports back exactly."""
    p = make_packing()
    export_lammps_data(p, tmp_path / "p.data")
    (tmp_path / "in.test").write_text(
        "units si\natom_style sphere\nboundary p p p\nread_data p.data\n"
        'variable m equal mass(all)\nprint "MASS ${m}"\nwrite_data out.data\n'
    )
    run = subprocess.run(["lmp", "-in", "in.test", "-log", "none"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=60)  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    mass = float(run.stdout.split("MASS ")[1].split()[0])
    assert mass == pytest.approx(p.mass.sum(), rel=1e-13)
    q = import_lammps_data(tmp_path / "out.data")  # 10 columns: with image flags
    assert np.array_equal(q.pos, p.pos) and np.array_equal(q.radius, p.radius)
    assert np.array_equal(q.vel, p.vel) and np.array_equal(q.omega, p.omega)


def test_lammps_cgs_units(tmp_path):
    p = make_packing()
    f = export_lammps_data(p, tmp_path / "p.data", units="cgs")
    # in cgs the density is in g/cm^3
    assert " 2.5 " in f.read_text().split("Atoms # sphere")[1].splitlines()[2]
    q = import_lammps_data(f, units="cgs")
    assert np.allclose(q.pos, p.pos, rtol=1e-15, atol=1e-18)
    assert np.allclose(q.vel, p.vel, rtol=1e-15, atol=0)
    assert q.material.rho == pytest.approx(2500.0, rel=1e-15)


def test_load_any_and_export_dispatch(tmp_path):
    p = make_packing()
    (h5,) = export_packing(p, tmp_path / "s.h5", "hdf5")
    (data,) = export_packing(p, tmp_path / "s.data", "lammps-data")
    assert_packings_identical(p, load_any(h5))
    assert np.array_equal(load_any(data).pos, p.pos)
    with pytest.raises(ParameterError, match="format = 'xyz'"):
        export_packing(p, tmp_path / "s.xyz", "xyz")


# --------------------------------------------------------------------------- GSD / VTK


def test_net_contact_force_balances():
    p = make_packing()
    F = net_contact_force(p)
    c = p.contacts()
    # Newton's third law: internal contact forces sum to zero
    assert np.abs(F.sum(axis=0)).max() < 1e-12 * np.abs(c.N).sum()
    # and the virial sum of -F_i ⊗ x_i (unwrapped with the branch vectors) is the eq. (1) stress
    assert np.allclose(np.einsum("ka,kb->ab", c.force, c.branch) / p.volume, p.stress(kinetic=False))


def test_gsd_export_reads_back(tmp_path):
    hoomd = pytest.importorskip("gsd.hoomd")
    p = make_packing()
    p2 = make_packing(seed=5)
    path = export_gsd([p, p2], tmp_path / "traj.gsd")
    c = p.contacts()
    with hoomd.open(str(path), "r") as traj:
        assert len(traj) == 2
        fr = traj[0]
        assert np.allclose(fr.configuration.box, [*p.L, 0, 0, 0], rtol=1e-7)
        assert fr.particles.N == p.n
        pos = fr.particles.position.astype(np.float64)
        assert np.all(np.abs(pos) <= 0.5 * p.L * (1 + 1e-6))  # HOOMD centred box
        assert np.allclose(pos + 0.5 * p.L, p.pos, atol=1e-7 * p.L.max())
        assert np.allclose(fr.particles.diameter, 2 * p.radius, rtol=1e-7)
        assert fr.bonds.N == len(c) and fr.bonds.types == ["contact"]
        assert np.array_equal(fr.bonds.group, np.column_stack([c.i, c.j]))
        assert np.allclose(fr.log["bonds/normal_force"], c.N, rtol=1e-12)
        assert np.allclose(fr.log["bonds/force"], c.force, rtol=1e-12)
        assert np.abs(fr.log["particles/force"].sum(0)).max() < 1e-12 * c.N.sum()
        assert len(traj[1].bonds.group) == len(p2.contacts())
        assert np.allclose(traj[1].log["bonds/normal_force"], p2.contacts().N)
    path = export_gsd(p, tmp_path / "d.gsd", length_unit=p.diameter)
    with hoomd.open(str(path), "r") as traj:
        assert np.allclose(traj[0].particles.diameter, 2 * p.radius / p.diameter, rtol=1e-6)


def test_gsd_missing_dependency_message(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "gsd", None)
    monkeypatch.setitem(sys.modules, "gsd.hoomd", None)
    with pytest.raises(ParameterError, match=r"beadpack\[export\]"):
        export_gsd(make_packing(), tmp_path / "x.gsd")
    assert not (tmp_path / "x.gsd").exists()


def _vtk_sections(path: Path) -> list[tuple[str, list[float]]]:
    """Keyword lines of an ASCII legacy VTK file, each with the numbers that follow it."""
    out: list[tuple[str, list[float]]] = []
    for line in path.read_text().splitlines()[3:]:
        if line.startswith("LOOKUP_TABLE"):
            continue  # belongs to the SCALARS line before it
        if line and line[0].isalpha():
            out.append((line, []))
        else:
            out[-1][1].extend(float(t) for t in line.split())
    return out


def test_vtk_ascii(tmp_path):
    p = make_packing()
    c = p.contacts()
    g, k = export_vtk(p, tmp_path / "snap", binary=False)
    assert g.name == "snap_grains.vtk" and k.name == "snap_contacts.vtk"
    head = g.read_text().splitlines()[:4]
    assert head[0] == "# vtk DataFile Version 3.0" and head[2] == "ASCII" and head[3] == "DATASET POLYDATA"
    sec = dict(_vtk_sections(g))
    assert np.array_equal(np.reshape(sec[f"POINTS {p.n} double"], (-1, 3)), p.pos)
    assert len(sec[f"VERTICES {p.n} {2 * p.n}"]) == 2 * p.n
    assert f"POINT_DATA {p.n}" in sec
    assert np.array_equal(sec["SCALARS radius double 1"], p.radius)
    assert np.array_equal(sec["SCALARS id int 1"], np.arange(p.n))
    assert np.array_equal(np.reshape(sec["VECTORS velocity double"], (-1, 3)), p.vel)
    F = np.reshape(sec["VECTORS force double"], (-1, 3))
    assert np.allclose(F, net_contact_force(p), rtol=1e-15, atol=0)
    m = len(c)
    sec = _vtk_sections(k)
    d = dict(sec)
    pts = np.reshape(d[f"POINTS {2 * m} double"], (-1, 3))
    assert len(d[f"LINES {m} {3 * m}"]) == 3 * m and f"CELL_DATA {m}" in d
    # each line joins a centre to the nearest image of its partner: length R_i + R_j - h
    length = np.linalg.norm(pts[1::2] - pts[0::2], axis=1)
    assert np.allclose(length, c.r_i + c.r_j - c.overlap, rtol=1e-14)
    assert length.max() < 0.5 * p.L.min()
    assert np.allclose(d["SCALARS normal_force double 1"], c.N, rtol=1e-15)
    assert np.array_equal(d["SCALARS grain_j int 1"], c.j)


def test_vtk_binary(tmp_path):
    p = make_packing()
    g, k = export_vtk(p, tmp_path / "snap.vtk")
    raw = g.read_bytes()
    assert raw.splitlines()[2] == b"BINARY"
    key = f"POINTS {p.n} double\n".encode()
    start = raw.index(key) + len(key)
    pts = np.frombuffer(raw[start : start + 24 * p.n], dtype=">f8").reshape(-1, 3)
    assert np.array_equal(pts, p.pos)
    m = len(p.contacts())
    raw = k.read_bytes()
    assert f"LINES {m} {3 * m}\n".encode() in raw and f"CELL_DATA {m}\n".encode() in raw
    key = f"LINES {m} {3 * m}\n".encode()
    start = raw.index(key) + len(key)
    conn = np.frombuffer(raw[start : start + 12 * m], dtype=">i4").reshape(-1, 3)
    assert np.array_equal(conn[:, 0], np.full(m, 2)) and np.array_equal(conn[:, 1], 2 * np.arange(m))
