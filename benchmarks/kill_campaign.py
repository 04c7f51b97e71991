"""Kill a running ``--workers 2`` campaign with SIGKILL (the parent alone) and count what survives.

    python benchmarks/kill_campaign.py [--workers 2] [--kill-after 8] [--wait 5] [--keep DIR] [--src SRC]

1. An uninterrupted run of a small campaign (``beadpack campaign SPEC --workers 2 --no-progress``):
   the reference tables.
2. The same campaign in a new session (``start_new_session``); once ``--kill-after`` step records
   exist, the campaign's process alone gets SIGKILL (not its process group: the pool workers must
   die by themselves).
3. ``--wait`` seconds later: the live processes of that session (must be 0), and the step records
   and states written after the kill (must be 0).  Survivors, if any, are listed (pid, parent,
   memory) and then killed by this script.
4. The same command again (a resume): it must finish, skip what was done, and write tables
   identical to the reference's, byte for byte (the tables hold no wall-clock columns; if the
   bytes differ the differing columns are listed).

The campaign uses a 32-grain FCC lattice built at each pressure (exact equilibrium, steps of a
fraction of a second), so the figures are about the process handling, not the physics.  ``--src``
runs another checkout's ``src`` folder (e.g. ``git archive HEAD | tar -x -C /tmp/head`` and
``--src /tmp/head/src``) for a before/after comparison.  Prints one line per figure and a JSON
summary; exits 1 if a check fails.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

SPEC = """
name = "kill"
n = 32
samples = 2
seeds = [3, 4]
series = ["A0"]
[pressure]
levels = [1e6, 2e6, 4e6, 2e6, 1e6]
prep = 1e6
[measure]
analyse = true
[measure.moduli]
frictionless_series = ["A0"]
[protocol]
prepare = "kill_campaign:fcc_prepare"
"""


def fcc_prepare(series: str, n: int, pressure: float, *, seed: int = 0):
    """The campaign's recipe: a 32-grain FCC lattice in equilibrium at ``pressure`` (frictionless for A0)."""
    from beadpack.protocols.lattice import fcc

    if n != 32:
        raise ValueError("fcc_prepare makes 32 grains")
    p = fcc(2, pressure, mu=0.0 if series == "A0" else 0.3)
    p.seed = seed
    return p


