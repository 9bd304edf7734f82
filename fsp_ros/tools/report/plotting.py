"""Figure utilities: matplotlib's object API on the Agg canvas (no pyplot, no global state)."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

#: Resolution of every PNG (dots per inch).
DPI = 110
#: Colours of the load cases and solver methods, shared by all figures.
COLOURS = {
    "ideal": "#1f77b4",
    "uncompensated": "#d62728",
    "compensated": "#2ca02c",
    "nominal": "#1f77b4",
    "step": "#d62728",
    "sine": "#2ca02c",
    "near_boundary": "#ff7f0e",
    "out_of_range": "#d62728",
    "near_singular": "#9467bd",
    "train": "#1f77b4",
    "validation": "#ff7f0e",
    "test": "#2ca02c",
    "limit": "#000000",
}


def new_figure(width: float, height: float) -> Figure:
    """A figure of ``width`` x ``height`` inches with a constrained layout (no overlapping text)."""
    return Figure(figsize=(width, height), layout="constrained")


def save_figure(figure: Figure, out_dir: Path, name: str) -> str:
    """Write ``figure`` as ``out_dir/name`` (PNG, no timestamps in the metadata) and return ``name``."""
    figure.savefig(out_dir / name, dpi=DPI, metadata={"Software": None})
    return name
