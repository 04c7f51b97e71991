"""G_voigt/G and G_lrj/G (both forms of ξ5, docs/estimates.md) on equilibrated states.

    python benchmarks/validate_lrj.py STATE.h5 [STATE.h5 ...]
"""

from __future__ import annotations

import sys
import warnings

from beadpack.elastic.moduli import moduli
from beadpack.io.hdf5 import load_packing


def main(paths: list[str]) -> None:
    print(f"{'state':<40} {'z*':>5} {'Gv/G':>6} {'Glrj/G':>7} {'printed':>8} {'nu*':>6}")
    for f in paths:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = moduli(load_packing(f)).to_dict()
        print(
            f"{f:<40} {d['z_star']:>5.2f} {d['G_voigt'] / d['G']:>6.2f} {d['G_lrj'] / d['G']:>7.2f} "
            f"{d['G_lrj_printed'] / d['G']:>8.2f} {d['nu']:>6.3f}"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
