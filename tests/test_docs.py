"""The README and the docs stay true: their Python snippets run, their links resolve inside
the checkout, and the README's results table is the benchmark report's summary."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "configs" / "train" / "README.md"]


def snippets(page: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)


SNIPPETS = [(page, k, code) for page in PAGES for k, code in enumerate(snippets(page))]


def test_the_pages_have_snippets() -> None:
    assert len(snippets(ROOT / "README.md")) >= 2


@pytest.mark.parametrize(("page", "k", "code"), SNIPPETS, ids=[f"{p.relative_to(ROOT)}#{k}" for p, k, _ in SNIPPETS])
def test_snippet_runs(page: Path, k: int, code: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    monkeypatch.setenv("SDL_VIDEODRIVER", "offscreen")
    exec(compile(code, f"{page.name} snippet {k}", "exec"), {"__name__": "__snippet__"})


LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_links_resolve_inside_the_checkout(page: Path) -> None:
    for target in LINK.findall(page.read_text()):
        if target.startswith(("http://", "https://")):
            continue
        path = (page.parent / target).resolve()
        assert path.exists(), f"{page.name} links to {target}, which does not exist"
        assert ROOT in path.parents or path == ROOT, f"{page.name} links outside the checkout: {target}"


def _table(text: str, start: str) -> list[str]:
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(start))
    out = []
    for line in lines[i:]:
        if not line.startswith("|"):
            break
        out.append(line)
    return out


def test_the_readme_results_table_is_the_reports_summary() -> None:
    readme = (ROOT / "README.md").read_text()
    report = (ROOT / "reports" / "benchmark" / "report.md").read_text()
    summary = _table(report.split("## Summary", 1)[1].lstrip("\n"), "| controller |")
    block = readme.split("<!-- results-table", 1)[1].split("-->", 1)[1]
    assert _table(block.lstrip("\n"), "| controller |") == summary
    assert len(summary) >= 4


def test_the_readme_is_a_front_page() -> None:
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 230
    first_screen = "\n".join(lines[:40])
    assert "pip install" in first_screen and "pytest" in first_screen and "fourws benchmark" in first_screen
    assert "../shared" not in (ROOT / "README.md").read_text()
