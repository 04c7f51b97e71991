"""n = 4000 states at 10 kPa for the moduli checks of issue 4 (item 4), with their preparation cost.

One sample per series and call (``--seed``, default 1): A and A0, B (``prepare``); C by vibrating the A state
as ``prepare("C")`` does (``protocols.vibrate`` then ``release_sliding``); D prepared at its recipe pressure of
1 kPa, then compressed quasistatically to 10 kPa (``compress_to``).  Each state is saved under ``--out`` with its
wall time and time steps, and a JSON line is printed per state.  Existing states are kept (rerun to
continue; a D state saved at 1 kPa is reused).  Then ``python benchmarks/validate_moduli_4000.py --states DIR``
measures the moduli.

    NUMBA_NUM_THREADS=1 python benchmarks/prepare_moduli_4000.py --series A B --out results/prep4000
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from beadpack.io.hdf5 import load_packing, save_packing
from beadpack.protocols.compression import compress_to, set_friction
from beadpack.protocols.series import prepare
from beadpack.protocols.sliding import release_sliding
from beadpack.protocols.vibration import CRecipe, vibrate
from beadpack.structure.microstructure import analyse

P = 10e3


def _steps(p) -> int:
    return int(sum(s["steps"] for s in p.meta.get("stages", [])))


def make(series: str, n: int, seed: int, out: Path, c_recipe: CRecipe | None = None) -> None:
    path = out / f"{series}_{n}_{seed}_10kPa.h5"
    if path.exists():
        print(f"{path} exists: kept", flush=True)
        return
    t0 = time.perf_counter()
    extra = {}
    if series == "C":
        src = out / f"A_{n}_{seed}_10kPa.h5"
        if not src.exists():
            make("A", n, seed, out)
        p = load_packing(src)
        s0 = _steps(p)
        set_friction(p, 0.3)
        vibrate(p, P, c_recipe or CRecipe(), seed=seed)
        release_sliding(p, P, seed=seed)
        p.meta["series"] = "C"
        extra["steps_from_A"] = _steps(p) - s0
    elif series == "D":
        d1 = out / f"D_{n}_{seed}_1kPa.h5"
        if d1.exists():  # the 1 kPa preparation is kept too: only the compression to 10 kPa is left
            p = load_packing(d1)
        else:
            p = prepare("D", n, 1e3, seed=seed)
            save_packing(p, d1, extra={"benchmark": "prepare_moduli_4000"})
        r = analyse(p, series="D")
        extra["at_1kPa"] = {"seconds": p.meta["prepare"]["seconds"], "steps": _steps(p),
                            **{k: r[k] for k in ("phi", "z", "z_star", "x0")}}  # fmt: skip
        compress_to(p, P)
    else:
        p = prepare(series, n, P, seed=seed)
    wall = time.perf_counter() - t0
    save_packing(p, path, extra={"benchmark": "prepare_moduli_4000", "seconds": wall})
    r = analyse(p, series=series)
    row = {"series": series, "n": n, "seed": seed, "seconds": round(wall, 1), "steps": _steps(p), **extra,
           **{k: r[k] for k in ("phi", "z", "z_star", "x0", "pressure")}}  # fmt: skip
    print(json.dumps(row), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--series", nargs="+", default=["A", "A0", "B", "C", "D"])
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="results/prep4000")
    ap.add_argument("--c-zeta", type=float, default=None, help="CRecipe.zeta (default: the recipe's own)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rec = CRecipe() if args.c_zeta is None else CRecipe(zeta=args.c_zeta)
    for s in args.series:
        make(s, args.n, args.seed, out, rec)


if __name__ == "__main__":
    main()
