"""Hostile inputs through the ``beadpack`` command line and the campaign spec (reliability issue, acceptance evidence).

Each case runs one bad command line in a fresh temporary folder (with the files its setup creates there: a
corrupted state, a broken LAMMPS data file, a TOML spec, ...) and is judged:

* **clean**: a non-zero exit, no ``Traceback``, the whole output is one line and that line names the bad
  parameter (one of the case's ``names``), no work was done first (wall time under ``--work-seconds`` and no
  progress text such as ``1234 steps``) and nothing was written first (the temporary folder, and any path outside
  it that the case names, is the same before and after);
* **NOT CLEAN** otherwise, and also on a timeout (the process group is killed);
* **n/a** when the case does not apply (``export -f gsd`` where the ``gsd`` package is installed).

A two-step case (a bad ``cycle`` level list, then the corrected rerun in the same folder) is clean when the first
step is clean and the rerun succeeds.

The harness builds its own fixtures once at startup: a small valid state
(``beadpack prepare --series A --n 64 --seed 1 -o base.h5 --quiet``), its LAMMPS data file
(``beadpack export base.h5 --format lammps-data -o base.data``) and a tiny finished campaign (for ``figures``).
It needs h5py and numpy (the beadpack virtualenv has both) but does not import beadpack.

    python benchmarks/hostile_inputs.py --jobs 2 --output docs/reliability/hostile_inputs_before.md
    python benchmarks/hostile_inputs.py --only 'state-*-analyse' --jobs 2
    python benchmarks/hostile_inputs.py --list
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import dataclasses
import datetime as _dt
import fnmatch
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

# ---------------------------------------------------------------------------
# cases
# ---------------------------------------------------------------------------

Setup = Callable[[Path, "Assets"], None]

OUTPUT_NAMES = ("-o", "--output", "--out", "output")
STATE_NAMES = ("state", "state file")


@dataclasses.dataclass
class Case:
    """One hostile input: the args after ``beadpack``, the setup that builds its files, what it is about."""

    id: str
    args: list[str]
    about: str
    #: the error line must contain one of these (the parameter, its option, or the bad path)
    names: tuple[str, ...]
    setup: tuple[Setup, ...] = ()
    #: a second command run in the same folder that must succeed (the corrected rerun)
    then: list[str] | None = None
    #: absolute paths outside the temporary folder that must not appear
    watch: tuple[str, ...] = ()
    #: fixtures the setup needs: "base" (base.h5), "data" (base.data), "camp" (a finished campaign)
    needs: tuple[str, ...] = ()
    #: run early (may take long), so that the thread pool stays balanced
    slow: bool = False
    #: "gsd": not applicable when the gsd package is installed
    na_if: str | None = None


@dataclasses.dataclass
class Assets:
    """Fixtures shared by the cases (built once at startup)."""

    root: Path
    files: dict[str, Path] = dataclasses.field(default_factory=dict)
    errors: dict[str, str] = dataclasses.field(default_factory=dict)
    has_gsd: bool = False
    options: dict[str, set[str]] = dataclasses.field(default_factory=dict)
    #: wall time of a command that fails at once (interpreter start and imports): the scale of "no work"
    startup: float | None = None


# ---- setup helpers (factories, so every closure binds its own arguments) ----


def copy(asset: str, dest: str) -> Setup:
    def run(d: Path, a: Assets) -> None:
        src = a.files[asset]
        if src.is_dir():
            shutil.copytree(src, d / dest)
        else:
            shutil.copy2(src, d / dest)

    return run


def text(dest: str, content: str) -> Setup:
    def run(d: Path, a: Assets) -> None:
        (d / dest).write_text(content)

    return run


def raw(dest: str, content: bytes) -> Setup:
    def run(d: Path, a: Assets) -> None:
        (d / dest).write_bytes(content)

    return run


def mkdir(dest: str) -> Setup:
    def run(d: Path, a: Assets) -> None:
        (d / dest).mkdir(parents=True)

    return run


def h5(dest: str, mutate: Callable) -> Setup:
    """Copy base.h5 to ``dest`` and let ``mutate(f, np)`` change it in place with h5py."""

    def run(d: Path, a: Assets) -> None:
        import h5py
        import numpy as np

        shutil.copy2(a.files["base"], d / dest)
        with h5py.File(d / dest, "r+") as f:
            mutate(f, np)

    return run


def lammps(dest: str, mutate: Callable[[list[str]], bytes | str]) -> Setup:
    """Write ``mutate(lines of base.data)`` to ``dest``."""

    def run(d: Path, a: Assets) -> None:
        out = mutate(a.files["data"].read_text().splitlines())
        if isinstance(out, str):
            out = out.encode()
        (d / dest).write_bytes(out)

    return run


# ---- state mutations ----


def set_item(name: str, index, value: Callable | float) -> Callable:
    """Set ``arrays/name[index]`` to ``value`` (or to ``value(old, L)``)."""

    def mutate(f, np) -> None:
        arr = f["arrays"][name][()]
        L = f["arrays"]["L"][()]
        arr[index] = value(arr[index], L) if callable(value) else value
        f["arrays"][name][...] = arr

    return mutate


def set_scalar(name: str, value: Callable | float) -> Callable:
    def mutate(f, np) -> None:
        old = float(f["scalars"].attrs[name])
        f["scalars"].attrs[name] = np.float64(value(old) if callable(value) else value)

    return mutate


def replace_dataset(name: str, make: Callable) -> Callable:
    """Replace ``arrays/name`` by ``make(old, np)`` (any dtype or shape)."""

    def mutate(f, np) -> None:
        old = f["arrays"][name][()]
        del f["arrays"][name]
        f["arrays"].create_dataset(name, data=make(old, np))

    return mutate


def pair_j_ge_n(f, np) -> None:
    arr = f["arrays"]["pair_j"][()]
    arr[0] = f["arrays"]["radius"].shape[0]
    f["arrays"]["pair_j"][...] = arr


def pair_i_eq_j(f, np) -> None:
    arr = f["arrays"]["pair_j"][()]
    arr[0] = f["arrays"]["pair_i"][0]
    f["arrays"]["pair_j"][...] = arr


POS = ("pos", "position", "positions")
RAD = ("radius", "radii")
BOX = ("L", "box", "cell")
DT = ("dt", "time step", "timestep")
PAIR = ("pair_i", "pair_j", "pair", "pairs", "contact", "contacts")

#: id -> (what, mutation, names); the first four also go through moduli, export, cycle and triaxial
STATE_MUTATIONS: dict[str, tuple[str, Callable, tuple[str, ...]]] = {
    "pos-nan": ("NaN position", set_item("pos", (0, 0), float("nan")), POS),
    "pos-inf": ("inf position", set_item("pos", (0, 1), float("inf")), POS),
    "radius-neg": ("negative radius", set_item("radius", 0, lambda r, L: -r), RAD),
    "pair-j-ge-n": ("pair_j[0] = n (out of range)", pair_j_ge_n, PAIR),
    "pos-outside": ("position 1000 box lengths outside the box", set_item("pos", 0, lambda p, L: 1000.0 * L), POS),
    "radius-zero": ("zero radius", set_item("radius", 0, 0.0), RAD),
    "radius-nan": ("NaN radius", set_item("radius", 0, float("nan")), RAD),
    "L-neg": ("negative box length L[0]", set_item("L", 0, lambda x, L: -x), BOX),
    "L-nan": ("NaN box length L[0]", set_item("L", 0, float("nan")), BOX),
    "L-inf": ("inf box length L[0]", set_item("L", 0, float("inf")), BOX),
    "L-zero": ("zero box length L[0]", set_item("L", 0, 0.0), BOX),
    "dt-neg": ("negative time step dt", set_scalar("dt", lambda x: -x), DT),
    "dt-nan": ("NaN time step dt", set_scalar("dt", float("nan")), DT),
    "pair-j-neg": ("pair_j[0] = -1", set_item("pair_j", 0, -1), PAIR),
    "pair-i-eq-j": ("pair_i[0] == pair_j[0] (self contact)", pair_i_eq_j, PAIR),
    "pos-str": (
        "pos stored as byte strings",
        replace_dataset("pos", lambda o, np: np.full(o.shape, b"x1.0", "S8")),
        POS + ("dtype",),
    ),
    "pos-shape": ("pos of shape (n, 2)", replace_dataset("pos", lambda o, np: o[:, :2].copy()), POS),
}
ACCEPTANCE_MUTATIONS = ("pos-nan", "pos-inf", "radius-neg", "pair-j-ge-n")


# ---- LAMMPS data mutations ----


def _index(lines: list[str], pred: Callable[[str], bool]) -> int:
    return next(k for k, ln in enumerate(lines) if pred(ln))


def _first_row(lines: list[str], section: str) -> int:
    k = _index(lines, lambda ln: ln.split("#")[0].strip() == section)
    return next(j for j in range(k + 1, len(lines)) if lines[j].strip())


def edit_token(section: str, col: int, value: str) -> Callable[[list[str]], str]:
    def mutate(lines: list[str]) -> str:
        lines = list(lines)
        j = _first_row(lines, section)
        toks = lines[j].split()
        toks[col] = value
        lines[j] = " ".join(toks)
        return "\n".join(lines) + "\n"

    return mutate


def atoms_count(value: str) -> Callable[[list[str]], str]:
    def mutate(lines: list[str]) -> str:
        lines = list(lines)
        k = _index(lines, lambda ln: ln.strip().endswith(" atoms"))
        lines[k] = f"{value} atoms"
        return "\n".join(lines) + "\n"

    return mutate


def huge_box(lines: list[str]) -> str:
    lines = list(lines)
    for key in ("xlo xhi", "ylo yhi", "zlo zhi"):
        k = _index(lines, lambda ln, key=key: ln.strip().endswith(key))
        lines[k] = f"0 1000000 {key}"
    return "\n".join(lines) + "\n"


def drop_atoms(lines: list[str]) -> str:
    k = _index(lines, lambda ln: ln.split("#")[0].strip() == "Atoms")
    end = _index(lines, lambda ln: ln.strip() == "Velocities")
    return "\n".join(lines[:k] + lines[end:]) + "\n"


def truncate(lines: list[str]) -> bytes:
    data = ("\n".join(lines) + "\n").encode()
    return data[: len(data) // 2]


def non_utf8(lines: list[str]) -> bytes:
    data = ("\n".join(lines) + "\n").encode()
    first, _, rest = data.partition(b"\n")
    return first + b" (caf\xe9, \xff\xfe latin-1 bytes)\n" + rest


# ---- campaign specs ----

SPEC_TOP = {"name": '"t"', "output": '"camp"', "n": "32", "samples": "1", "seeds": "3", "series": '["A"]'}
SPEC_PRESSURE = {"levels": "[1e4]", "prep": "1e4"}
SPEC_MEASURE = {"analyse": "true", "moduli": "false"}


def spec_toml(top: dict | None = None, pressure: dict | None = None, measure: dict | None = None,
              extra: str = "") -> str:  # fmt: skip
    """A small valid spec (n = 32, seed 3, one sample, one level: ~10 s), with keys overridden (None removes one)."""

    def merge(base: dict, over: dict | None) -> dict:
        d = dict(base)
        for k, v in (over or {}).items():
            if v is None:
                d.pop(k, None)
            else:
                d[k] = v
        return d

    lines = [f"{k} = {v}" for k, v in merge(SPEC_TOP, top).items()]
    lines += ["", "[pressure]", *(f"{k} = {v}" for k, v in merge(SPEC_PRESSURE, pressure).items())]
    m = merge(SPEC_MEASURE, measure)
    if m:
        lines += ["", "[measure]", *(f"{k} = {v}" for k, v in m.items())]
    if extra:
        lines += ["", extra]
    return "\n".join(lines) + "\n"


def spec_case(cid: str, about: str, names: tuple[str, ...], content: str | bytes, slow: bool = False) -> Case:
    setup = raw("spec.toml", content) if isinstance(content, bytes) else text("spec.toml", content)
    return Case(cid, ["campaign", "spec.toml", "--workers", "0"], about, names, (setup,), slow=slow)


# ---- the list ----


def build_cases() -> list[Case]:
    cases: list[Case] = []
    add = cases.append

    # 1. output paths (checked only after the work?)
    file_cmds = {
        "prepare": (["prepare", "--series", "A", "--n", "32", "--seed", "3"], (), True),
        "compress": (["compress", "base.h5", "-p", "12000"], ("base",), False),
        "export": (["export", "base.h5", "-f", "lammps-data"], ("base",), False),
        "import": (["import", "base.data"], ("data",), False),
    }
    for cmd, (args, needs, slow) in file_cmds.items():
        setup0 = tuple(copy(x, {"base": "base.h5", "data": "base.data"}[x]) for x in needs)
        ext = ".data" if cmd == "export" else ".h5"
        missing = f"/nonexistent_hostile_{cmd}/x{ext}"
        add(Case(f"out-{cmd}-missing-dir", [*args, "-o", missing], f"{cmd}: -o into a folder that does not exist",
                 OUTPUT_NAMES + (missing, "/nonexistent_hostile_"), setup0, watch=(str(Path(missing).parent),),
                 needs=needs, slow=slow))  # fmt: skip
        add(Case(f"out-{cmd}-parent-file", [*args, "-o", f"afile.txt/x{ext}"],
                 f"{cmd}: -o whose parent is a regular file (unwritable even for root)",
                 OUTPUT_NAMES + (f"afile.txt/x{ext}", "afile.txt"), (*setup0, text("afile.txt", "a file\n")),
                 needs=needs, slow=slow))  # fmt: skip
        add(Case(f"out-{cmd}-is-dir", [*args, "-o", "adir"], f"{cmd}: -o names an existing folder",
                 OUTPUT_NAMES + ("adir",), (*setup0, mkdir("adir")), needs=needs, slow=slow))  # fmt: skip
    dir_cmds = {
        "cycle": (["cycle", "base.h5", "--levels", "12000"], (copy("base", "base.h5"),), ("base",), False),
        "triaxial": (["triaxial", "base.h5", "--max-strain", "1e-4"], (copy("base", "base.h5"),), ("base",), False),
        "campaign": (["campaign", "spec.toml", "--workers", "0"], (text("spec.toml", spec_toml()),), (), True),
        "figures": (["figures", "camp"], (copy("camp", "camp"),), ("camp",), False),
    }
    for cmd, (args, setup0, needs, slow) in dir_cmds.items():
        proc = f"/proc/hostile_{cmd}/out"
        add(Case(f"out-{cmd}-proc", [*args, "-o", proc], f"{cmd}: -o folder under /proc (cannot be created)",
                 OUTPUT_NAMES + (proc, "/proc/"), setup0, needs=needs, slow=slow))  # fmt: skip
        add(Case(f"out-{cmd}-parent-file", [*args, "-o", "afile.txt/out"],
                 f"{cmd}: -o folder whose parent is a regular file", OUTPUT_NAMES + ("afile.txt/out", "afile.txt"),
                 (*setup0, text("afile.txt", "a file\n")), needs=needs, slow=slow))  # fmt: skip
        add(Case(f"out-{cmd}-is-file", [*args, "-o", "afile.txt"], f"{cmd}: -o folder that is an existing regular file",
                 OUTPUT_NAMES + ("afile.txt",), (*setup0, text("afile.txt", "a file\n")), needs=needs,
                 slow=slow))  # fmt: skip

    # 2. export over its own source / over an existing file
    add(Case("export-onto-source", ["export", "s.h5", "-f", "hdf5", "-o", "s.h5"],
             "export -f hdf5 whose -o is the source state itself", OUTPUT_NAMES + ("s.h5", "source"),
             (copy("base", "s.h5"),), needs=("base",)))  # fmt: skip
    add(Case("export-existing-no-force", ["export", "base.h5", "-o", "existing.data"],
             "export onto an existing file without --force", OUTPUT_NAMES + ("existing.data", "--force"),
             (copy("base", "base.h5"), text("existing.data", "precious, not a LAMMPS file\n")),
             needs=("base",)))  # fmt: skip

    # 3. loaded states that are not sensible
    per_cmd = {
        "analyse": ["analyse", "bad.h5"],
        "moduli": ["moduli", "bad.h5"],
        "export": ["export", "bad.h5", "-f", "lammps-data", "-o", "bad.data"],
        "cycle": ["cycle", "bad.h5", "--levels", "10000", "-o", "cyc"],
        "triaxial": ["triaxial", "bad.h5", "--max-strain", "1e-4", "-o", "tri"],
    }
    for mid, (what, mutate, names) in STATE_MUTATIONS.items():
        cmds = per_cmd if mid in ACCEPTANCE_MUTATIONS else {"analyse": per_cmd["analyse"]}
        for cmd, args in cmds.items():
            add(Case(f"state-{mid}-{cmd}", list(args), f"{cmd} of a state with a {what}", names,
                     (h5("bad.h5", mutate),), needs=("base",), slow=cmd in ("cycle", "triaxial")))  # fmt: skip

    # 4. LAMMPS import
    lmp = {
        "atoms-float": ("header '300.0 atoms'", atoms_count("300.0"), ("atoms", "300.0")),
        "x-nan": ("NaN x coordinate", edit_token("Atoms", 4, "nan"), ("x", "coordinate", "coordinates") + POS),
        "y-inf": ("inf y coordinate", edit_token("Atoms", 5, "inf"), ("y", "coordinate", "coordinates") + POS),
        "vel-nan": ("NaN velocity", edit_token("Velocities", 1, "nan"), ("vx", "velocity", "velocities",
                                                                          "Velocities")),
        "box-1e6": ("a 1e6 m box", huge_box, ("box", "xhi", "xlo xhi", "L")),
        "no-atoms": ("no Atoms section", drop_atoms, ("Atoms",)),
        "truncated": ("file cut in the middle of the Atoms section", truncate, ("Atoms", "truncated", "in.data")),
        "diameter-neg": ("negative diameter", edit_token("Atoms", 2, "-0.001"), ("diameter",)),
        "non-utf8": ("non-UTF-8 bytes in the title line", non_utf8, ("in.data", "UTF-8", "utf-8", "encoding")),
    }  # fmt: skip
    for lid, (what, mutate, names) in lmp.items():
        add(Case(f"import-{lid}", ["import", "in.data", "-o", "out.h5"], f"import of a LAMMPS data file with {what}",
                 names, (lammps("in.data", mutate),), needs=("data",),
                 slow=lid == "box-1e6"))  # fmt: skip

    # 5. inf / nan / negative values through range checks
    prep = ["prepare", "--series", "A", "--n", "32", "-o", "x.h5"]
    press = ("pressure", "-p", "--pressure")
    add(Case("prepare-p-inf", [*prep, "--seed", "3", "-p", "inf"], "prepare at P = inf", press, slow=True))
    add(Case("prepare-p-nan", [*prep, "--seed", "3", "-p", "nan"], "prepare at P = nan", press, slow=True))
    add(Case("prepare-p-neg", [*prep, "--seed", "3", "-p", "-5"], "prepare at P = -5 Pa", press, slow=True))
    add(Case("prepare-seed-neg", [*prep, "--seed", "-1"], "prepare with seed -1", ("seed", "--seed"), slow=True))
    add(Case("compress-inertia-inf", ["compress", "base.h5", "-p", "12000", "--inertia", "inf", "-o", "c.h5"],
             "compress with inertia bound inf", ("inertia", "--inertia"), (copy("base", "base.h5"),),
             needs=("base",)))  # fmt: skip
    add(Case("cycle-p-max-inf", ["cycle", "base.h5", "--p-max", "inf", "-o", "cyc"], "cycle up to --p-max inf",
             ("p_max", "--p-max", "p-max"), (copy("base", "base.h5"),), needs=("base",), slow=True))  # fmt: skip

    # 6. sizes
    nn = ("n", "--n")
    add(Case("prepare-n-1e9", ["prepare", "--series", "A", "--n", "1000000000", "-o", "x.h5"],
             "prepare 10^9 beads (memory)", nn, slow=True))  # fmt: skip
    add(Case("prepare-n-0", ["prepare", "--series", "A", "--n", "0", "-o", "x.h5"], "prepare 0 beads", nn))
    add(Case("prepare-n-1", ["prepare", "--series", "A", "--n", "1", "-o", "x.h5"], "prepare 1 bead", nn, slow=True))
    add(spec_case("spec-samples-1e8", "spec with samples = 100000000", ("samples",),
                  spec_toml({"samples": "100000000"}), slow=True))  # fmt: skip
    add(spec_case("spec-n-1e300", "spec with n = 1e300", ("n",), spec_toml({"n": "1e300"}), slow=True))
    add(spec_case("spec-n-4.5", "spec with n = 4.5", ("n",), spec_toml({"n": "4.5"})))

    # 7. the spec validator
    add(spec_case("spec-samples-inf", "spec with samples = inf (integer key)", ("samples",),
                  spec_toml({"samples": "inf"})))  # fmt: skip
    add(spec_case("spec-n-nan", "spec with n = nan (integer key)", ("n",), spec_toml({"n": "nan"})))
    add(spec_case("spec-per-decade-inf", "spec with pressure.per_decade = inf", ("per_decade", "pressure.per_decade"),
                  spec_toml(pressure={"levels": None, "preset": '"compression"', "start": "1e4", "peak": "1e5",
                                      "per_decade": "inf"})))  # fmt: skip
    add(
        spec_case(
            "spec-start-gt-peak",
            "spec with pressure.start = 1 MPa > peak = 100 kPa",
            ("start", "peak", "pressure.start", "pressure.peak"),
            spec_toml(pressure={"levels": None, "preset": '"compression"', "start": "1e6", "peak": "1e5"}),
        )
    )
    add(spec_case("spec-prepare-colon", "spec with protocol.prepare = ':'", ("prepare", "protocol.prepare"),
                  spec_toml(extra='[protocol]\nprepare = ":"')))  # fmt: skip
    add(spec_case("spec-non-utf8", "spec file with non-UTF-8 bytes", ("spec.toml",),
                  b"# caf\xe9 \xff\xfe\n" + spec_toml().encode()))  # fmt: skip
    add(spec_case("spec-invalid-toml", "spec that is not valid TOML", ("spec.toml", "TOML"),
                  spec_toml().replace("n = 32", "n = = 32")))  # fmt: skip
    add(spec_case("spec-unknown-key", "spec with an unknown top-level key", ("colour",),
                  spec_toml({"colour": '"red"'})))  # fmt: skip
    add(spec_case("spec-eq-tol-str", "spec with [measure.moduli] eq_tol = \"big\"", ("eq_tol", "measure.moduli.eq_tol"),
                  spec_toml(measure={"moduli": None}, extra='[measure.moduli]\neq_tol = "big"'),
                  slow=True))  # fmt: skip
    add(spec_case("spec-samples-neg", "spec with samples = -3", ("samples",), spec_toml({"samples": "-3"})))
    add(spec_case("spec-unknown-series", "spec with series = [\"Q\"]", ("series", "Q"),
                  spec_toml({"series": '["Q"]'})))  # fmt: skip
    add(Case("spec-missing-file", ["campaign", "nothere.toml", "--workers", "0"], "campaign of a spec that is absent",
             ("nothere.toml", "spec")))  # fmt: skip

    # 8. smaller ones
    add(Case("export-gsd-missing", ["export", "base.h5", "-f", "gsd", "-o", "s.gsd"],
             "export -f gsd without the gsd package", ("gsd",), (copy("base", "base.h5"),), needs=("base",),
             na_if="gsd"))  # fmt: skip
    add(
        Case(
            "figures-not-campaign",
            ["figures", "notcamp"],
            "figures of a folder that is not a campaign",
            ("notcamp", "results", "campaign"),
            (mkdir("notcamp"), text("notcamp/readme.txt", "not a campaign\n")),
        )
    )
    add(Case("cycle-levels-typo-rerun", ["cycle", "base.h5", "--levels", "12000,1.5e4x", "-o", "cyc"],
             "cycle --levels with a typo, then the corrected rerun (must not be refused)", ("levels", "--levels"),
             (copy("base", "base.h5"),), then=["cycle", "base.h5", "--levels", "12000,15000", "-o", "cyc"],
             needs=("base",)))  # fmt: skip
    add(Case("cycle-levels-inf-rerun", ["cycle", "base.h5", "--levels", "12000,inf", "-o", "cyc"],
             "cycle --levels with inf, then the corrected rerun (must not be refused)", ("levels", "--levels"),
             (copy("base", "base.h5"),), then=["cycle", "base.h5", "--levels", "12000,15000", "-o", "cyc"],
             needs=("base",), slow=True))  # fmt: skip
    add(Case("infer-vp-negative", ["infer", "--pressure", "1e5", "--vp", "-300", "--vs", "200"],
             "infer with a negative P-wave speed", ("vp", "--vp", "VP")))  # fmt: skip
    add(Case("infer-vp-nan", ["infer", "--pressure", "1e5", "--vp", "nan", "--vs", "200"],
             "infer with a NaN P-wave speed", ("vp", "--vp", "VP")))  # fmt: skip
    add(Case("moduli-missing-file", ["moduli", "nothere.h5"], "moduli of a file that is absent",
             ("nothere.h5",) + STATE_NAMES))  # fmt: skip
    add(Case("moduli-not-hdf5", ["moduli", "notes.h5"], "moduli of a text file", ("notes.h5",) + STATE_NAMES,
             (text("notes.h5", "these are notes, not HDF5\n"),)))  # fmt: skip
    add(Case("moduli-empty-file", ["moduli", "empty.h5"], "moduli of an empty file", ("empty.h5",) + STATE_NAMES,
             (raw("empty.h5", b""),)))  # fmt: skip
    return cases


# ---------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------

ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]|\x1b\][^\x07]*\x07")
PROGRESS = re.compile(
    r"\b\d+\s+steps\b|^\s*\[[^\]\n]+\] step \d+|━+\s+\d+%|\d+%\|| it/s\b|^resuming after level|^level \d+:", re.M
)
#: a catch-all wrapper of an unexpected exception is one line, but not a validation of the input
INTERNAL = re.compile(r"\binternal error\b", re.I)
WRAPPER = (
    "import os, resource, sys\n"
    "m = int(sys.argv[1])\n"
    "if m > 0:\n"
    "    resource.setrlimit(resource.RLIMIT_AS, (m, m))\n"
    "os.execv(sys.argv[2], sys.argv[2:])\n"
)
_RUNNING: set[subprocess.Popen] = set()
_LOCK = threading.Lock()
#: set on Ctrl-C: no new command starts
_STOP = threading.Event()


@dataclasses.dataclass
class Step:
    args: list[str]
    rc: int | None
    stdout: str
    stderr: str
    wall: float
    timed_out: bool


@dataclasses.dataclass
class Result:
    case: Case
    verdict: str
    steps: list[Step] = dataclasses.field(default_factory=list)
    message: str = ""
    work: list[str] = dataclasses.field(default_factory=list)
    reasons: list[str] = dataclasses.field(default_factory=list)

    @property
    def rc(self) -> str:
        if not self.steps:
            return "-"
        s = self.steps[0]
        out = "timeout" if s.timed_out else str(s.rc)
        if len(self.steps) > 1:
            t = self.steps[1]
            out += " → " + ("timeout" if t.timed_out else str(t.rc))
        return out


#: prepended to the children's PYTHONPATH (--src: run another checkout's beadpack)
_SRC: list[str] = []


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    if _SRC:
        env["PYTHONPATH"] = os.pathsep.join([*_SRC, *filter(None, [env.get("PYTHONPATH")])])
    for k in ("FORCE_COLOR", "CLICOLOR_FORCE"):
        env.pop(k, None)
    env.update({
        "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
        "NO_COLOR": "1", "TERM": "dumb", "COLUMNS": "4000", "PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg",
    })  # fmt: skip
    return env


def _kill_group(p: subprocess.Popen) -> None:
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError, OSError):
        pass


def run_step(exe: str, args: Sequence[str], cwd: Path, timeout: float, mem_bytes: int) -> Step:
    """Run ``beadpack ARGS`` in its own process group, under an address-space limit; kill the group on timeout."""
    cmd = [sys.executable, "-c", WRAPPER, str(mem_bytes), exe, *args]
    if _STOP.is_set():
        return Step(list(args), None, "", "harness: interrupted before the start", 0.0, False)
    t0 = time.perf_counter()
    try:
        p = subprocess.Popen(cmd, cwd=cwd, env=child_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, start_new_session=True)  # fmt: skip
    except OSError as exc:
        return Step(list(args), None, "", f"harness: cannot start {exe}: {exc}", 0.0, False)
    with _LOCK:
        _RUNNING.add(p)
    timed_out = False
    try:
        try:
            out, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            _kill_group(p)
            try:
                out, err = p.communicate(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                out, err = b"", b"(output lost: pipes still open after the kill)"
    finally:
        _kill_group(p)  # strays (worker processes) of a finished command
        with _LOCK:
            _RUNNING.discard(p)
    wall = time.perf_counter() - t0
    dec = lambda b: ANSI.sub("", (b or b"").decode("utf-8", errors="replace"))  # noqa: E731
    return Step(list(args), p.returncode, dec(out), dec(err), wall, timed_out)


def snapshot(folder: Path) -> dict[str, tuple]:
    snap: dict[str, tuple] = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            full = Path(dirpath) / name
            try:
                st = full.lstat()
            except OSError:
                continue
            rel = str(full.relative_to(folder))
            snap[rel] = ("d",) if full.is_dir() else ("f", st.st_size, st.st_mtime_ns)
    return snap


def diff(before: dict[str, tuple], after: dict[str, tuple]) -> list[str]:
    out = [f"+{k}" for k in sorted(after.keys() - before.keys())]
    out += [f"-{k}" for k in sorted(before.keys() - after.keys())]
    out += [f"~{k}" for k in sorted(before.keys() & after.keys()) if before[k] != after[k]]
    return out


def lines_of(step: Step) -> list[str]:
    txt = step.stderr + "\n" + step.stdout
    return [ln.strip() for ln in re.split(r"[\r\n]+", txt) if ln.strip()]


def pick_message(step: Step) -> str:
    lines = lines_of(step)
    if not lines:
        return "(no output)"
    txt = step.stderr + "\n" + step.stdout
    if "Traceback" in txt:
        exc = [ln for ln in lines if re.match(r"^[A-Za-z_][\w.]*(Error|Exception|Exit|Interrupt|Warning)\b", ln)]
        return "Traceback … " + (exc[-1] if exc else lines[-1])
    err = [ln for ln in lines if re.match(r"^(error|Error)\b", ln) or "Invalid value" in ln or "No such" in ln]
    return err[0] if err else lines[0]


def names_parameter(line: str, names: Sequence[str]) -> bool:
    """Does ``line`` name one of ``names``?  A one-letter name (n, L, x) counts only as ``n =``, ``L[0]`` or ``'n'``."""
    for tok in names:
        t = re.escape(tok)
        if len(tok) == 1:
            pat = rf"(?<![A-Za-z0-9_.]){t}\s*(=|\[)|['\"`]{t}['\"`]"
        else:
            pat = rf"(?<![A-Za-z0-9_]){t}(?![A-Za-z0-9_])"
        if re.search(pat, line, re.I if len(tok) > 2 else 0):
            return True
    return False


def resolve_args(args: list[str], options: dict[str, set[str]]) -> list[str]:
    """Spell ``-o`` the way the command accepts it today (``-o``, else ``--output``, else ``--out``)."""
    opts = options.get(args[0]) if args else None
    if not opts or "-o" in opts:
        return list(args)
    alt = next((o for o in ("--output", "--out") if o in opts), "-o")
    return [alt if a == "-o" else a for a in args]


def run_case(case: Case, assets: Assets, cfg: argparse.Namespace) -> Result:
    try:
        return _run_case(case, assets, cfg)
    except Exception as exc:  # the harness never crashes on one case
        return Result(case, "NOT RUN", message=f"harness error: {type(exc).__name__}: {exc}",
                      reasons=[f"harness error: {exc}"])  # fmt: skip


def _run_case(case: Case, assets: Assets, cfg: argparse.Namespace) -> Result:
    if case.na_if == "gsd" and assets.has_gsd:
        return Result(case, "n/a", message="gsd is installed: the case does not apply", reasons=["gsd installed"])
    missing = [n for n in case.needs if n not in assets.files]
    if missing:
        why = "; ".join(f"{n}: {assets.errors.get(n, 'not built')}" for n in missing)
        return Result(case, "NOT RUN", message=f"fixture missing ({why})"[:300], reasons=[f"fixture missing: {why}"])
    d = Path(tempfile.mkdtemp(prefix=f"{case.id}-", dir=assets.root / "cases"))
    for s in case.setup:
        s(d, assets)
    watched_before = {w: os.path.lexists(w) for w in case.watch}
    before = snapshot(d)
    try:
        s1 = run_step(cfg.beadpack, resolve_args(case.args, assets.options), d, cfg.timeout, cfg.mem_bytes)
        after = snapshot(d)
        steps = [s1]
        if case.then is not None:
            steps.append(run_step(cfg.beadpack, resolve_args(case.then, assets.options), d, cfg.timeout,
                                  cfg.mem_bytes))  # fmt: skip
    finally:
        created = [w for w, was in watched_before.items() if not was and os.path.lexists(w)]
        for w in created:  # clean up what a hostile run made outside its folder
            if Path(w).name.startswith("nonexistent_hostile_"):
                shutil.rmtree(w, ignore_errors=True)
    res = Result(case, "clean", steps=steps, message=pick_message(s1))
    txt = s1.stderr + "\n" + s1.stdout
    lines = lines_of(s1)
    # a loaded machine slows the start of every command: count only the time beyond a bare failing start
    limit = cfg.work_seconds + (assets.startup or 0.0)
    if s1.wall > limit:
        res.work.append(f"work ({s1.wall:.0f} s > {limit:.0f} s)")
    m = PROGRESS.search(txt)
    if m:
        res.work.append(f"progress text ({m.group(0).strip()!r})")
    changes = diff(before, after)
    if changes:
        shown = ", ".join(changes[:3]) + (f" (+{len(changes) - 3})" if len(changes) > 3 else "")
        res.work.append(f"wrote {shown}")
    if created:
        res.work.append("created " + ", ".join(created))
    r = res.reasons
    if s1.timed_out:
        r.append(f"timeout after {cfg.timeout:g} s (killed)")
    elif s1.rc == 0:
        r.append("accepted (exit 0)")
    elif s1.rc is None or s1.rc < 0:
        r.append(f"died (exit {s1.rc})")
    if "Traceback" in txt:
        r.append("traceback")
    if len(lines) != 1:
        r.append(f"{len(lines)} output lines")
    if lines and not names_parameter(res.message, case.names):
        r.append("message does not name the parameter")
    if not lines:
        r.append("no message")
    if INTERNAL.search(res.message):
        r.append("generic internal-error fallback, not a validation message")
    if res.work:
        r.append("work/write first")
    if len(steps) > 1:
        s2 = steps[1]
        if s2.timed_out or s2.rc != 0 or "Traceback" in s2.stderr + s2.stdout:
            why = "timeout" if s2.timed_out else f"exit {s2.rc}"
            r.append(f"corrected rerun refused ({why}: {pick_message(s2)[:80]})")
    if r:
        res.verdict = "NOT CLEAN"
    if not cfg.keep:
        shutil.rmtree(d, ignore_errors=True)
    return res


# ---------------------------------------------------------------------------
# fixtures
# ---------------------------------------------------------------------------


def read_options(exe: str, commands: Sequence[str], root: Path, mem_bytes: int) -> dict[str, set[str]]:
    """The options each command accepts today, from its --help."""
    out: dict[str, set[str]] = {}
    for c in commands:
        s = run_step(exe, [c, "--help"], root, 60, mem_bytes)
        if s.rc == 0:
            out[c] = set(re.findall(r"(?<![\w-])(--?[A-Za-z][\w-]*)", s.stdout + s.stderr))
    return out


def startup_time(exe: str, root: Path, mem_bytes: int) -> float | None:
    """Median wall time of ``beadpack moduli MISSING`` (fails at once) over three runs."""
    walls = sorted(run_step(exe, ["moduli", "no_such_state.h5"], root, 60, mem_bytes).wall for _ in range(3))
    return walls[1]


def build_fixtures(assets: Assets, needs: set[str], cfg: argparse.Namespace) -> None:
    exe, root = cfg.beadpack, assets.root
    fx = root / "fixtures"
    fx.mkdir()
    log = lambda msg: print(f"[fixtures] {msg}", file=sys.stderr, flush=True)  # noqa: E731

    def base() -> None:
        if cfg.base:
            shutil.copy2(cfg.base, fx / "base.h5")
            assets.files["base"] = fx / "base.h5"
            log(f"base state copied from {cfg.base}")
        else:
            for n, seed in ((cfg.base_n, 1), (32, 3)):  # the fallback is small and fast
                t0 = time.perf_counter()
                s = run_step(exe, ["prepare", "--series", "A", "--n", str(n), "--seed", str(seed), "-o", "base.h5",
                                   "--quiet"], fx, cfg.fixture_timeout, cfg.mem_bytes)  # fmt: skip
                if s.rc == 0 and (fx / "base.h5").exists():
                    assets.files["base"] = fx / "base.h5"
                    log(f"base state: prepare --series A --n {n} --seed {seed} ({time.perf_counter() - t0:.0f} s)")
                    break
                assets.errors["base"] = f"prepare --n {n} --seed {seed} failed: {pick_message(s)}"
                log(assets.errors["base"])
                (fx / "base.h5").unlink(missing_ok=True)
        if "base" in assets.files and "data" in needs:
            s = run_step(exe, ["export", "base.h5", "--format", "lammps-data", "-o", "base.data"], fx, 120,
                         cfg.mem_bytes)  # fmt: skip
            if s.rc == 0 and (fx / "base.data").exists():
                assets.files["data"] = fx / "base.data"
            else:
                assets.errors["data"] = f"export failed: {pick_message(s)}"
        elif "data" in needs:
            assets.errors["data"] = "no base state"
        if "base" in assets.files:
            # compile (and cache) the numba kernels once, so that JIT time is not counted as a case's work
            t0 = time.perf_counter()
            for args in (["analyse", "base.h5"], ["moduli", "base.h5"], ["import", "base.data", "-o", "warm.h5"],
                         ["cycle", "base.h5", "--levels", "12000", "-o", "warm_cycle"],
                         ["triaxial", "base.h5", "--max-strain", "1e-4", "-o", "warm_triaxial"]):  # fmt: skip
                if args[1] != "base.data" or "data" in assets.files:
                    run_step(exe, args, fx, cfg.fixture_timeout, cfg.mem_bytes)
            log(f"warm-up runs ({time.perf_counter() - t0:.0f} s)")

    def camp() -> None:
        cd = fx / "campaign"
        cd.mkdir()
        (cd / "spec.toml").write_text(spec_toml())
        s = run_step(exe, ["campaign", "spec.toml", "--workers", "0", "--no-progress"], cd, cfg.fixture_timeout,
                     cfg.mem_bytes)  # fmt: skip
        if s.rc == 0 and (cd / "camp").is_dir():
            assets.files["camp"] = cd / "camp"
            log(f"campaign fixture ({s.wall:.0f} s)")
        else:
            assets.errors["camp"] = f"campaign failed: {pick_message(s)}"
            log(assets.errors["camp"])

    def gsd() -> None:
        py = Path(exe).with_name("python")
        py = str(py) if py.exists() else sys.executable
        try:
            r = subprocess.run([py, "-c", "import gsd"], capture_output=True, timeout=60, env=child_env())
            assets.has_gsd = r.returncode == 0
        except (OSError, subprocess.SubprocessError):
            assets.has_gsd = False

    def options() -> None:
        cmds = ["prepare", "compress", "cycle", "analyse", "moduli", "triaxial", "export", "import", "campaign",
                "figures", "infer"]  # fmt: skip
        assets.options.update(read_options(exe, cmds, fx, cfg.mem_bytes))
        assets.startup = startup_time(exe, fx, cfg.mem_bytes)

    jobs = [options, gsd]
    if needs & {"base", "data"}:
        jobs.append(base)
    if "camp" in needs:
        jobs.append(camp)
    with cf.ThreadPoolExecutor(max_workers=max(2, cfg.jobs)) as pool:
        futs = {pool.submit(j): j.__name__ for j in jobs}
        for fut in cf.as_completed(futs):
            try:
                fut.result()
            except Exception as exc:
                assets.errors.setdefault(futs[fut], f"{type(exc).__name__}: {exc}")
                log(f"{futs[fut]} failed: {exc}")
    if needs & {"base", "data"} and "base" not in assets.files:
        assets.errors.setdefault("data", "no base state")


# ---------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------


def _cell(s: str, limit: int | None = None) -> str:
    s = " ".join(s.split())
    if limit and len(s) > limit:
        s = s[: limit - 1] + "…"
    return s.replace("|", "\\|")


def command_line(args: Sequence[str]) -> str:
    return "beadpack " + shlex.join(args)


def provenance(cfg: argparse.Namespace) -> str:
    """Which code ran: the --src folder or the checkout of the harness (commit, uncommitted files); read-only git."""
    where = Path(_SRC[0]) if _SRC else Path(__file__).resolve().parents[1]
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}  # no index refresh: the harness never writes to git

    def git(*args: str) -> str | None:
        try:
            r = subprocess.run(["git", "-C", str(where), *args], capture_output=True, text=True, timeout=30, env=env)
        except (OSError, subprocess.SubprocessError):
            return None
        return r.stdout.strip() if r.returncode == 0 else None

    head = git("rev-parse", "--short", "HEAD")
    label = f", {cfg.label}" if cfg.label else ""
    if head is None:
        return f"beadpack from `{where}`{label}"
    dirty = git("status", "--porcelain", "--untracked-files=no")
    n = len(dirty.splitlines()) if dirty else 0
    return f"beadpack from `{where}` at commit {head}" + (f" with {n} uncommitted tracked changes" if n else "") + label


def markdown(results: list[Result], cfg: argparse.Namespace, seconds: float, startup: float | None = None,
             planned: int | None = None) -> str:  # fmt: skip
    n = len(results)
    k = sum(r.verdict == "clean" for r in results)
    bad = [r for r in results if r.verdict == "NOT CLEAN"]
    other = [r for r in results if r.verdict not in ("clean", "NOT CLEAN")]
    head = [
        "# Hostile inputs through the beadpack CLI",
        "",
        f"Generated by `benchmarks/hostile_inputs.py` on {_dt.datetime.now().isoformat(timespec='seconds')} "
        f"({seconds:.0f} s, --jobs {cfg.jobs}, per-case timeout {cfg.timeout:g} s, work threshold "
        f"{cfg.work_seconds:g} s, address-space limit {cfg.mem_gb:g} GiB per command; {provenance(cfg)})."
        + (f" **Interrupted: {n} of {planned} cases ran.**" if planned and planned > n else ""),
        "",
        "A case is clean when it exits non-zero with one output line that names the parameter, no traceback, no "
        "work or write first, and the message is not a catch-all 'internal error: ...' (work: progress text, or a "
        "wall time over the threshold plus the time of a command that fails at once; write: any file created, "
        "changed or removed in the case's folder, or a named path outside it created)."
        + (
            f" The wall time of the first command is in brackets; one that fails at once takes about {startup:.1f} s "
            "here."
            if startup
            else ""
        ),
        "",
        "| id | command | exit | message | work/write first? | verdict |",
        "|---|---|---|---|---|---|",
    ]
    rows = []
    for r in results:
        cmd = command_line(r.case.args) + (f" ; then {command_line(r.case.then)}" if r.case.then else "")
        wall = f" ({r.steps[0].wall:.1f} s)" if r.steps else ""
        work = ("; ".join(r.work) if r.work else ("-" if not r.steps else "no")) + wall
        rows.append(f"| {r.case.id} | `{_cell(cmd)}` | {r.rc} | {_cell(r.message, 110)} | {_cell(work, 70)} "
                    f"| {r.verdict} |")  # fmt: skip
    tail = ["", f"**{n} cases, {k} clean** ({len(bad)} NOT CLEAN" + (f", {len(other)} n/a or not run)" if other
                                                                       else ")")]  # fmt: skip
    if bad or other:
        tail += ["", "## Why not clean", ""]
        for r in bad + other:
            wall = ", ".join(f"{s.wall:.1f} s" for s in r.steps)
            tail.append(f"- **{r.case.id}** ({r.case.about}{'; ' + wall if wall else ''}): {'; '.join(r.reasons)}")
    return "\n".join(head + rows + tail) + "\n"


# ---------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------


def select(cases: list[Case], only: str | None) -> list[Case]:
    if not only:
        return cases
    pats = [p.strip() for p in only.split(",") if p.strip()]

    def hit(cid: str) -> bool:
        return any(fnmatch.fnmatchcase(cid, p) if any(c in p for c in "*?[") else p in cid for p in pats)

    return [c for c in cases if hit(c.id)]


def default_beadpack() -> str:
    here = Path(sys.executable).with_name("beadpack")
    if here.exists():
        return str(here)
    venv = Path(__file__).resolve().parents[1] / ".venv" / "bin" / "beadpack"
    if venv.exists():
        return str(venv)
    return shutil.which("beadpack") or "beadpack"


def check_output_path(path: Path | None) -> str | None:
    """The harness checks its own -o before any work (what it asks of beadpack)."""
    if path is None:
        return None
    if path.is_dir():
        return f"--output {path} is a folder; give a file name"
    parent = path.parent
    for p in [parent, *parent.parents]:
        if p.exists():
            if not p.is_dir():
                return f"--output {path}: {p} is not a folder"
            if not os.access(p, os.W_OK | os.X_OK):
                return f"--output {path}: folder {p} is not writable"
            break
    return None


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--output", "-o", type=Path, help="write the Markdown table here")
    ap.add_argument("--only", help="comma-separated substrings or glob patterns of case ids")
    ap.add_argument("--jobs", "-j", type=int, default=1, help="cases run in parallel (thread pool)")
    ap.add_argument("--timeout", type=float, default=60.0, help="per-case timeout in s (default 60)")
    ap.add_argument("--work-seconds", type=float, default=20.0, help="time beyond a failing start that is work")
    ap.add_argument("--mem-gb", type=float, default=8.0, help="address-space limit of each command (0: none)")
    ap.add_argument("--beadpack", default=default_beadpack(), help="the beadpack executable")
    ap.add_argument("--src", type=Path, help="import beadpack from this folder (PYTHONPATH) instead")
    ap.add_argument("--label", help="what code this is, for the report header (e.g. with --src)")
    ap.add_argument("--base", type=Path, help="reuse this valid state instead of preparing one")
    ap.add_argument("--base-n", type=int, default=64, help="beads of the prepared base state (default 64)")
    ap.add_argument("--fixture-timeout", type=float, default=600.0, help="timeout of each fixture command")
    ap.add_argument("--keep", action="store_true", help="keep the temporary folders")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    cfg = ap.parse_args(argv)
    cfg.jobs = max(1, cfg.jobs)
    cfg.mem_bytes = int(cfg.mem_gb * 2**30)
    if cfg.src is not None:
        if not (cfg.src / "beadpack").is_dir():
            print(f"error: --src {cfg.src} holds no beadpack package", file=sys.stderr)
            return 2
        _SRC[:] = [str(cfg.src.resolve())]

    cases = select(build_cases(), cfg.only)
    if cfg.list:
        for c in cases:
            print(f"{c.id:32s} {command_line(c.args)}")
        print(f"{len(cases)} cases")
        return 0
    if not cases:
        print(f"error: --only {cfg.only!r} matches no case (see --list)", file=sys.stderr)
        return 2
    problem = check_output_path(cfg.output)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    if cfg.base is not None and not cfg.base.is_file():
        print(f"error: --base {cfg.base} is not a file", file=sys.stderr)
        return 2

    t0 = time.perf_counter()
    root = Path(tempfile.mkdtemp(prefix="beadpack-hostile-"))
    (root / "cases").mkdir()
    assets = Assets(root)
    results: dict[str, Result] = {}
    try:
        needs = {n for c in cases for n in c.needs}
        if "data" in needs:
            needs.add("base")
        build_fixtures(assets, needs, cfg)
        order = sorted(cases, key=lambda c: not c.slow)  # long ones first keep the pool busy
        done = 0
        pool = cf.ThreadPoolExecutor(max_workers=cfg.jobs)
        try:
            futs = {pool.submit(run_case, c, assets, cfg): c for c in order}
            for fut in cf.as_completed(futs):
                c = futs[fut]
                try:
                    r = fut.result()
                except Exception as exc:  # run_case catches everything; belt and braces
                    r = Result(c, "NOT RUN", message=f"harness error: {exc}", reasons=[f"harness error: {exc}"])
                results[c.id] = r
                done += 1
                wall = sum(s.wall for s in r.steps)
                print(f"[{done}/{len(cases)}] {c.id}: {r.verdict} ({wall:.1f} s) {r.message[:90]}", file=sys.stderr,
                      flush=True)  # fmt: skip
        finally:
            if len(results) < len(cases):  # interrupted: stop the rest, kill what runs
                _STOP.set()
                pool.shutdown(wait=False, cancel_futures=True)
                with _LOCK:
                    for p in list(_RUNNING):
                        _kill_group(p)
            pool.shutdown(wait=True)
    except KeyboardInterrupt:
        _STOP.set()
        with _LOCK:
            for p in list(_RUNNING):
                _kill_group(p)
        print(f"interrupted: {len(results)} of {len(cases)} cases finished; writing those", file=sys.stderr)
    finally:
        if not cfg.keep:
            shutil.rmtree(root, ignore_errors=True)
        else:
            print(f"temporary folders kept in {root}", file=sys.stderr)

    ordered = [results[c.id] for c in cases if c.id in results]
    md = markdown(ordered, cfg, time.perf_counter() - t0, assets.startup, len(cases))
    print(md)
    if cfg.output is not None:
        try:
            cfg.output.parent.mkdir(parents=True, exist_ok=True)
            tmp = cfg.output.with_name(cfg.output.name + ".tmp")
            tmp.write_text(md)
            os.replace(tmp, cfg.output)
            print(f"wrote {cfg.output}", file=sys.stderr)
        except OSError as exc:
            print(f"error: cannot write --output {cfg.output}: {exc}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
