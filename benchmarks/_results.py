"""The one place the benchmarks write their results: tables, figures, markdown and JSON.

Every file goes through :mod:`centroid_gym.experiments.report` (written whole: a
temporary file beside it, then renamed), so a reader never sees half a table. A
benchmark names its results once::

    out = ResultFiles("limits", quick=args.quick)      # limits.md / limits_quick.md
    print(out.write_markdown([("Heading", format_table(headers, rows))], title="..."))
    fig, ax = out.subplots(figsize=(8, 4))               # an Agg figure
    ...
    out.save_figure(fig)                                 # limits.png / limits_quick.png

Only the standard library at import time (matplotlib and the library are imported when
a file is written), so a benchmark's child processes can import it under another
interpreter.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: Where every benchmark writes its tables and figures.
RESULTS_DIR = Path(__file__).resolve().parent / "results"


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` whole (UTF-8)."""
    from centroid_gym.experiments.report import write_text as write

    write(path, text)


def write_json(path: Path, value: Any, **options: Any) -> None:
    """Write ``value`` as JSON to ``path`` whole; ``options`` go to :func:`json.dump`."""
    write_text(path, json.dumps(value, **options))


def save_figure(fig: Any, path: Path, *, dpi: int = 120) -> None:
    """Save a matplotlib figure as PNG to ``path``, whole (``bbox_inches="tight"``)."""
    from centroid_gym.experiments.report import save_figure as save

    save(fig, path, dpi=dpi)


def format_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A markdown table (also readable as plain text on a terminal)."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in row] for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]

    def line(row: Sequence[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |"

    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(cells[0]), rule, *(line(r) for r in cells[1:])])


def markdown_document(sections: Sequence[tuple[str, str]], *, title: str) -> str:
    """A markdown document of ``title`` and ``(heading, body)`` sections."""
    parts = [f"# {title}", ""]
    for heading, body in sections:
        parts += [f"## {heading}", "", body.rstrip(), ""]
    return "\n".join(parts)


def write_markdown(path: Path, sections: Sequence[tuple[str, str]], *, title: str) -> str:
    """Write a markdown file of ``title`` and ``(heading, body)`` sections; return its text."""
    text = markdown_document(sections, title=title)
    write_text(path, text)
    return text


def subplots(*args: Any, **kwargs: Any) -> tuple[Any, Any]:
    """``matplotlib.pyplot.subplots`` on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(*args, **kwargs)


def fmt_seconds(seconds: float | None) -> str:
    """``1.23 s`` / ``45.6 ms`` / ``-`` for a missing figure."""
    if seconds is None:
        return "-"
    return f"{seconds * 1e3:.1f} ms" if seconds < 1 else f"{seconds:.2f} s"


def fmt_bytes(n: int | None) -> str:
    """``1.23 GiB`` / ``456 MiB``."""
    if n is None:
        return "-"
    return f"{n / 2**30:.2f} GiB" if n >= 2**30 else f"{n / 2**20:.0f} MiB"


class ResultFiles:
    """The results files of one benchmark run: ``<name>.md``, ``<name>.png`` and any other
    ``<name><suffix>``, with ``_quick`` after the name for a quick run, under ``out``."""

    def __init__(self, name: str, *, quick: bool = False, out: Path = RESULTS_DIR) -> None:
        self.stem = f"{name}_quick" if quick else name
        self.out = Path(out)

    def path(self, suffix: str = ".md") -> Path:
        """``out / <stem><suffix>`` (``suffix`` such as ``".md"``, ``".json"``, ``"_times.md"``)."""
        return self.out / f"{self.stem}{suffix}"

    def write_markdown(self, sections: Sequence[tuple[str, str]], *, title: str, suffix: str = ".md") -> str:
        """Write the markdown file; return its text (to print)."""
        return write_markdown(self.path(suffix), sections, title=title)

    def write_text(self, text: str, suffix: str = ".md") -> Path:
        """Write ``text`` as ``<stem><suffix>``; return the path."""
        write_text(self.path(suffix), text)
        return self.path(suffix)

    def write_json(self, value: Any, suffix: str = ".json", **options: Any) -> Path:
        """Write ``value`` as JSON; return the path."""
        write_json(self.path(suffix), value, **options)
        return self.path(suffix)

    subplots = staticmethod(subplots)

    def save_figure(self, fig: Any, suffix: str = ".png", *, dpi: int = 120) -> Path:
        """Save ``fig`` as ``<stem><suffix>``; return the path."""
        save_figure(fig, self.path(suffix), dpi=dpi)
        return self.path(suffix)
