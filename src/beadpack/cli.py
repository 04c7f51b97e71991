"""Command-line interface: ``beadpack COMMAND --help`` describes each command."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from beadpack.core.errors import BeadpackError

app = typer.Typer(
    help="beadpack: frictional bead packings, their microstructure and exact elastic moduli (Agnolin & Roux III).",
    no_args_is_help=True,
    add_completion=False,
)
console = Console(stderr=True)


def _fail(exc: Exception) -> None:
    from rich.markup import escape

    console.print(f"[red]error:[/red] {escape(str(exc))}", soft_wrap=True)
    raise typer.Exit(code=2)


def _print_record(title: str, rec: dict, keys) -> None:
    """A two-column table of the chosen keys of a record (floats to 5 significant digits)."""
    t = Table(title=title)
    t.add_column("key")
    t.add_column("value", justify="right")
    for k in keys:
        v = rec.get(k)
        t.add_row(k, f"{v:.5g}" if isinstance(v, float) else str(v))
    Console().print(t)


def _print_json(obj: dict) -> None:
    from beadpack.core.records import to_json

    sys.stdout.write(to_json(obj) + "\n")


@app.command()
def demo(
    n: int = typer.Option(1000, help="number of beads of the compression demo"),
    pressure: float = typer.Option(10e3, help="target pressure (Pa)"),
    seed: int = typer.Option(1, help="random seed"),
    output: Path = typer.Option(Path("results/demo.h5"), "-o", "--output", help="state file written at the end"),
    campaign: bool = typer.Option(True, "--campaign/--no-campaign", help="then run examples/quick.toml + report"),
) -> None:
    """The main job of `make run`: a gas of N frictional beads compressed to P (Φ, z, stress printed),
    then the quick campaign (examples/quick.toml) with its figures and a report in results/."""
    from beadpack.io.hdf5 import save_packing
    from beadpack.protocols.gas import compress_gas
    from beadpack.structure.microstructure import analyse

    try:
        t0 = time.perf_counter()
        console.print(f"compressing a gas of {n} glass beads (μ = 0.3) to {pressure:g} Pa, seed {seed} ...")
        p, rep = compress_gas(n, pressure, seed=seed, mu=0.3, progress=True)
        rec = analyse(p, series="demo")
        output.parent.mkdir(parents=True, exist_ok=True)
        save_packing(p, output, extra={"command": "demo", "n": n, "pressure": pressure, "seed": seed})
    except BeadpackError as exc:
        _fail(exc)
        return
    wall = time.perf_counter() - t0
    steps = sum(s["steps"] for s in p.meta.get("stages", []))
    t = Table(title=f"demo: {n} beads at {pressure:g} Pa ({wall:.1f} s, {steps} steps)")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    s = rec["stress"]
    rows = [
        ("solid fraction Φ", f"{rec['phi']:.4f}"),
        ("coordination z", f"{rec['z']:.3f}"),
        ("backbone z*", f"{rec['z_star']:.3f}"),
        ("rattlers x0", f"{rec['x0']:.3f}"),
        ("σ11, σ22, σ33 (Pa)", f"{s[0][0]:.1f}, {s[1][1]:.1f}, {s[2][2]:.1f}"),
        ("equilibrated", str(rep.converged)),
        ("state file", str(output)),
    ]
    for k, v in rows:
        t.add_row(k, v)
    Console().print(t)
    if campaign:
        _demo_campaign(output.parent, rows, wall)


def _demo_campaign(results: Path, demo_rows: list, demo_seconds: float) -> None:
    """Run examples/quick.toml, draw its figures and write results/report.md."""
    from beadpack.io.atomic import atomic_write_text
    from beadpack.study.figures import make_figures
    from beadpack.study.runner import run_campaign
    from beadpack.study.tables import summary_markdown

    spec = Path(__file__).resolve().parents[2] / "examples" / "quick.toml"
    if not spec.exists():
        console.print(f"no {spec}: skipping the quick campaign")
        return
    out = results / "quick"
    try:
        t0 = time.perf_counter()
        res = run_campaign(spec, output=out, progress=True)
        figs = make_figures(out)
    except BeadpackError as exc:
        _fail(exc)
        return
    lines = [
        "# beadpack demo report",
        "",
        f"## 1. A gas compressed to equilibrium ({demo_seconds:.0f} s)",
        "",
        "| quantity | value |",
        "|---|---|",
        *[f"| {k} | {v} |" for k, v in demo_rows],
        "",
        f"## 2. Quick campaign: `examples/quick.toml` ({time.perf_counter() - t0:.0f} s, {res['steps']} steps)",
        "",
        summary_markdown(out),
        "",
        "## Figures",
        "",
    ]
    for fid, r in figs.items():
        if isinstance(r, dict) and r.get("files"):
            png = [f for f in r["files"] if f.endswith(".png")]
            if png:
                lines.append(f"![{fid}]({os.path.relpath(Path(png[0]).resolve(), results.resolve())})")
    report = results / "report.md"
    atomic_write_text(report, "\n".join(lines) + "\n")
    console.print(f"report: {report}")


def _refuse_overwrite(path: Path) -> None:
    if path.exists():
        raise BeadpackError(f"{path} exists; refusing to overwrite it (remove it or choose another -o)")


@app.command()
def prepare(
    series: str = typer.Option(..., "--series", "-s", help="A, A0, B, C, D or Z (§III)"),
    n: int = typer.Option(4000, "--n", help="number of beads"),
    pressure: float = typer.Option(
        None, "--pressure", "-p", help="preparation pressure, Pa (default 10 kPa; 1 kPa for D, Z)"
    ),
    seed: int = typer.Option(0, "--seed", help="random seed"),
    output: Path = typer.Option(..., "-o", "--output", help="state file to write"),
    faithful: bool = typer.Option(False, "--faithful", help="paper-faithful dynamics (viscous damping only)"),
    quiet: bool = typer.Option(False, "--quiet", "-q"),
) -> None:
    """Assemble a packing of a series by the paper's protocol and save its equilibrated state."""
    from beadpack.io.hdf5 import save_packing
    from beadpack.protocols.series import prepare as run_prepare
    from beadpack.protocols.stages import FAST_CUNDALL
    from beadpack.structure.microstructure import analyse

    try:
        _refuse_overwrite(output)
        p = run_prepare(series, n, pressure, seed=seed, cundall=0.0 if faithful else FAST_CUNDALL, progress=not quiet)
        rec = analyse(p, series=series)
        output.parent.mkdir(parents=True, exist_ok=True)
        save_packing(p, output, extra={"command": "prepare", "series": series, "n": n, "pressure": pressure,
                                       "seed": seed, "faithful": faithful})  # fmt: skip
    except BeadpackError as exc:
        _fail(exc)
        return
    stages = p.meta.get("stages", [])
    console.print(
        f"{series}: Φ = {rec['phi']:.4f}, z = {rec['z']:.3f}, z* = {rec['z_star']:.3f}, x0 = {rec['x0']:.3f}; "
        f"{sum(s['steps'] for s in stages)} steps, {p.meta['prepare']['seconds']:.0f} s -> {output}"
    )


