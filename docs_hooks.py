"""MkDocs hooks: show the committed benchmark results as part of the site.

* ``on_files`` serves ``benchmarks/results/*.png`` and ``*.md`` (full runs; ``*_quick.*``
  are left out) under ``results/``, without a copy inside ``docs/``.
* ``on_page_content`` shows the Sphinx roles of the docstrings (``:func:`plan```,
  ``:class:`~centroid_gym.Centroid```) as plain code names in the API reference, and
  wraps every table of :data:`WIDE` columns or more in ``<div class="cg-wide">``, which
  ``docs/stylesheets/extra.css`` sets compact, one line per cell.
* ``on_page_markdown`` replaces the line ``<!-- include transfer-summary -->`` of a page by
  the README's transfer summary (the table between its ``BEGIN``/``END transfer-summary``
  markers, which the transfer benchmark rewrites), so the site never shows a stale copy.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

#: Suffixes of the result files the site serves.
SUFFIXES = (".png", ".md")
#: The line a page writes where the README's transfer summary goes.
INCLUDE = "<!-- include transfer-summary -->"
BEGIN, END = "<!-- BEGIN transfer-summary -->", "<!-- END transfer-summary -->"
#: A Sphinx role as Markdown renders it: ``:func:<code>~pkg.name</code>``.
ROLE = re.compile(r":(?:func|class|meth|mod|data|attr|exc|obj):<code>(~?)([^<]+)</code>")
#: A table with at least this many columns is set compact (the benchmark results).
WIDE = 7
TABLE = re.compile(r"<table>.*?</table>", re.S)


def _root(config: Any) -> Path:
    return Path(config["config_file_path"]).parent


def on_files(files: Files, config: Any) -> Files:
    """Add the full benchmark results to the site under ``results/``."""
    results = _root(config) / "benchmarks" / "results"
    for path in sorted(results.iterdir()):
        if path.suffix in SUFFIXES and not path.stem.endswith("_quick"):
            files.append(File.generated(config, f"results/{path.name}", abs_src_path=str(path)))
    return files


def transfer_summary(readme: str) -> str:
    """The text between the README's transfer-summary markers (each on its own line, once)."""
    lines = readme.splitlines()
    if lines.count(BEGIN) != 1 or lines.count(END) != 1 or lines.index(BEGIN) > lines.index(END):
        raise ValueError(f"README.md must hold {BEGIN!r} then {END!r}, each once on its own line")
    return "\n".join(lines[lines.index(BEGIN) + 1 : lines.index(END)]).strip("\n")


def on_page_markdown(markdown: str, page: Any, config: Any, files: Files) -> str:
    """Put the README's transfer summary where a page asks for it."""
    if INCLUDE not in markdown:
        return markdown
    summary = transfer_summary((_root(config) / "README.md").read_text(encoding="utf-8"))
    # The README links results from the repository root; the site serves them under results/.
    depth = page.file.src_uri.count("/")
    summary = summary.replace("](benchmarks/results/", "](" + "../" * depth + "results/")
    return markdown.replace(INCLUDE, summary)


def _role(m: re.Match[str]) -> str:
    name = m.group(2).split(".")[-1] if m.group(1) else m.group(2)
    return f"<code>{name}</code>"


def _wide(m: re.Match[str]) -> str:
    table = m.group(0)
    head = table.split("</tr>", 1)[0]
    return f'<div class="cg-wide">{table}</div>' if head.count("<th") >= WIDE else table


def on_page_content(html: str, page: Any, config: Any, files: Files) -> str:
    """Drop the Sphinx role prefixes of the docstrings (the names stay, as code); mark
    the wide tables."""
    return TABLE.sub(_wide, ROLE.sub(_role, html))
