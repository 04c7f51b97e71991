"""Acceptance checks of issue 5: small-strain triaxial tests (paper III §VII, Figs. 12–18).

States (cached under ``benchmarks/.cache/triaxial/``):

* A: ``protocols.prepare("A")`` at 10 kPa (frictionless assembly, then μ = 0.3, so T = 0), and the same
  packing compressed quasistatically with μ = 0.3 to 100 kPa (``compress_to``), which mobilizes friction;
* C: ``protocols.vibrate`` applied to that A state at 10 kPa (what ``prepare("C")`` does), then compressed level
  by level to 31.6 kPa, 100 kPa, 316 kPa and 1 MPa;
* D: ``prepare("D", pressure=10e3)`` (gas compressed with μ = 0.3; 10 kPa rather than the recipe's 1 kPa, to
  keep it affordable), then compressed to 100 kPa.

Every state ends with ``protocols.release_sliding``, as ``prepare`` and ``compress_to`` do: Cundall damping
leaves contacts exactly at the Coulomb limit, which would slide at the first strain increment.

Checks, each printed with its numbers:

1. initial slopes of q and ε_v against E*, ν* of the stiffness matrix (A and C at 10 and 100 kPa);
2. ε₁^elas of C at five pressures, fitted exponent, Fig. 13 PNG (A, C and D points);
3. peak q/σ₃ of the initial contact network, D against A at 100 kPa;
4. isotropic cycle 10 → 20 → 10 kPa on C: recoverable fraction;
5. unloading from inside the elastic range (C, 10 kPa) and from q/P ≈ 0.1 (C and D, 100 kPa);
6. wall time and steps of every test.

Every item is cached (state ``.h5``, test ``.json``), so the script can be run in pieces on a shared machine
(``--budget`` seconds: stop after the item that exceeds it; run again to continue)::

    NUMBA_NUM_THREADS=1 python benchmarks/bench_triaxial.py [--n 500] [--budget 240] [--fresh]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
CACHE = HERE / ".cache" / "triaxial"

C_LEVELS = [10e3, 31.6228e3, 100e3, 316.228e3, 1e6]


def _state_path(n: int, name: str) -> Path:
    return CACHE / f"n{n}" / f"{name}.h5"


def _result_path(n: int, name: str) -> Path:
    return CACHE / f"n{n}" / f"{name}.json"


# ---------------------------------------------------------------------------
# states
# ---------------------------------------------------------------------------


def _recipes(n: int, seed: int) -> list[tuple[str, object, list]]:
    """(name, source, stages): the source is a callable making a fresh packing or the name of a built state.

    The stages are those of :func:`beadpack.protocols.prepare` (through ``compress_gas``) and ``compress_to``,
    split so that the long equilibrations can be checkpointed: ``("equilibrate", control, label, criteria)``
    runs ``protocols.equilibrate`` by chunks until it converges; ``("call", f)`` applies ``f(p)`` once.
    C is :func:`beadpack.protocols.vibrate` applied to the A state, as ``prepare("C")`` does (A's "friction on"
    stage is a no-op there: T = 0 after a frictionless assembly).
    """
    from beadpack.engine.cell import CellControl
    from beadpack.engine.contact_law import ContactLaw
    from beadpack.engine.equilibrium import EquilibriumCriteria
    from beadpack.engine.minimize import minimize_enthalpy
    from beadpack.protocols.compression import set_friction
    from beadpack.protocols.gas import granular_gas
    from beadpack.protocols.stages import GAS_INERTIA, QUASISTATIC_INERTIA
    from beadpack.protocols.vibration import CRecipe, vibrate

    def gas(mu: float):
        return lambda: granular_gas(n, 0.45, seed=seed, law=ContactLaw(mu=mu))

    def iso(P: float, inertia: float = QUASISTATIC_INERTIA):
        return CellControl.isotropic(P, inertia=inertia)

    crit = EquilibriumCriteria()
    loose = crit.scaled(100.0)
    P0 = 10e3
    items = [
        ("A_10k", gas(0.0), [
            ("equilibrate", iso(P0, GAS_INERTIA), "compress gas mu=0", loose),
            ("call", lambda p: minimize_enthalpy(p, P0)),
            ("equilibrate", iso(P0), "equilibrate mu=0", None),
            ("call", lambda p: set_friction(p, 0.3)),
            ("equilibrate", iso(P0), "friction on", None),
        ]),
        ("A_100k", "A_10k", [("equilibrate", iso(100e3), "compress to 100 kPa", None)]),
        ("C_10k", "A_10k", [("call", lambda p: vibrate(p, P0, CRecipe(), seed=seed))]),
    ]  # fmt: skip
    prev = "C_10k"
    for P in C_LEVELS[1:]:
        name = f"C_{_label(P)}"
        items.append((name, prev, [("equilibrate", iso(P), f"compress to {P:g} Pa", None)]))
        prev = name
    items += [
        ("D_10k", gas(0.3), [("equilibrate", iso(P0, GAS_INERTIA), "compress gas mu=0.3", None)]),
        ("D_100k", "D_10k", [("equilibrate", iso(100e3), "compress to 100 kPa", None)]),
    ]
    return items


def _pressure_of(name: str) -> float:
    """Preparation pressure of a state of :func:`_recipes` (Pa)."""
    if name in ("A_10k", "C_10k", "D_10k"):
        return 10e3
    if name in ("A_100k", "D_100k"):
        return 100e3
    return next(P for P in C_LEVELS if f"C_{_label(P)}" == name)


def _label(P: float) -> str:
    return f"{P / 1e3:.4g}k".replace(".", "p")


def build_states(n: int, seed: int, budget: float, t_start: float, chunk: int = 50_000) -> bool:
    """Build the missing states, checkpointing every ``chunk`` steps; False if the budget ran out first."""
    from beadpack.io.hdf5 import load_packing, save_packing
    from beadpack.protocols.sliding import release_sliding
    from beadpack.protocols.stages import FAST_CUNDALL, equilibrate
    from beadpack.structure.microstructure import analyse

    for name, source, stages in _recipes(n, seed):
        path = _state_path(n, name)
        if path.exists():
            p = load_packing(path)
            if not p.meta.get("sliding_released"):
                # states cached before every preparation ended with release_sliding
                t0 = time.perf_counter()
                release_sliding(p, _pressure_of(name), seed=seed)
                p.meta["sliding_released"] = True
                save_packing(p, path, extra={"benchmark": "bench_triaxial", "name": name})
                print(f"state {name}: contacts at the Coulomb limit released, {time.perf_counter() - t0:.1f} s",
                      flush=True)  # fmt: skip
            continue
        part = path.with_suffix(".partial.h5")
        if part.exists():
            p = load_packing(part)
        else:
            p = source() if callable(source) else load_packing(_state_path(n, source))
            p.meta["bench_stage"] = 0
            p.meta["bench_seconds"] = 0.0
        while p.meta["bench_stage"] < len(stages):
            if time.perf_counter() - t_start > budget:
                path.parent.mkdir(parents=True, exist_ok=True)
                save_packing(p, part)
                print(f"state {name}: checkpoint at stage {p.meta['bench_stage']}, step {p.step}", flush=True)
                return False
            t0 = time.perf_counter()
            st = stages[p.meta["bench_stage"]]
            if st[0] == "call":
                st[1](p)
                done = True
            else:
                rep = equilibrate(p, st[1], name=st[2], cundall=FAST_CUNDALL, max_steps=chunk, criteria=st[3])
                done = rep.converged
            p.meta["bench_seconds"] += time.perf_counter() - t0
            if done:
                p.meta["bench_stage"] += 1
        # as every preparation and compress_to level of beadpack.protocols ends
        release_sliding(p, _pressure_of(name), seed=seed)
        p.meta["sliding_released"] = True
        rec = analyse(p)
        path.parent.mkdir(parents=True, exist_ok=True)
        save_packing(p, path, extra={"benchmark": "bench_triaxial", "name": name})
        part.unlink(missing_ok=True)
        print(f"state {name}: n = {n}, P = {rec['pressure']:.4g} Pa, phi = {rec['phi']:.4f}, z* = {rec['z_star']:.3f}, "
              f"x0 = {rec['x0']:.3f}, mobilized = {rec.get('mobilized_fraction')}, step {p.step}, "
              f"{p.meta['bench_seconds']:.1f} s", flush=True)  # fmt: skip
    return True


# ---------------------------------------------------------------------------
# tests
# ---------------------------------------------------------------------------


def _tests() -> list[tuple[str, str, dict]]:
    """(result name, state name, triaxial_test keywords); a ``"mu"`` keyword sets the friction of the test.

    The ``*_muinf`` controls repeat a test with μ = ∞ (no sliding) on the same initial state: the stiffness
    matrix, which has no sliding, must then be recovered exactly.
    """
    t = [
        ("A_10k", "A_10k", {"max_strain": 3e-4}),
        ("A_100k", "A_100k", {"max_strain": 1e-3, "unload_at": (1e-5, 2.5e-4), "initial_contacts_only": True,
                              "initial_network_strain": 3e-3}),
        ("C_10k", "C_10k", {"max_strain": 3e-4, "unload_at": (5e-7,), "isotropic": True}),
    ]  # fmt: skip
    for P in C_LEVELS[1:]:
        name = f"C_{_label(P)}"
        kw = {"max_strain": 1e-3}
        if P == 100e3:
            kw["unload_at"] = (7e-5,)
        t.append((name, name, kw))
    t += [
        ("D_10k", "D_10k", {"max_strain": 3e-4}),
        ("D_100k", "D_100k", {"max_strain": 1e-3, "unload_at": (1e-5, 5e-5), "initial_contacts_only": True}),
        ("C_10k_muinf", "C_10k", {"max_strain": 1e-5, "mu": math.inf}),
        ("C_100k_muinf", "C_100k", {"max_strain": 1e-5, "mu": math.inf}),
        ("D_100k_muinf", "D_100k", {"max_strain": 1e-5, "mu": math.inf}),
    ]
    return t


def run_tests(n: int, budget: float, t_start: float) -> bool:
    from beadpack.experiments.triaxial import triaxial_test
    from beadpack.experiments.triaxial_output import write_outputs
    from beadpack.io.hdf5 import load_packing
    from beadpack.protocols.compression import set_friction

    for name, state, kw in _tests():
        out = _result_path(n, name)
        if out.exists():
            continue
        if time.perf_counter() - t_start > budget:
            return False
        p = load_packing(_state_path(n, state))
        kw = dict(kw)
        if "mu" in kw:
            set_friction(p, kw.pop("mu"))
        res = triaxial_test(p, **kw)
        write_outputs(res, out.parent, stem=name)
        d = res.to_dict()
        print(f"test {name}: {d['wall_time']:.1f} s, {d['steps']} steps, E_init/E* = {d['E_init_over_E_matrix']:.4f}, "
              f"eps1_elas = {d['eps1_elas']}", flush=True)  # fmt: skip
    return True


# ---------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------


def _load(n: int, name: str) -> dict:
    return json.loads(_result_path(n, name).read_text())


def _fmt(v, spec=".3g") -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def report(n: int) -> dict:
    from beadpack.experiments.triaxial_curves import fit_power_law
    from beadpack.experiments.triaxial_output import plot_thresholds

    res = {name: _load(n, name) for name, _, _ in _tests()}
    summary: dict = {"n": n}
    print(f"\n=== issue 5 acceptance, n = {n} ===")

    print("\n1. initial slopes (fit 1e-7 ≤ ε₁ ≤ 1e-6, or ≤ 2e-7 on early softening) against the stiffness matrix")
    print("   (axis-1 E, ν; isotropic E*, ν*)")
    print(f"{'state':13s} {'P':>8s} {'E_init':>10s} {'E_axis':>10s} {'ratio':>7s} {'E*_iso':>10s} {'(1-2ν)init':>10s} "
          f"{'(1-2ν)mat':>10s} {'ratio':>7s} {'5%/10%':>7s} {'mobil.':>7s}")  # fmt: skip
    ok1 = []
    for name in ("A_10k", "A_100k", "C_10k", "C_100k", "D_10k", "D_100k", "C_10k_muinf", "C_100k_muinf",
                 "D_100k_muinf"):  # fmt: skip
        d = res[name]
        r_e = d["E_init_over_E_matrix"]
        r_v = d["epsv_slope_ratio"]
        good = abs(r_e - 1) <= 0.05 and r_v is not None and abs(r_v - 1) <= 0.10
        if name[0] in "AC" and not name.endswith("muinf"):
            ok1.append(good)
        print(f"{name:13s} {d['pressure']:8.3g} {d['E_init_slope']:10.4g} {d['E_matrix']:10.4g} {r_e:7.4f} "
              f"{d['E_matrix_isotropic']:10.4g} {1 - 2 * d['nu_init_slope']:10.4f} {1 - 2 * d['nu_matrix']:10.4f} "
              f"{_fmt(r_v, '7.4f')} {'met' if good else 'NOT':>7s} "
              f"{_fmt(d.get('mobilized_fraction'), '7.3f')}")  # fmt: skip
    summary["initial_slopes_met"] = all(ok1)
    ctrl = [res[k]["E_init_over_E_matrix"] for k in ("C_10k_muinf", "C_100k_muinf", "D_100k_muinf")]
    summary["muinf_E_ratios"] = ctrl
    print("  (the *_muinf rows are the same initial states loaded with μ = ∞: no sliding, as in the stiffness matrix;"
          " E_sliding/E_axis = " + ", ".join(f"{k} {res[k]['E_matrix_sliding'] / res[k]['E_matrix']:.3f}"
                                         for k in ("C_10k", "C_100k", "D_10k", "D_100k")) + ")")  # fmt: skip

    print("\n2. elastic thresholds of C against P")
    P = [res[f"C_{_label(x)}"]["pressure"] for x in C_LEVELS]
    eps = [res[f"C_{_label(x)}"]["eps1_elas"] for x in C_LEVELS]
    epss = [res[f"C_{_label(x)}"]["eps1_elas_slope"] for x in C_LEVELS]
    for x, pp, e, es in zip(C_LEVELS, P, eps, epss, strict=True):
        d = res[f"C_{_label(x)}"]
        print(f"  P = {pp:9.4g} Pa: eps1_elas = {_fmt(e)} (vs own slope {_fmt(es)}), q_elas/P = "
              f"{_fmt(d['q_elas_over_P'])} (own slope {_fmt(d.get('q_elas_over_P_slope'))}), "
              f"epsv_elas = {_fmt(d['epsv_elas'])}, E_init/E* = {d['E_init_over_E_matrix']:.3f}")  # fmt: skip
    good = [(pp, e) for pp, e in zip(P, eps, strict=True) if e is not None]
    expo = fit_power_law([g[0] for g in good], [g[1] for g in good])[0] if len(good) >= 2 else math.nan
    goods = [(pp, e) for pp, e in zip(P, epss, strict=True) if e is not None]
    expos = fit_power_law([g[0] for g in goods], [g[1] for g in goods])[0] if len(goods) >= 2 else math.nan
    in_range = all(e is not None and 1e-6 <= e <= 1e-3 for e in eps)
    in_range_own = all(e is not None and 1e-6 <= e <= 1e-3 for e in epss)
    rising_own = all(e is not None for e in epss) and all(b > a for a, b in zip(epss, epss[1:], strict=False))
    print(f"  fitted exponent eps1_elas ∝ P^{expo:.3f} (against E*), P^{expos:.3f} (against own initial slope); "
          f"paper ≈ 2/3; all in [1e-6, 1e-3]: {in_range} (own slope: {in_range_own}, "
          f"monotonic: {rising_own})")  # fmt: skip
    series = {}
    for name, d in res.items():
        if not name.endswith("muinf"):
            series.setdefault(name[0], []).append(d)
    png = CACHE / f"n{n}" / "fig13_eps1_elas.png"
    plot_thresholds(series, png)
    png2 = CACHE / f"n{n}" / "fig13_eps1_elas_own_slope.png"
    fits2 = plot_thresholds(series, png2, key="eps1_elas_slope")
    print(
        f"  Fig. 13 written to {png} (against E*) and {png2} (against the initial slope; exponents "
        + ", ".join(f"{k} {v[0]:.2f}" for k, v in fits2.items())
        + ")"
    )
    summary.update({"threshold_exponent": expo, "threshold_exponent_own_slope": expos, "thresholds_in_range": in_range,
                    "thresholds_in_range_own_slope": in_range_own, "thresholds_rising_own_slope": rising_own,
                    "fig13": str(png)})  # fmt: skip

    print("\n3. initial contact network at 100 kPa")
    pa = res["A_100k"]["peak_q_over_p_initial_network"]
    pd_ = res["D_100k"]["peak_q_over_p_initial_network"]
    for name in ("A_100k", "D_100k"):
        ini = res[name]["initial_network"]
        print(f"  {name}: peak q/σ3 = {_fmt(ini['peak_q_over_p'])} at ε1 = {_fmt(ini['eps1_at_peak'])}, "
              f"peak reached {ini['peak_reached']}, new contacts {ini['new_contacts']}")  # fmt: skip
    ok3 = pd_ is not None and pa is not None and 0.1 <= pd_ <= 0.3 and pa >= 3 * pd_
    print(f"  D in [0.1, 0.3] and A ≥ 3 D: {'met' if ok3 else 'NOT met'} (paper: D ≈ 0.2, A ≈ 1.1)")
    summary.update({"peak_A": pa, "peak_D": pd_, "initial_network_met": ok3})

    print("\n4. isotropic cycle 10 → 20 → 10 kPa (C)")
    iso = res["C_10k"]["isotropic_cycle"]
    rf = iso["recoverable_fraction"]
    print(f"  ε_v at 2P = {iso['epsv_top']:.4g}, left at P = {iso['epsv_end']:.4g}: recoverable fraction "
          f"{rf:.3f} (≥ 0.85 wanted; paper 0.93); ε_v right after the unloading ramp "
          f"{_fmt(iso.get('epsv_after_unloading_ramp'), '.4g')} (creep at constant P if different), holds "
          f"{_fmt(iso.get('hold_top_over_tau_i'), '.1f')} and {_fmt(iso.get('hold_end_over_tau_i'), '.1f')} τ_i, "
          f"equilibrated {iso.get('equilibrated_top')}/{iso.get('equilibrated_end')}")  # fmt: skip
    summary.update({"recoverable_fraction": rf, "isotropic_met": rf >= 0.85})

    print("\n5. reversibility of deviatoric loading")
    for name in ("C_10k", "A_100k", "C_100k", "D_100k"):
        print(f"  {name}: elastic range (5 % about its own initial slope) up to ε1 = "
              f"{_fmt(res[name]['eps1_elas_slope'])}")  # fmt: skip
        for u in res[name]["unloading"]:
            print(f"    reversal at ε1 = {u['eps1_reversal']:.3g}, q/P = {u['q_reversal_over_P']:.3g}; "
                  f"unloading slope/E* = {_fmt(u['unloading_slope_over_E'])}; ε1 left = {_fmt(u['eps1_irreversible'])}"
                  f" ({_fmt(u['irreversible_fraction'])} of the reversal strain), ε_v left = "
                  f"{_fmt(u['epsv_irreversible'])}")  # fmt: skip
    # inside the elastic range: reversal below the strain where q leaves the band about its own initial slope
    inside = [(name, u) for name in ("C_10k", "A_100k", "C_100k", "D_100k") for u in res[name]["unloading"]
              if res[name]["eps1_elas_slope"] and u["eps1_reversal"] < res[name]["eps1_elas_slope"]]  # fmt: skip
    ok5a = bool(inside) and all(abs(u["irreversible_fraction"]) <= 0.10 for _, u in inside)
    big = [u for name in ("C_100k", "D_100k") for u in res[name]["unloading"] if u["q_reversal_over_P"] >= 0.09]
    ok5b = bool(big) and all((u["irreversible_fraction"] or 0) > 0.1 for u in big)
    print(f"  inside the elastic range ({', '.join(n for n, _ in inside)}) returns within 10 %: {ok5a}; "
          f"from q/P ≳ 0.1 (C, D) a visible irreversible strain: {ok5b}")  # fmt: skip
    summary.update({"reversible_met": ok5a, "irreversible_met": ok5b})

    print("\n6. cost (one core, NUMBA_NUM_THREADS=1, shared machine)")
    for name, d in res.items():
        ph = ", ".join(f"{k} {v['seconds']:.1f} s/{v['steps']} steps" for k, v in d["phases"].items())
        print(f"  {name}: {d['wall_time']:.1f} s, {d['steps']} steps ({ph})")
    summary["wall_time"] = {name: d["wall_time"] for name, d in res.items()}
    return summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=500)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--budget", type=float, default=240.0, help="stop after the item that passes this (s)")
    ap.add_argument("--fresh", action="store_true", help="drop the cached test results (states are kept)")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON at the end")
    ap.add_argument("--states-only", action="store_true", help="only build the missing states")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    if a.fresh:
        for name, _, _ in _tests():
            _result_path(a.n, name).unlink(missing_ok=True)
    if not build_states(a.n, a.seed, a.budget, t0):
        print(f"budget of {a.budget:g} s used; run again to continue", flush=True)
        return 3
    if a.states_only:
        return 0
    if not run_tests(a.n, a.budget, t0):
        print(f"budget of {a.budget:g} s used; run again to continue", flush=True)
        return 3
    s = report(a.n)
    if a.json:
        print(json.dumps(s, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
