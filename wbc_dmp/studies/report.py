"""REPORT.md: every study's section, and a table of every numeric claim checked.

Each study run writes its own section, ``DIR/<study>/SECTION.md``, and its claims with when and where
it ran, ``DIR/<study>/claims.json`` (:func:`write_section`). ``REPORT.md`` is then rebuilt from every
section present in ``DIR`` (:func:`write_report`), so running one study never drops another's results.

A claim is a dict ``{"claim", "paper", "measured", "holds"}`` with optional ``"tolerance"`` (the test
behind "holds": what must be true for "yes") and ``"machine_dependent"`` (a timing: the figure moves with
the host, so the report names the machine it was measured on).
"""

from __future__ import annotations

import json
import os
import platform
import re
import time
from pathlib import Path

SECTION = "SECTION.md"
CLAIMS = "claims.json"
REPORT = "REPORT.md"
_INEQUALITY = re.compile(r"[^:;,]*?(<=|>=|≤|≥|<|>)\s*[-+]?[0-9.]+\s*(x\b|µs|ms|s\b|deg|mm|m\b|%)?")
_COMPARATOR = re.compile(r"(<=|>=|<|>|≤|≥|=|\bwithin\b|\bexactly\b|\bno\b|\bnever\b|\bevery\b)")


def machine() -> str:
    """The machine a study ran on, in words: host, CPU model, logical cores, Python."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (
        f"{platform.node() or 'this machine'} ({cpu}, {os.cpu_count() or '?'} logical cores, "
        f"Python {platform.python_version()})"
    )


def _jsonable(c: dict) -> dict:
    out = {}
    for k, v in c.items():
        if hasattr(v, "item"):  # numpy scalars
            v = v.item()
        out[k] = v if isinstance(v, (str, int, float, bool)) or v is None else str(v)
    return out


def write_section(out: Path, result, quick: bool = False) -> Path:
    """Write ``out/<study>/SECTION.md`` and ``claims.json`` for one StudyResult; return the folder."""
    d = Path(out) / result.name
    d.mkdir(parents=True, exist_ok=True)
    (d / SECTION).write_text(result.report_md.rstrip() + "\n")
    meta = dict(
        name=result.name,
        seconds=getattr(result, "seconds", None),
        quick=bool(quick),
        generated=time.strftime("%Y-%m-%d %H:%M:%S"),
        machine=machine(),
        claims=[_jsonable(c) for c in result.claims],
    )
    (d / CLAIMS).write_text(json.dumps(meta, indent=1, ensure_ascii=False) + "\n")
    return d


def read_sections(out: Path, order: list[str] | None = None) -> list[dict]:
    """Every study section present in ``out``: dicts with the claims.json fields and ``md``, in
    ``order`` first, then the others by name."""
    found = {}
    for sec in sorted(Path(out).glob(f"*/{SECTION}")):
        meta_path = sec.parent / CLAIMS
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        meta.setdefault("name", sec.parent.name)
        meta.setdefault("claims", [])
        meta["md"] = sec.read_text()
        found[sec.parent.name] = meta
    first = [n for n in (order or []) if n in found]
    return [found[n] for n in first + sorted(set(found) - set(first))]


def tolerance_of(claim: dict) -> str:
    """The test behind a claim's yes/no: its ``tolerance``, else the comparison its text states."""
    tol = claim.get("tolerance")
    if tol:
        return str(tol)
    text = str(claim.get("claim", ""))
    m = _INEQUALITY.search(text)
    if m:  # "E-1..E-4: |final - desired| <= 0.1 s (...)" -> "|final - desired| <= 0.1 s"
        return m.group(0).strip()
    return "as stated in the claim" if _COMPARATOR.search(text) else "—"


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def write_report(out: Path, results=None, order: list[str] | None = None) -> Path:
    """Rebuild ``out/REPORT.md`` from every study section in ``out`` (writing the sections of
    ``results``, a list of StudyResult, first); return its path."""
    for r in results or []:
        write_section(out, r)
    secs = read_sections(out, order)
    lines = [
        "# wbc-dmp report",
        "",
        f"Rebuilt {time.strftime('%Y-%m-%d %H:%M:%S')} from the {len(secs)} study section(s) in this folder "
        "(each study writes `<study>/SECTION.md` and `<study>/claims.json`; running one study replaces only its "
        "own section).",
        "",
    ]
    if secs:
        lines += ["| study | run at | on | seconds | grid |", "|---|---|---|---|---|"]
        for s in secs:
            secs_txt = f"{s['seconds']:.1f}" if isinstance(s.get("seconds"), (int, float)) else "—"
            lines.append(
                f"| {s['name']} | {s.get('generated', '—')} | {_cell(s.get('machine', '—'))} | {secs_txt} | "
                f"{'quick' if s.get('quick') else 'full'} |"
            )
        lines.append("")
    claims = [(s, c) for s in secs for c in s["claims"]]
    if claims:
        lines += [
            "## Claims at a glance",
            "",
            '"holds if" is the test behind yes/no. Timings are machine-dependent: they move with the host '
            "and its load, and are marked with the machine they were measured on.",
            "",
            "| study | claim | paper | this implementation | holds if | holds |",
            "|---|---|---|---|---|---|",
        ]
        for s, c in claims:
            measured = str(c.get("measured", ""))
            if c.get("machine_dependent"):
                host = str(s.get("machine", "this machine")).split(" (", 1)[0]
                measured += f" (machine-dependent: measured on {host}, see the table above)"
            lines.append(
                f"| {s['name']} | {_cell(c.get('claim', ''))} | {_cell(c.get('paper', ''))} | "
                f"{_cell(measured)} | {_cell(tolerance_of(c))} | {'yes' if c.get('holds') else '**no**'} |"
            )
        lines.append("")
    for s in secs:
        lines.append(s["md"].rstrip())
        if isinstance(s.get("seconds"), (int, float)):
            lines.append(f"\n_{s['name']}: {s['seconds']:.1f} s, {s.get('generated', '')}_")
        lines.append("")
    path = Path(out) / REPORT
    path.write_text("\n".join(lines))
    return path
