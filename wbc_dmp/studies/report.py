"""REPORT.md: every study's section, and a table of every numeric claim checked."""
from __future__ import annotations

import platform
import time
from pathlib import Path


def write_report(out: Path, results) -> Path:
    """Write ``out/REPORT.md`` from a list of StudyResult; return its path."""
    lines = ["# wbc-dmp report", "",
             f"Generated {time.strftime('%Y-%m-%d %H:%M:%S')} on {platform.node() or 'this machine'} "
             f"(Python {platform.python_version()}).", ""]
    claims = [(r.name, c) for r in results for c in r.claims]
    if claims:
        lines += ["## Claims at a glance", "",
                  "| study | claim | paper | this implementation | holds |", "|---|---|---|---|---|"]
        for name, c in claims:
            lines.append(f"| {name} | {c['claim']} | {c['paper']} | {c['measured']} | "
                         f"{'yes' if c['holds'] else '**no**'} |")
        lines.append("")
    for r in results:
        lines.append(r.report_md.rstrip())
        secs = getattr(r, "seconds", None)
        if secs is not None:
            lines.append(f"\n_{r.name}: {secs:.1f} s_")
        lines.append("")
    path = Path(out) / "REPORT.md"
    path.write_text("\n".join(lines))
    return path
