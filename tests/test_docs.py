"""The documentation builds and keeps its contracts.

The code fences themselves run as tests through pytest-markdown-docs (``--markdown-docs``
in the pytest options); this file checks what that plugin does not: the MkDocs site builds
with ``--strict`` (no broken link, reference or docstring), it serves the benchmark
figures, the README keeps the markers the transfer benchmark rewrites, and every fence
that is not run says where its code runs instead.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = ROOT / "README.md"

FENCE = re.compile(r"^```(\S*)([^\n]*)$", re.MULTILINE)
LINK = re.compile(r"\]\(((?:docs|benchmarks)/[^)#\s]+)(?:#([^)\s]+))?\)")
HEADING = re.compile(r"^#{1,6} (.+)$", re.MULTILINE)
#: Pages of the documentation written alongside this one; the README may link to them first.
PENDING_PAGES: set[str] = set()
CODE_BLOCK = re.compile(r"^```.*?^```", re.MULTILINE | re.DOTALL)


def markdown_files() -> list[Path]:
    return [README, *sorted(DOCS.rglob("*.md"))]


def python_fences(text: str) -> list[tuple[int, str, str]]:
    """``(line, info string, preceding prose)`` of every ```python fence opening in ``text``."""
    fences, inside, last_close = [], False, 0
    for m in FENCE.finditer(text):
        if inside:
            inside, last_close = False, m.end()
            continue
        inside = True
        if m.group(1) in ("python", "py", "python3"):
            line = text.count("\n", 0, m.start()) + 1
            fences.append((line, m.group(2).strip(), text[last_close : m.start()]))
    return fences


def test_mkdocs_build_strict(tmp_path: Path) -> None:
    """``mkdocs build --strict`` succeeds: every link, anchor and API reference resolves."""
    site = tmp_path / "site"
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "--site-dir", str(site)],
        cwd=ROOT,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}"
    # The hook serves the full benchmark figures (not the quick ones) beside the pages.
    figures = {p.name for p in (ROOT / "benchmarks" / "results").glob("*.png")}
    served = {p.name for p in (site / "results").glob("*.png")}
    assert served == {f for f in figures if not f.endswith("_quick.png")}
    # The benchmarks page shows the README's transfer summary, whatever the benchmark last wrote there.
    page = (site / "benchmarks" / "index.html").read_text(encoding="utf-8")
    readme = README.read_text(encoding="utf-8")
    summary = readme.split("<!-- BEGIN transfer-summary -->")[1].split("<!-- END transfer-summary -->")[0]
    table = [line for line in summary.splitlines() if line.startswith("| ")]
    first_scenario = table[1].split("|")[1].strip()  # the row after the header
    assert "include transfer-summary" not in page and f"<td>{first_scenario}</td>" in page
    # The API reference is generated from the docstrings, not left as a ::: directive.
    api = (site / "api" / "centroids" / "index.html").read_text(encoding="utf-8")
    assert "estimate_centroid" in api and ":::" not in api
    assert "Algorithms" in api  # a phrase of estimate_centroid's docstring


def test_readme_keeps_the_transfer_summary_markers() -> None:
    """The transfer benchmark rewrites what lies between the two markers: each is on its own line, once."""
    lines = README.read_text(encoding="utf-8").splitlines()
    begin = [i for i, line in enumerate(lines) if line == "<!-- BEGIN transfer-summary -->"]
    end = [i for i, line in enumerate(lines) if line == "<!-- END transfer-summary -->"]
    assert len(begin) == 1 and len(end) == 1 and begin[0] < end[0]
    assert any(line.startswith("| scenario |") for line in lines[begin[0] : end[0]])


def slug(heading: str) -> str:
    """The anchor MkDocs' table of contents gives a heading (lower case, words joined by ``-``)."""
    text = re.sub(r"[`*_]", "", heading).strip().lower()
    return re.sub(r"[-\s]+", "-", re.sub(r"[^\w\s-]", "", text))


def test_readme_links_resolve() -> None:
    """The README is not built by MkDocs: its links into docs/ and benchmarks/ are checked here
    (file and anchor), except for the pages still being written elsewhere."""
    for target, anchor in LINK.findall(README.read_text(encoding="utf-8")):
        path = ROOT / target
        if target in PENDING_PAGES and not path.exists():
            continue
        assert path.exists(), f"README links to {target}, which does not exist"
        if anchor:
            prose = CODE_BLOCK.sub("", path.read_text(encoding="utf-8"))
            anchors = {slug(h) for h in HEADING.findall(prose)}
            assert anchor in anchors, f"README links to {target}#{anchor}; headings: {sorted(anchors)}"


@pytest.mark.parametrize("path", markdown_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_fences_not_run_say_where_they_run(path: Path) -> None:
    """A ```python notest fence is allowed only with a reason: the prose just before it names the
    benchmark or test that runs the same code (``benchmarks/....py``, ``tests/....py`` or
    ``centroid-gym bench``)."""
    for line, info, prose in python_fences(path.read_text(encoding="utf-8")):
        assert info in ("", "notest"), f"{path.name}:{line}: unknown fence options {info!r}"
        if info == "notest":
            assert re.search(r"(benchmarks|tests)/[\w/]+\.py|centroid-gym bench", prose[-600:]), (
                f"{path.name}:{line}: a notest fence must say which benchmark or test runs its code"
            )
