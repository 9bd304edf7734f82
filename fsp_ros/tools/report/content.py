"""What a report step produces: text, tables, figure files and rows of the closing comparison."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class FigureFile:
    """A PNG written into the output directory, with the caption report.md shows under it."""

    name: str  # file name inside the output directory
    caption: str
    timed: bool = False  # plots measured wall time, so it differs between runs of one seed


@dataclass(frozen=True)
class Table:
    """A markdown table: a header row and rows of already formatted cells."""

    title: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    note: str = ""


@dataclass(frozen=True)
class Comparison:
    """One row of the closing table: a number of the paper against ours."""

    quantity: str
    paper: str
    ours: str
    difference: str
    note: str
    basis: str = "predicted"  # "fitted": a constant of ours was chosen to give it; "predicted": it was not


@dataclass
class Section:
    """The output of one report step, in the order report.md shows it."""

    title: str
    paragraphs: list[str] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    figures: list[FigureFile] = field(default_factory=list)
    comparisons: list[Comparison] = field(default_factory=list)
    numbers: dict[str, float] = field(default_factory=dict)  # machine-readable, SI units
    timed_numbers: set[str] = field(default_factory=set)  # keys of numbers that depend on measured time


def relative_difference(ours: float, paper: float) -> str:
    """``ours`` against ``paper`` as a signed percentage of the paper's value."""
    return f"{(ours - paper) / paper * 100.0:+.2f} %"
