"""Count how often one ``moduli()`` call builds the contacts and finds the rattlers.

Wraps ``Packing.contacts`` and the rattler function with counters, replacing every
module-level alias of the rattler function (``from ... import rattlers`` copies the name
into each importing module), then runs one moduli call and prints the two counts.  Also
counts the contact subsets taken outside ``Packing.contacts`` (``Contacts.subset``: the
backbone, rebuilt by each stage that needs it before the network was shared).

    python benchmarks/count_network.py [STATE.h5]                       # this tree
    PYTHONPATH=/tmp/before/src python benchmarks/count_network.py       # the tree before the redesign

Default state: ``tests/golden/state_A.h5``.  Works on both layouts: the new one
(``beadpack.elastic.moduli``, ``beadpack.engine.network.rattlers``, options objects) and the old
one (``beadpack.elasticity.moduli``, ``beadpack.analysis.rattlers``, keyword flags).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_STATE = HERE.parent / "tests" / "golden" / "state_A.h5"


def _import_all(pkg) -> None:
    """Import every submodule of ``pkg`` so that each alias of the rattler function exists before patching."""
    for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
        if info.name.endswith(("cli", "__main__")):
            continue
        try:
            importlib.import_module(info.name)
        except Exception:  # noqa: BLE001 - an optional extra (plots, gsd) may be missing
            pass


def _layout():
    """(moduli call, Packing class, rattler function, loader) of the installed beadpack."""
    import beadpack

    _import_all(beadpack)
    try:
        from beadpack.elastic.moduli import moduli
        from beadpack.engine.network import rattlers
        from beadpack.engine.state import Packing
        from beadpack.io.hdf5 import load_packing

        def run(p):
            return moduli(p)

        return "new", run, Packing, rattlers, load_packing
    except ImportError:
        from beadpack.analysis import rattlers
        from beadpack.elasticity import moduli
        from beadpack.state import Packing

        from beadpack.io import load_packing

        def run(p):
            return moduli(p, frictionless=False, solver="auto")

        return "old", run, Packing, rattlers, load_packing


def count(state: Path) -> dict:
    name, run, Packing, rattlers, load = _layout()
    p = load(state)
    Contacts = type(p.contacts())
    counts = {"Packing.contacts": 0, "rattlers": 0, "Contacts.subset": 0}
    orig_contacts = Packing.contacts
    orig_subset = Contacts.subset
    inside = [0]

    def contacts(self, *a, **k):
        counts["Packing.contacts"] += 1
        inside[0] += 1
        try:
            return orig_contacts(self, *a, **k)
        finally:
            inside[0] -= 1

    def subset(self, mask):
        if not inside[0]:
            counts["Contacts.subset"] += 1
        return orig_subset(self, mask)

    def ratt(*a, **k):
        counts["rattlers"] += 1
        return rattlers(*a, **k)

    patched = []
    for mod in list(sys.modules.values()):
        if mod is None or not getattr(mod, "__name__", "").startswith("beadpack"):
            continue
        for attr, val in list(vars(mod).items()):
            if val is rattlers:
                setattr(mod, attr, ratt)
                patched.append(f"{mod.__name__}.{attr}")
    Packing.contacts = contacts
    Contacts.subset = subset
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = run(p)
    finally:
        Packing.contacts = orig_contacts
        Contacts.subset = orig_subset
        for full in patched:
            mod, attr = full.rsplit(".", 1)
            setattr(sys.modules[mod], attr, rattlers)
    return {"layout": name, "beadpack": sys.modules["beadpack"].__file__, "patched": patched, "B": float(res.B),
            **counts}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("state", nargs="?", type=Path, default=DEFAULT_STATE)
    args = ap.parse_args(argv)
    r = count(args.state)
    print(f"layout: {r['layout']} ({r['beadpack']})")
    print(f"rattler aliases wrapped: {', '.join(r['patched'])}")
    print(f"state: {args.state}  B = {r['B']:.6e} Pa")
    print(f"calls during one moduli(): Packing.contacts = {r['Packing.contacts']}, rattlers = {r['rattlers']}")
    print(f"contact subsets outside Packing.contacts (backbone rebuilds): {r['Contacts.subset']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