@app.command()
def compress(
    state: Path = typer.Argument(..., help="HDF5 state file"),
    pressure: float = typer.Option(..., "--pressure", "-p", help="new pressure (Pa)"),
    output: Path = typer.Option(..., "-o", "--output", help="state file to write"),
    inertia: float = typer.Option(1e-4, help="inertia number bound of the quasistatic change"),
) -> None:
    """Quasistatic isotropic compression (or decompression) to a new pressure, then equilibrium."""
    from beadpack.io.hdf5 import load_packing, save_packing
    from beadpack.protocols.compression import compress_to

    try:
        _refuse_overwrite(output)
        p = load_packing(state)
        rep = compress_to(p, pressure, inertia=inertia, progress=True)
        save_packing(p, output, extra={"command": "compress", "source": str(state), "pressure": pressure})
    except BeadpackError as exc:
        _fail(exc)
        return
    console.print(f"{rep.steps} steps, {rep.seconds:.1f} s, converged {rep.converged}, I_max {rep.inertia_max:.2e}")


@app.command()
def cycle(
    state: Path = typer.Argument(..., help="HDF5 state file of the prepared sample"),
    out_dir: Path = typer.Option(..., "-o", "--output", help="folder for the level states and results.csv"),
    levels: str = typer.Option(
        None, help="comma-separated pressures in Pa (default: half-decades up to 100 MPa and back)"
    ),
    p_max: float = typer.Option(100e6, help="top of the default cycle (Pa)"),
    inertia: float = typer.Option(1e-4, help="inertia number bound (1e-5 for fragile states)"),
) -> None:
    """Pressure cycle in half-decade steps (paper II); resumable: rerun the same command after a kill."""
    from beadpack.io.hdf5 import load_packing
    from beadpack.protocols.compression import half_decade_levels
    from beadpack.protocols.cycle import run_cycle

    try:
        if levels:
            lv = [float(x) for x in levels.split(",")]
        else:
            p0 = load_packing(state).pressure()
            lv = half_decade_levels(p0, p_max, down_to=p0)[1:]
        rows = run_cycle(state, lv, out_dir, inertia=inertia, progress=True)
    except (BeadpackError, ValueError) as exc:
        _fail(exc)
        return
    console.print(f"{len(rows)} levels in {out_dir / 'results.csv'}")