def session_processes(sid: int) -> list[dict]:
    """Live (non-zombie) processes of session ``sid``: pid, ppid, state, RSS (MB), command."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            rest = (d / "stat").read_text().rsplit(")", 1)[1].split()
            if int(rest[3]) != sid or rest[0] == "Z":
                continue
            rss = 0.0
            for line in (d / "status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    rss = int(line.split()[1]) / 1024
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
        except (OSError, IndexError, ValueError):
            continue
        found.append({"pid": int(d.name), "ppid": int(rest[1]), "state": rest[0], "rss_mb": round(rss), "cmd": cmd})
    return found


def files(out: Path) -> set[str]:
    found = set()
    for sub, pattern in (("steps", "*.json"), ("states", "*.h5")):
        if (out / sub).is_dir():
            found |= {str(p.relative_to(out)) for p in (out / sub).rglob(pattern)}
    return found


def compare_tables(a: Path, b: Path) -> dict:
    """Byte comparison of results.csv and summary.csv; the differing columns if they differ."""
    import pandas as pd

    report = {}
    for name in ("results.csv", "summary.csv"):
        same = (a / name).read_bytes() == (b / name).read_bytes()
        diff: list[str] = []
        if not same:
            da, db = pd.read_csv(a / name), pd.read_csv(b / name)
            diff = sorted(set(da.columns) ^ set(db.columns))
            diff += [c for c in da.columns if c in db.columns and not da[c].equals(db[c])]
        report[name] = {"identical": same, "differing_columns": diff}
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--kill-after", type=int, default=8, help="step records written before the kill")
    ap.add_argument("--wait", type=float, default=5.0, help="seconds between the kill and the count")
    ap.add_argument("--keep", type=Path, default=None, help="work folder to keep (default: a temporary one)")
    ap.add_argument("--src", type=Path, default=None, help="run beadpack from this src folder")
    args = ap.parse_args(argv)

    work = args.keep or Path(tempfile.mkdtemp(prefix="kill_campaign-"))
    work.mkdir(parents=True, exist_ok=True)
    spec = work / "kill.toml"
    spec.write_text(SPEC)
    paths = [str(HERE)] + ([str(args.src.resolve())] if args.src else []) + [os.environ.get("PYTHONPATH", "")]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in paths if p)}

    def command(out: Path) -> list[str]:
        return [sys.executable, "-m", "beadpack.cli", "campaign", str(spec), "-o", str(out), "--workers",
                str(args.workers), "--no-progress"]  # fmt: skip

    ref, run = work / "reference", work / "killed"
    t0 = time.perf_counter()
    r = subprocess.run(command(ref), env=env, capture_output=True, text=True, timeout=900)
    if r.returncode != 0:
        print(r.stderr, file=sys.stderr)
        return 1
    total = json.loads(r.stdout.strip().splitlines()[-1])["steps"]
    print(f"reference run: {total} steps in {time.perf_counter() - t0:.1f} s")

    proc = subprocess.Popen(command(run), env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    sid = proc.pid
    while proc.poll() is None and len([f for f in files(run) if f.startswith("steps/")]) < args.kill_after:
        time.sleep(0.02)
    before = session_processes(sid)
    workers = [p for p in before if p["ppid"] == proc.pid]
    os.kill(proc.pid, signal.SIGKILL)  # the parent alone
    proc.wait()
    at_kill = files(run)
    n_records = len([f for f in at_kill if f.startswith("steps/")])
    print(f"killed the campaign (pid {proc.pid}) with SIGKILL after {n_records} of {total} step records; "
          f"{len(workers)} child process(es) were running")  # fmt: skip
    t_kill = time.perf_counter()
    gone_after = None
    while time.perf_counter() - t_kill < args.wait:
        if gone_after is None and not session_processes(sid):
            gone_after = time.perf_counter() - t_kill
        time.sleep(0.02)
    survivors = session_processes(sid)
    new = sorted(files(run) - at_kill)
    print(f"after {args.wait:g} s: {len(survivors)} surviving process(es) of the campaign"
          + (f" (all gone {gone_after:.2f} s after the kill)" if gone_after is not None else ""))  # fmt: skip
    for p in survivors:
        print(f"  survivor pid {p['pid']} ppid {p['ppid']} state {p['state']} {p['rss_mb']} MB: {p['cmd'][:100]}")
    print(f"step records / states written after the kill: {len(new)}" + (f" {new}" if new else ""))
    for p in survivors:  # leave nothing behind
        try:
            os.kill(p["pid"], signal.SIGKILL)
        except ProcessLookupError:
            pass

    t1 = time.perf_counter()
    r = subprocess.run(command(run), env=env, capture_output=True, text=True, timeout=900)
    if r.returncode != 0:
        print(r.stderr, file=sys.stderr)
        return 1
    res = json.loads(r.stdout.strip().splitlines()[-1])
    print(f"resume: {res['skipped']} steps skipped, {res['ran']} run, in {time.perf_counter() - t1:.1f} s")
    tables = compare_tables(ref, run)
    for name, t in tables.items():
        print(f"{name}: " + ("identical to the uninterrupted run's" if t["identical"] else
                             f"DIFFERS in {t['differing_columns']}"))  # fmt: skip
    summary = {
        "steps": total, "records_at_kill": n_records, "workers_at_kill": len(workers),
        "survivors_after_wait": len(survivors), "survivor_rss_mb": [p["rss_mb"] for p in survivors],
        "seconds_until_all_gone": gone_after, "files_after_kill": len(new), "resume_skipped": res["skipped"],
        "resume_ran": res["ran"], "tables_identical": all(t["identical"] for t in tables.values()), "work": str(work),
    }  # fmt: skip
    print(json.dumps(summary))
    ok = not survivors and not new and summary["tables_identical"] and res["skipped"] >= n_records
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
