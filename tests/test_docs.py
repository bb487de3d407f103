"""The documentation as a map: the README is short and opens with the two commands, its
links resolve, and the reference pages name what the code has (every REST route)."""

from __future__ import annotations

import re
from pathlib import Path

from islandgp.coordinator.api.routes import jobs, system

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
RESULTS = ROOT / "docs" / "results"


def test_the_readme_is_a_map_with_the_two_commands_first():
    """At most 300 lines, `make run` and `make test` as its first block, the tutorial's
    heading, and every docs page it links to exists."""
    text = README.read_text()
    assert len(text.splitlines()) <= 300
    first = re.search(r"```sh\n(.*?)```", text, re.S).group(1)
    assert first.split() == ["make", "run", "make", "test"], first
    assert "\n## Tutorial: your own building\n" in text
    links = re.findall(r"\]\(((?:docs)/[^)#]+)", text)
    assert len(links) >= 10
    for link in links:
        assert (ROOT / link).exists(), link


def test_every_docs_link_to_a_page_resolves():
    """A relative link in a docs page (the results' topic pages included) names a file that
    exists, and a `#anchor` a heading of the page it points to."""

    def anchors(page: Path) -> set[str]:
        found, code = set(), False
        for line in page.read_text().splitlines():
            code ^= line.startswith("```")
            if not code and re.match(r"#{1,4} ", line):
                name = re.sub(r"[^\w\- ]", "", line.lstrip("#").strip().lower())
                found.add(name.replace(" ", "-"))
        return found

    pages = [README, *sorted((ROOT / "docs").glob("*.md")), *sorted(RESULTS.glob("*.md"))]
    for page in pages:
        for target, anchor in re.findall(r"\]\(([\w./-]*?)(?:#([\w-]+))?\)", page.read_text()):
            if target.startswith(("http", "mailto")):
                continue
            dest = (page.parent / target).resolve() if target else page
            assert dest.exists(), f"{page.name}: {target}"
            if anchor and dest.suffix == ".md":
                assert anchor in anchors(dest), f"{page.name}: {target}#{anchor}"


def test_the_results_page_is_a_map_of_one_page_per_topic():
    """docs/results.md is short and links every topic page under docs/results/, and each
    topic page links back to it."""
    text = (ROOT / "docs" / "results.md").read_text()
    assert len(text.splitlines()) <= 150
    topics = sorted(RESULTS.glob("*.md"))
    assert len(topics) >= 9
    for page in topics:
        assert f"](results/{page.name})" in text, page.name
        assert "](../results.md)" in page.read_text(), page.name


def test_the_rest_table_names_every_route():
    """Each route of the coordinator's API is a row of docs/rest.md's REST table."""
    text = (ROOT / "docs" / "rest.md").read_text()
    rows = set(re.findall(r"^\| `(GET|POST) ([^`?]+)", text, re.M))
    for router in (jobs.router, system.router):
        for route in router.routes:
            path = route.path.replace("{job_id}", "{id}")
            for method in route.methods - {"HEAD"}:
                assert (method, path) in rows, f"{method} {path} is not in docs/rest.md"