@app.command("analyse")
def analyse_cmd(
    state: Path = typer.Argument(..., help="HDF5 state file"),
    as_json: bool = typer.Option(False, "--json", help="print the record as JSON"),
    series: str = typer.Option(None, help="series label to store in the record"),
) -> None:
    """Microstructure of a state: Φ, z, z*, x0, x2, z**, H, Z(α), mobilization (§III)."""
    from beadpack.io.hdf5 import load_packing
    from beadpack.structure.microstructure import analyse

    try:
        rec = analyse(load_packing(state), series=series)
    except BeadpackError as exc:
        _fail(exc)
        return
    if as_json:
        _print_json(rec)
        return
    keys = ("n", "series", "pressure", "kappa", "phi", "z", "z_star", "x0", "x2", "z_2star", "H_per_dof",
            "Z_1_3", "Z_5_3", "Zt_5_3", "mobilized_fraction")  # fmt: skip
    _print_record(str(state), rec, keys)


@app.command()
def moduli(
    state: Path = typer.Argument(..., help="HDF5 state file"),
    as_json: bool = typer.Option(False, "--json", help="print the record as JSON"),
    frictionless: bool = typer.Option(False, "--frictionless", help="A00: no tangential stiffness (§V A)"),
    receding: bool = typer.Option(False, "--receding", help="first-order receding-contact corrections (A1, A2)"),
    slip: bool = typer.Option(False, "--slip", help="slip-reduced tangential stiffness (A3)"),
    geometric: bool = typer.Option(False, "--geometric", help="include the geometric stiffness K(2) (App. B)"),
    strict: bool = typer.Option(False, "--strict", help="refuse a state that is not equilibrated"),
) -> None:
    """Exact elastic moduli from the contact stiffness matrix, with every estimate (§II–V)."""
    from beadpack.elastic.moduli import moduli as compute
    from beadpack.io.hdf5 import load_packing

    try:
        res = compute(
            load_packing(state), frictionless=frictionless, receding=receding, slip=slip, geometric=geometric,
            strict=strict,
        )  # fmt: skip
    except BeadpackError as exc:
        _fail(exc)
        return
    rec = res.to_dict()
    if as_json:
        _print_json(rec)
        return
    keys = ("B", "G", "E", "nu", "B_e", "G_e", "B_voigt", "G_voigt", "B_reuss", "G_lrj", "g_a", "VP", "VS")
    _print_record(f"{state}: moduli ({rec['solver']}, {rec['seconds']:.2f} s)", rec, keys)


