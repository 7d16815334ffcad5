"""Code health that a linter does not see: no private numpy module is imported."""

import re
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "wbc_dmp"


def test_no_private_numpy_imports():
    private = re.compile(r"^\s*(from|import)\s+numpy\._|\bnp\._[a-z]", re.M)
    hits = [
        f"{p.relative_to(PKG.parent)}: {m.group(0).strip()}"
        for p in sorted(PKG.rglob("*.py"))
        for m in private.finditer(p.read_text())
    ]
    assert not hits, hits
