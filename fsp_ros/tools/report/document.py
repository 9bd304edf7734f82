"""Writing report.md (figures embedded, tables, the closing comparison) and numbers.json."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

from fsp_ros.tools.report.content import Section, Table

REPORT_NAME = "report.md"
NUMBERS_NAME = "numbers.json"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(table: Table) -> list[str]:
    """The lines of one markdown table with its bold title and optional note."""
    lines = [f"**{table.title}**", "", "| " + " | ".join(_cell(h) for h in table.header) + " |",
             "|" + "|".join("---" for _ in table.header) + "|"]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in table.rows]
    if table.note:
        lines += ["", table.note]
    return lines + [""]


def render_report(title: str, preamble: Sequence[str], sections: Sequence[Section],
                  files: Sequence[str]) -> str:
    """The whole report.md text: sections in order, then the closing table and the file list."""
    lines = [f"# {title}", ""]
    for paragraph in preamble:
        lines += [paragraph, ""]
    for section in sections:
        lines += [f"## {section.title}", ""]
        for paragraph in section.paragraphs:
            lines += [paragraph, ""]
        for table in section.tables:
            lines += markdown_table(table)
        for figure in section.figures:
            lines += [f"![{_cell(figure.caption)}]({figure.name})", "", f"*{figure.caption}*", ""]
    comparisons = [row for section in sections for row in section.comparisons]
    lines += ["## Closing comparison: the paper's numbers against ours", ""]
    lines += markdown_table(Table(
        "Every number of the paper this report reproduces",
        ("quantity", "paper", "ours", "difference", "ours fitted to it?", "why they differ / note"),
        tuple((c.quantity, c.paper, c.ours, c.difference, c.basis, c.note) for c in comparisons),
        "'fitted': a constant of this project (geometry, PZT constants, the Table 3 pose) was chosen so "
        "that this number comes out, so agreement confirms only the arithmetic; 'predicted': nothing "
        "was tuned to it. The section 'What the constants were fitted to' lists which number fixed "
        "which constant.",
    ))
    lines += ["## Files", "", "Every file this report wrote into its directory:", ""]
    lines += [f"- `{name}`" for name in files]
    return "\n".join(lines) + "\n"


def write_numbers(path: Path, sections: Sequence[Section], metadata: dict[str, object]) -> None:
    """All sections' machine-readable numbers (SI units) as JSON, non-finite values as null, and the
    closing table's rows (with whether ours was fitted to the paper's number)."""
    numbers = {
        key: (value if math.isfinite(value) else None)
        for section in sections
        for key, value in section.numbers.items()
    }
    comparisons = [
        {"quantity": row.quantity, "paper": row.paper, "ours": row.ours, "difference": row.difference,
         "basis": row.basis}
        for section in sections for row in section.comparisons
    ]
    document = {"metadata": metadata, "numbers": numbers, "comparisons": comparisons}
    path.write_text(json.dumps(document, indent=2, sort_keys=True) + "\n", encoding="utf-8")