@app.command("triaxial")
def triaxial_cmd(
    state: Path = typer.Argument(..., help="HDF5 state file (equilibrated, isotropic)"),
    as_json: bool = typer.Option(False, "--json", help="print the record as JSON"),
    max_strain: float = typer.Option(1e-3, "--max-strain", help="largest axial strain ε₁"),
    inertia: float = typer.Option(None, "--inertia", help="inertia number (default 1e-5 below 10 kPa, else 1e-4)"),
    unload_at: str = typer.Option(None, "--unload-at", help="comma-separated strains where ε̇₁ is reversed"),
    initial_contacts_only: bool = typer.Option(False, "--initial-contacts-only", help="forbid new contacts"),
    isotropic: bool = typer.Option(False, "--isotropic-cycle", help="also run P → 2P → P (Fig. 17)"),
    output: Path = typer.Option(None, "-o", "--output", help="folder for the table, record and plot"),
) -> None:
    """Triaxial compression at small strain (§VII): q/P and ε_v against ε₁, elastic thresholds, unloading."""
    from beadpack.experiments.triaxial_output import triaxial_command

    try:
        ua = [float(x) for x in unload_at.split(",")] if unload_at else []
        rec = triaxial_command(
            state, max_strain=max_strain, inertia=inertia, unload_at=ua,
            initial_contacts_only=initial_contacts_only, isotropic=isotropic, output=output,
        )  # fmt: skip
    except (BeadpackError, ValueError) as exc:
        _fail(exc)
        return
    if as_json:
        _print_json(rec)
        return
    keys = ("E_init_slope", "E_matrix", "nu_init_slope", "nu_matrix", "eps1_elas", "q_elas_over_P", "epsv_elas",
            "peak_q_over_p_initial_network", "recoverable_fraction", "inertia_number_max")  # fmt: skip
    _print_record(f"{state}: triaxial test", rec, keys)


@app.command("export")
def export_cmd(
    state: Path = typer.Argument(..., help="HDF5 state file"),
    fmt: str = typer.Option("lammps-data", "--format", "-f", help="lammps-data, gsd, vtk or hdf5"),
    output: Path = typer.Option(None, "-o", "--output", help="output path (default: next to the state)"),
) -> None:
    """Write a state as a LAMMPS data file, GSD (OVITO) or legacy VTK (ParaView)."""
    from beadpack.io.convert import EXPORT_FORMATS, export_packing
    from beadpack.io.hdf5 import load_packing

    if fmt not in EXPORT_FORMATS:
        _fail(BeadpackError(f"--format = {fmt!r} is not one of {', '.join(EXPORT_FORMATS)}"))
    suffix = {"lammps-data": ".data", "gsd": ".gsd", "vtk": "", "hdf5": ".h5"}[fmt]
    out = output or state.with_suffix(suffix)
    try:
        written = export_packing(load_packing(state), out, fmt)
    except BeadpackError as exc:
        _fail(exc)
        return
    console.print(f"wrote {written}")


@app.command("import")
def import_cmd(
    data: Path = typer.Argument(..., help="LAMMPS data file (atom style sphere, orthogonal box)"),
    output: Path = typer.Option(None, "-o", "--output", help="HDF5 state to write (default: FILE.h5)"),
    mu: float = typer.Option(0.3, help="friction coefficient of the imported state"),
) -> None:
    """Convert a LAMMPS data file into a beadpack state."""
    from beadpack.engine.contact_law import ContactLaw
    from beadpack.io.hdf5 import save_packing
    from beadpack.io.lammps import import_lammps_data

    out = output or data.with_suffix(".h5")
    try:
        p = import_lammps_data(data, law=ContactLaw(mu=mu))
        if out.exists():
            raise BeadpackError(f"{out} exists; refusing to overwrite it (choose -o)")
        save_packing(p, out, extra={"command": "import", "source": str(data)})
    except BeadpackError as exc:
        _fail(exc)
        return
    console.print(f"wrote {out} ({p.n} grains, Φ = {p.phi:.4f})")


@app.command()
def info(state: Path = typer.Argument(..., help="HDF5 state file")) -> None:
    """Header of a state file: version, provenance, n, Φ, step."""
    from beadpack.io.hdf5 import read_metadata

    try:
        _print_json(read_metadata(state))
    except BeadpackError as exc:
        _fail(exc)


