"""TODO docstring (campaign)."""

from __future__ import annotations

from beadpack.study.spec import CampaignSpec

# ---------------------------------------------------------------------------
# the plan: every sample's chain of steps
# ---------------------------------------------------------------------------


def _sample_dir(series: str, sample: int) -> str:
    return f"{series}/s{sample:02d}"


def build_plan(spec: CampaignSpec) -> list[dict]:
    """Every step of the campaign, in submission order; each a JSON-able task dict.

    Keys: ``id`` (``SERIES/sNN/LNN_kind``), ``kind``, ``series``, ``sample``,
    ``seed``, ``level`` (0 for the preparation), ``P_target``, ``branch``,
    ``needs`` (ids), ``state_in`` / ``state_out`` / ``record`` (paths relative to
    the output folder), ``spec`` (the normalised spec).
    """
    plan: list[dict] = []
    sd = spec.to_dict()
    mo = spec.measure["moduli"]
    tr = spec.measure["triaxial"]
    for series in spec.series:
        for k, seed in enumerate(spec.seeds, start=1):
            base = _sample_dir(series, k)
            ctx = {"series": series, "sample": k, "seed": seed, "spec": sd}

            def step(kind, level, needs, P, branch, state_in=None, state_out=None, _b=base, _c=ctx) -> str:
                sid = f"{_b}/L{level:02d}_{kind}"
                plan.append({
                    "id": sid, "kind": kind, **_c, "level": level, "P_target": P, "branch": branch, "needs": needs,
                    "state_in": state_in, "state_out": state_out, "record": f"steps/{_b}/L{level:02d}_{kind}.json",
                })  # fmt: skip
                return sid

            p0 = spec.prep_pressure(series)
            prev = step("prep", 0, [], p0, "prep", None, f"states/{base}/L00_prep.h5")
            prev_state = f"states/{base}/L00_prep.h5"
            for lev, (P, branch) in enumerate(spec.levels(series), start=1):
                st = f"states/{base}/L{lev:02d}.h5"
                prev = step("pressure", lev, [prev], P, branch, prev_state, st)
                prev_state = st
                if spec.measure["analyse"]:
                    step("analyse", lev, [prev], P, branch, st)
                if mo is not None:
                    step("moduli", lev, [prev], P, branch, st)
                    if series in mo["frictionless_series"]:
                        step("moduli_frictionless", lev, [prev], P, branch, st)
                if tr is not None and (tr["at"] is None or any(abs(P - q) <= 1e-6 * q for q in tr["at"])):
                    if branch != "down" or tr["at"] is not None:
                        step("triaxial", lev, [prev], P, branch, st)
    return plan
