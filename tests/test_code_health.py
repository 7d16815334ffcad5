"""Code health that a linter does not see: no private numpy module is imported; no module over the line limit."""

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


#: one concept per module: no module of the package over this many lines ...
MAX_LINES = 600
#: ... except these, each at most as long as listed (the hot-path files being rewritten, and those still
#: over the limit; cli.py, 573 lines, is within it). The list only shrinks: a file may not grow past its
#: entry, and an entry whose file is back within the limit (or gone) must be removed.
OVER_LIMIT = {
    "control/tsid.py": 999,
    "dmp/frontend.py": 827,
    "dmp/primitive.py": 805,
    "analysis/loop.py": 734,
    "studies/experiments.py": 689,
    "sim/runner.py": 606,
}


def test_no_module_over_the_line_limit():
    lines = {str(p.relative_to(PKG)): len(p.read_text().splitlines()) for p in sorted(PKG.rglob("*.py"))}
    too_long = {f: n for f, n in lines.items() if n > OVER_LIMIT.get(f, MAX_LINES)}
    assert not too_long, f"over {MAX_LINES} lines (or past their OVER_LIMIT entry): {too_long}"
    stale = {f: lines.get(f) for f in OVER_LIMIT if lines.get(f, 0) <= MAX_LINES}
    assert not stale, f"remove from OVER_LIMIT (now within {MAX_LINES} lines, or gone): {stale}"
