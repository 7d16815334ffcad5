"""Code health that a linter does not see: no private numpy module is imported, no private module is shared
across packages, no module over the line limit."""

import ast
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
#: over the limit). The list only shrinks: a file may not grow past its
#: entry, and an entry whose file is back within the limit (or gone) must be removed.
OVER_LIMIT = {
    # the DMP step written once (model, data, every per-step equation): one Cython module until its parts can
    # cimport each other (a .pxd per part); the C and numpy pair it replaced was 1,114 + ~1,000 lines
    "dmp/core.py": 1346,
    "dmp/primitive.py": 655,
}


def test_no_module_over_the_line_limit():
    lines = {str(p.relative_to(PKG)): len(p.read_text().splitlines()) for p in sorted(PKG.rglob("*.py"))}
    too_long = {f: n for f, n in lines.items() if n > OVER_LIMIT.get(f, MAX_LINES)}
    assert not too_long, f"over {MAX_LINES} lines (or past their OVER_LIMIT entry): {too_long}"
    stale = {f: lines.get(f) for f in OVER_LIMIT if lines.get(f, 0) <= MAX_LINES}
    assert not stale, f"remove from OVER_LIMIT (now within {MAX_LINES} lines, or gone): {stale}"


def _is_module(dotted: str) -> bool:
    f = PKG.parent.joinpath(*dotted.split("."))
    return f.with_suffix(".py").exists() or f.with_suffix(".c").exists() or (f / "__init__.py").exists()


def _private_imports(path: Path):
    """(dotted module, line) of every private module (a ``_name`` component) that ``path`` imports."""
    pkg = ".".join(path.relative_to(PKG.parent).with_suffix("").parts[:-1])
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1] if node.level else []
            mod = ".".join(base + ([node.module] if node.module else []))
            # ``from pkg import _mod`` imports a module when pkg/_mod.py (or its C source) exists
            subs = [f"{mod}.{a.name}" for a in node.names if a.name.startswith("_") and _is_module(f"{mod}.{a.name}")]
            for dotted in [mod, *subs]:
                if any(part.startswith("_") and part != "__future__" for part in dotted.split(".")):
                    yield dotted, node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("wbc_dmp.") and any(p.startswith("_") for p in a.name.split(".")):
                    yield a.name, node.lineno


def test_no_private_module_shared_across_packages():
    """A private module (``_x.py``) is imported only from its own package or the packages below it."""
    hits = []
    for p in sorted(PKG.rglob("*.py")):
        pkg = ".".join(p.relative_to(PKG.parent).with_suffix("").parts[:-1])
        for dotted, line in _private_imports(p):
            parts = dotted.split(".")
            k = next(i for i, part in enumerate(parts) if part.startswith("_"))
            owner = ".".join(parts[:k])  # the package the private module belongs to
            if not (pkg == owner or pkg.startswith(owner + ".")):
                hits.append(f"{p.relative_to(PKG.parent)}:{line}: {dotted}")
    assert not hits, hits


def test_no_reference_to_files_outside_the_repository():
    """Code, tests, docs and CI name only what the repository holds (no design notes kept elsewhere)."""
    root = PKG.parent
    outside = re.compile(r"\b(DESIGN|NOTES|STYLE)\.md\b|\.\./shared\b")
    files = [*PKG.rglob("*.py"), *PKG.rglob("*.c"), *PKG.rglob("*.h"), *(root / "tests").rglob("*.py")]
    files += [*(root / "docs").glob("*.md"), root / "README.md", *(root / ".ci").glob("*")]
    this = Path(__file__).resolve()
    hits = [str(p) for p in files if p.resolve() != this and outside.search(p.read_text(errors="replace"))]
    assert not hits, hits