# ---- campaign / figures / infer (beadpack.campaign, beadpack.plots, beadpack.infer) ----


@app.command("campaign")
def campaign_cmd(
    spec: Path = typer.Argument(..., help="campaign spec (TOML); format in docs/campaigns.md"),
    scheduler: str = typer.Option(None, "--scheduler", help="dask.distributed scheduler address, tcp://HOST:PORT"),
    new_output: bool = typer.Option(
        False, "--new-output", help="if the output folder holds another spec, use a new one"
    ),
    workers: int = typer.Option(
        None, "--workers", help="local worker processes (default: one per core; 0: in-process)"
    ),
    output: Path = typer.Option(None, "-o", "--output", help="output folder (overrides the spec's)"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="show progress bars"),
) -> None:
    """Run or resume a campaign (series × samples × pressure levels), checkpointed step by step."""
    from beadpack.study.runner import run_campaign

    try:
        res = run_campaign(spec, scheduler=scheduler, workers=workers, new_output=new_output, progress=progress,
                           output=output)  # fmt: skip
    except BeadpackError as exc:
        _fail(exc)
        return
    console.print(f"{res['steps']} steps ({res['skipped']} already done, {res['ran']} run) in {res['seconds']:.0f} s; "
                  f"{res['rows']} rows in {res['results']}", soft_wrap=True)  # fmt: skip
    _print_json(res)


@app.command("figures")
def figures_cmd(
    results: Path = typer.Argument(..., help="campaign output folder (or its results.parquet / .csv)"),
    out: Path = typer.Option(None, "-o", "--out", help="folder for the figures (default: RESULTS/figures)"),
) -> None:
    """The paper's Figs. 1–11 (PNG and PDF) from a campaign's tidy table, with the lab references of §VI."""
    from beadpack.study.figures import make_figures

    try:
        rep = make_figures(results, out)
    except BeadpackError as exc:
        _fail(exc)
        return
    for fid, r in rep.items():
        if isinstance(r, dict):
            console.print(f"{fid}: " + (f"skipped ({r['skipped']})" if "skipped" in r else ", ".join(r["files"])),
                          soft_wrap=True, markup=False)  # fmt: skip
    _print_json(rep)


@app.command("infer")
def infer_cmd(
    pressure: float = typer.Option(..., "--pressure", help="confining pressure P (Pa)"),
    vp: float = typer.Option(None, "--vp", help="P-wave speed (m/s)"),
    vs: float = typer.Option(None, "--vs", help="S-wave speed (m/s)"),
    bulk: float = typer.Option(None, "--bulk", help="bulk modulus B (Pa), instead of --vp/--vs"),
    shear: float = typer.Option(None, "--shear", help="shear modulus G (Pa), instead of --vp/--vs"),
    phi: float = typer.Option(None, "--phi", help="solid fraction Φ, if known"),
    rel_error: float = typer.Option(0.02, "--rel-error", help="relative s.d. of the measured moduli (2 %: V to 1 %)"),
    calibration: Path = typer.Option(None, "--calibration", help="calibration JSON (default: the shipped one)"),
) -> None:
    """Estimate the backbone coordination number z* of a glass-bead packing from its wave speeds or moduli."""
    from beadpack.study.infer import infer_z

    try:
        r = infer_z(pressure, VP=vp, VS=vs, B=bulk, G=shear, phi=phi, rel_error=rel_error,
                    calibration=str(calibration) if calibration else None)  # fmt: skip
    except BeadpackError as exc:
        _fail(exc)
        return
    console.print(f"z* = {r['z_star']:.3f} ± {r['z_star_sd']:.3f} ({r['level']:.0%} interval "
                  f"{r['z_star_lo']:.3f}–{r['z_star_hi']:.3f})"
                  + ("" if r["in_range"] else "  [outside the calibration]"),
                  soft_wrap=True, markup=False)  # fmt: skip
    for w in r["warnings"]:
        console.print(f"warning: {w}", soft_wrap=True, markup=False)
    _print_json(r)


if __name__ == "__main__":  # pragma: no cover
    app()
