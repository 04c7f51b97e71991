"""The plan of a campaign: every sample's chain of steps, and the order the runner submits them in.

:func:`build_plan` turns a :class:`~beadpack.study.spec.CampaignSpec` into a list of task dicts,
one per step: per series and sample, the preparation (``L00_prep``; A, A0 and C of a sample start from one
jammed gas, ``L00_gas`` of the first of them, :meth:`~beadpack.study.spec.CampaignSpec.shared_gas`), then at
each pressure level
the pressure step (``LNN_pressure``, which needs the previous state) and the level's measurements
(:meth:`~beadpack.study.spec.CampaignSpec.measurements`, which need only that level's state).  A
task is JSON-able (it pickles to any worker) and names its record and state files relative to the
output folder, so the plan alone says which steps are done.  :func:`submission_order` sorts the steps left
for the runner: sample-major, the longest chains first.
"""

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
    # sample-major: the first sample of every series is submitted before any second one, so an
    # interrupted campaign holds whole samples of every series rather than all samples of a few
    for k, seed in enumerate(spec.seeds, start=1):
        gas_steps: dict[tuple, tuple[str, str]] = {}  # shared-gas key -> (step id, state) of this sample
        for series in spec.series:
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
            key = spec.shared_gas(series)
            if key is not None and key not in gas_steps:  # the first series of the group makes the sample's gas
                gas_state = f"states/{base}/L00_gas.h5"
                gas_steps[key] = (step("gas", 0, [], p0, "prep", None, gas_state), gas_state)
            gas_id, gas_state = gas_steps.get(key, (None, None)) if key is not None else (None, None)
            prev = step("prep", 0, [gas_id] if gas_id else [], p0, "prep", gas_state, f"states/{base}/L00_prep.h5")
            prev_state = f"states/{base}/L00_prep.h5"
            for lev, (P, branch) in enumerate(spec.levels(series), start=1):
                st = f"states/{base}/L{lev:02d}.h5"
                prev = step("pressure", lev, [prev], P, branch, prev_state, st)
                prev_state = st
                for kind in spec.measurements(series, P, branch):
                    step(kind, lev, [prev], P, branch, st)
    return plan


def submission_order(plan: list[dict], done: set) -> list[dict]:
    """The steps not yet done, in the order the runner submits them when ready.

    Sample-major, as :func:`build_plan`; within a sample, the series with the most steps left go first. That
    is longest-chain-first list scheduling: a series whose chain is long (D: 21 levels and its triaxial
    programme) starts at once, instead of waiting until the short chains ahead of it in the plan have
    drained, and so the campaign's last step comes sooner. The order never changes what a step computes.
    """
    pending = [t for t in plan if t["id"] not in done]
    left: dict[tuple, int] = {}
    for t in pending:
        left[(t["series"], t["sample"])] = left.get((t["series"], t["sample"]), 0) + 1
    return sorted(pending, key=lambda t: (t["sample"], -left[(t["series"], t["sample"])]))  # stable: plan order
