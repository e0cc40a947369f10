"""The documentation site's generated pages agree with the tasks and the shipped benchmark outputs.

Every task page and ``docs/results.md`` is regenerated in memory from ``ptc_env.tasks`` and the files under
``benchmarks/results/headline/`` and compared with the committed file, so a page and the shipped results
cannot disagree; every task has a page in the site's navigation; every registered scripted policy is on
exactly one protocol-family page. No episode is simulated here.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
import yaml

from baselines import list_policies
from baselines.harness import pages
from ptc_env import get_task, list_tasks

ROOT = Path(__file__).resolve().parents[1]
HEADLINE = ROOT / pages.HEADLINE_DIR
DOCS = ROOT / pages.DOCS_DIR
REGENERATE = "run `python -m baselines.harness.pages` and commit the pages"


def _nav_pages() -> set[str]:
    def walk(node: object) -> list[str]:
        if isinstance(node, str):
            return [node]
        if isinstance(node, list):
            return [p for item in node for p in walk(item)]
        if isinstance(node, dict):
            return [p for v in node.values() for p in walk(v)]
        return []

    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    return set(walk(config["nav"]))


def test_every_generated_page_and_figure_equals_the_committed_file() -> None:
    stale = [str(p.relative_to(ROOT)) for p in pages.stale_pages(HEADLINE, DOCS, ROOT / "README.md")]
    assert stale == [], f"stale generated docs: {stale}; {REGENERATE}"


def test_every_task_has_a_page_in_the_navigation() -> None:
    nav = _nav_pages()
    generated = pages.pages(HEADLINE, DOCS)
    for name in list_tasks():
        assert DOCS / "tasks" / f"{name}.md" in generated
        assert f"tasks/{name}.md" in nav, f"{name}: add tasks/{name}.md to mkdocs.yml's nav"
        assert (HEADLINE / name / "summary.md").is_file()
    assert {"tasks/index.md", "results.md"} <= nav


def test_every_scripted_policy_is_on_exactly_one_protocol_page() -> None:
    families = {
        page.name: pages._front_matter_policies(page.read_text()) for page in sorted((DOCS / "protocols").glob("*.md"))
    }
    listed = [name for names in families.values() for name in names]
    assert sorted(listed) == sorted(list_policies()), "each policy once, in one page's front matter (policies: [...])"
    nav = _nav_pages()
    for page, names in families.items():
        text = (DOCS / "protocols" / page).read_text()
        for name in names:
            assert f"## `{name}`" in text, f"protocols/{page}: no section for {name}"
        assert f"protocols/{page}" in nav
    assert pages.protocol_pages(DOCS) == {
        name: f"protocols/{page}" for page, names in families.items() for name in names
    }


def test_a_policy_on_two_pages_is_refused(tmp_path: Path) -> None:
    (tmp_path / "protocols").mkdir()
    for page in ("a.md", "b.md"):
        (tmp_path / "protocols" / page).write_text("---\npolicies: [tbg_linear]\n---\n\n# x\n")
    with pytest.raises(ValueError, match="two protocol pages"):
        pages.protocol_pages(tmp_path)


def test_a_changed_shipped_result_makes_its_page_stale(tmp_path: Path) -> None:
    headline, docs = tmp_path / "headline", tmp_path / "docs"
    for name in list_tasks():
        (headline / name).mkdir(parents=True)
        for f in ("summary.md", "summary.json"):
            shutil.copyfile(HEADLINE / name / f, headline / name / f)
        shutil.copytree(HEADLINE / name / "figures", headline / name / "figures")
    shutil.copytree(DOCS / "protocols", docs / "protocols")
    written = pages.write_pages(headline, docs)
    assert docs / "results.md" in written and pages.stale_pages(headline, docs) == []
    summary = headline / "consensus_nominal_v0" / "summary.md"
    summary.write_text(summary.read_text().replace("| tbg_linear | 1 | — | 0.54", "| tbg_linear | 1 | — | 0.55"))
    assert set(pages.stale_pages(headline, docs)) == {docs / "tasks" / "consensus_nominal_v0.md", docs / "results.md"}


def test_the_readme_block_is_rewritten_between_its_markers_only(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n## Results\n\n{pages.README_BEGIN}\nold\n{pages.README_END}\n\n## Next\n")
    assert pages.stale_pages(HEADLINE, DOCS, readme) == [readme]
    assert pages.write_pages(HEADLINE, tmp_path / "docs", readme=readme)[0] == readme
    text = readme.read_text()
    assert text.startswith("# x\n\n## Results\n\n") and text.endswith(f"{pages.README_END}\n\n## Next\n")
    main = [n for n in list_tasks() if get_task(n).headline]
    assert "old" not in text and all(f"(docs/tasks/{name}.md)" in text for name in main)
    assert readme not in pages.stale_pages(HEADLINE, tmp_path / "docs", readme)
    plain = tmp_path / "PLAIN.md"
    plain.write_text("# no block\n")
    assert pages.write_pages(HEADLINE, tmp_path / "docs", readme=plain).count(plain) == 0


def test_a_table_cell_may_hold_a_bare_bar() -> None:
    assert pages._split_row("| policy | IQM max|v| | sat |") == ["policy", "IQM max|v|", "sat"]
    assert pages._table(["IQM max|v|"], ["---:"], [["3.6"]]).splitlines()[0] == "| IQM max\\|v\\| |"


def test_the_animation_policy_is_a_best_scripted_row() -> None:
    for name in list_tasks():
        rows = json.loads((HEADLINE / name / "summary.json").read_text())["rows"]
        scripted = [r for r in rows if r["kind"] == "scripted"]
        chosen = next(r for r in scripted if r["spec"] == pages.animation_policy(name, HEADLINE))
        assert chosen["success_1e-2"] == max(r["success_1e-2"] for r in scripted)


def test_the_notes_quote_the_studies_outputs(tmp_path) -> None:
    """Each ``{fact}`` of a task's notes is read from its study's files: change a file, the page follows."""
    research = tmp_path / "research"
    shutil.copytree(pages.RESEARCH_DIR, research)
    facts = pages.research_facts(research)
    assert set(facts) == set().union(*(re.findall(r"\{(\w+)\}", t) for t in pages.TASK_NOTES.values()))
    summary = research / "saturation" / "summary.json"
    doc = json.loads(summary.read_text())
    next(r for r in doc["rows"] if r["policy"] == "bounded plan exists")["success_1e-2"] = 0.314
    summary.write_text(json.dumps(doc))
    assert pages.research_facts(research)["saturation_feasible"] == "31 %"
    assert "in only 31 % of the validation episodes" in pages.task_notes("consensus_saturated_v0", research)
    assert "{" not in "".join(pages.task_notes(name) for name in list_tasks())
