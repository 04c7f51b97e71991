"""The public API: the README's example runs as written, and docs/api.md is generated from the docstrings."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import beadpack as bp

ROOT = Path(__file__).resolve().parents[1]


def test_public_names_resolve_and_are_documented():
    for name in bp.__all__:
        obj = getattr(bp, name)
        if callable(obj) and not name.startswith("__"):
            assert (obj.__doc__ or "").strip(), f"bp.{name} has no docstring"


def test_api_reference_is_current():
    r = subprocess.run([sys.executable, str(ROOT / "docs" / "make_api.py"), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_readme_example_runs_as_written(capsys):
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python API") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    B = float(re.search(r"B = ([0-9.]+) MPa", out).group(1))
    G = float(re.search(r"G = ([0-9.]+) MPa", out).group(1))
    # glass beads of series A at 100 kPa: B of order 200 MPa (Fig. 2, eq. 23); ν* > 0 means G < 3B/2
    assert 50 < B < 800 and 0 < G < 1.5 * B
