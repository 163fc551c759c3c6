"""The documentation: the README's limits, every page reachable and every link resolving, the
generated pages as their generators write them, and the code examples of the pages running.

- The README has at most 200 lines and names no commit and no date but the results summary's
  "As of" line; it links every page under docs/, and every relative link of the README, the
  changelog and the pages resolves (anchors included). The generated results pages may be absent.
- Results pages (docs/results/*.md, `python -m ssm_imitation.report SWEEP --docs docs/results`):
  a page that is present has a complete header and tables that parse; where its sweep folder is
  present (multirun/<name>), the page is what the report writes from it.
- docs/performance.md is what `tools/performance_page.py` writes from benchmarks/*.json.
- Every ```python block of the pages runs as written from a clean install (the built wheel in a
  fresh venv, an empty working folder shared by all blocks, in page order). A block whose first
  line is `# needs: MODULE` runs where MODULE is installed, else it is skipped.
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest
import yaml

from ssm_imitation.report.pages import PAGES, page_problems, split_page, table_problems

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
DOCS = REPO / "docs"
RESULTS = DOCS / "results"
GENERATED = {RESULTS / name for name in PAGES.values()}  # written by the report; absent until a study ran
PAGE_FILES = sorted(p for p in DOCS.rglob("*.md"))
# where each ecosystem's example lives: (page, a word of the heading above its python blocks)
ECOSYSTEMS = {"robosuite": ("robot-and-tasks.md", "robosuite"), "TorchRL": ("encoders.md", "TorchRL"),
              "robomimic": ("demonstrations.md", "robomimic"), "LeRobot": ("demonstrations.md", "LeRobot"),
              "Hydra": ("configuration.md", "Hydra"), "torch.export": ("encoders.md", "Export")}
AS_OF = re.compile(r"^As of \d{4}-\d\d-\d\d\b")
SUMMARY = ("<!-- results summary", "<!-- end of the results summary -->")
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
_FENCE = re.compile(r"^```.*?^```", flags=re.S | re.M)


# ---------------------------------------------------------------- the README


def test_the_readme_is_at_most_200_lines():
    assert len(README.read_text().splitlines()) <= 200


def test_the_readme_names_no_commit_and_no_date_but_the_results_summarys():
    lines = README.read_text().splitlines()
    starts = [i for i, line in enumerate(lines) if line.startswith(SUMMARY[0])]
    ends = [i for i, line in enumerate(lines) if line.startswith(SUMMARY[1])]
    assert len(starts) == len(ends) == 1 and starts[0] < ends[0], "one marked results summary"
    as_of = [i for i, line in enumerate(lines) if AS_OF.match(line)]
    assert len(as_of) == 1 and starts[0] < as_of[0] < ends[0], "one 'As of <date>' line, in the summary"
    commit = re.compile(r"\b(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}\b")
    month = r"(Jan|Feb|Mar|Apr|May|Jun|Jul|Aug|Sep|Oct|Nov|Dec)[a-z]*\.?"
    date = re.compile(rf"\b\d{{4}}-\d\d(-\d\d)?\b|\b\d{{1,2}} {month} \d{{4}}\b|\b{month} \d{{1,2}},? \d{{4}}\b|\b{month} \d{{4}}\b")
    for i, line in enumerate(lines):
        assert not commit.search(line), f"README line {i + 1} names a commit: {line}"
        if i != as_of[0]:
            assert not date.search(line), f"README line {i + 1} holds a date: {line}"


def test_every_docs_page_is_linked_from_the_readme():
    linked = {(README.parent / target.split("#")[0]).resolve() for target in _links(README)}
    expected = set(PAGE_FILES) | GENERATED
    assert not {p for p in expected if p.resolve() not in linked}, "pages the README does not link"


def _links(page: Path) -> list[str]:
    """The relative link targets of a Markdown page (not inside code blocks)."""
    text = _FENCE.sub("", page.read_text())
    return [t for t in _LINK.findall(text) if not re.match(r"[a-z]+:", t)]


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for line in _FENCE.sub("", page.read_text()).splitlines():
        m = re.match(r"#{1,6} (.+)", line)
        if m:
            slug = _slug(m.group(1))
            n = seen.get(slug, 0)
            seen[slug] = n + 1
            out.add(slug if n == 0 else f"{slug}-{n}")
    return out


@pytest.mark.parametrize("page", [README, REPO / "CHANGELOG.md", *PAGE_FILES], ids=lambda p: str(p.relative_to(REPO)))
def test_every_link_resolves(page):
    for target in _links(page):
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page.resolve()
        if not file.exists():
            generated = file in {g.resolve() for g in GENERATED} or (page.parent == RESULTS and path.startswith("figures/"))
            assert generated, f"{page.name}: {target} does not exist"
            continue
        assert file.is_relative_to(REPO), f"{page.name}: {target} is outside the repository"
        if anchor and file.suffix == ".md":
            assert anchor in _anchors(file), f"{page.name}: {target}: no heading with that anchor"


# ---------------------------------------------------------------- the generated pages


@pytest.mark.parametrize("name", sorted(PAGES.values()))
def test_a_committed_results_page_has_its_header_and_tables_that_parse(name):
    page = RESULTS / name
    if not page.is_file():
        pytest.skip(f"{page.relative_to(REPO)} is not generated yet")
    assert page_problems(page.read_text()) == []
    rows, body = split_page(page.read_text())
    for figure in re.findall(r"!\[[^\]]*\]\((figures/[^)]+)\)", body):
        assert (RESULTS / figure).is_file(), f"{name} shows {figure}, which is not beside it"


@pytest.mark.parametrize("study,name", sorted(PAGES.items()))
def test_a_committed_results_page_is_what_the_report_writes_from_its_sweep(study, name, tmp_path):
    page = RESULTS / name
    if not page.is_file():
        pytest.skip(f"{page.relative_to(REPO)} is not generated yet")
    rows, body = split_page(page.read_text())
    sweep = REPO / "multirun" / rows["sweep folder"].split("`")[1]
    if not sweep.is_dir():
        pytest.skip(f"its sweep folder {sweep.relative_to(REPO)} is not here")
    if study == "select":
        from ssm_imitation.report.selection import write_selection_report as write
    else:
        from ssm_imitation.report.paper import write_paper_report as write
    assert write(sweep, out=tmp_path).read_text() == body


def _synthetic_selection(sweep: Path) -> None:
    """A finished +experiment=select sweep folder of two encoders' candidates (records only)."""
    for block, width in (("mamba", "model.d_model"), ("lstm", "model.hidden")):
        for w, k in ((16, 1), (32, 3)):
            for task in ("cup_placing", "case_loading"):
                folder = sweep / f"{block}-task={task}-{width.split('.')[1]}={w}-dropout=0.0-robust=none"
                (folder / ".hydra").mkdir(parents=True)
                (folder / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(
                    [f"task={task}", f"{width}={w}", "model.dropout=0.0", "robust=none"]))
                (folder / "config.yaml").write_text(yaml.safe_dump(
                    {"task": {"name": task}, "seed": 0, "train": {"seed": None}, "study": {"name": "select"}}))
                (folder / "metrics.json").write_text(json.dumps(
                    {"train": {"best_val_loss": 0.2}, "online": {"split": "validation", "successes": k, "trials": 10}}))


def test_the_report_writes_a_results_page_with_its_header(tmp_path, monkeypatch, capsys):
    from ssm_imitation.report.__main__ import main

    sweep, docs = tmp_path / "multirun" / "select", tmp_path / "docs" / "results"
    _synthetic_selection(sweep)
    monkeypatch.chdir(tmp_path)
    assert main([str(sweep), "--docs", "docs/results"]) == 0
    page = (docs / "selection.md").read_text()
    assert page_problems(page) == []
    rows, body = split_page(page)
    assert body == (sweep / "report" / "selection.md").read_text()
    assert rows["command"] == "`python -m ssm_imitation.report multirun/select --docs docs/results`"
    assert rows["sweep folder"] == "`select` (8 finished runs)"
    assert "| `model.d_model=32 model.dropout=0.0 robust=none` **(chosen)** | 3/10 | 3/10 |" in page
    broken = page.replace("| 3/10 | 3/10 |", "| 3/10 |", 1)
    assert any("cells in a table" in p for p in page_problems(broken))
    assert page_problems(page.replace("| date |", "| dated |")) == ["header row 'date' is missing or empty"]


def _tool(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_performance_page_is_what_its_records_give():
    tool = _tool("performance_page")
    assert (DOCS / "performance.md").read_text() == tool.render(tool.load_records()), \
        "docs/performance.md is stale: run python tools/performance_page.py"


def test_the_performance_page_shows_each_record_and_its_targets():
    tool, records = _tool("performance_page"), _tool("_records")
    rows = [records.row("teleop, compiled substeps", 1.84, "x", "raw mj_step x50", "<= 2", "40 us per substep"),
            records.row("collection trial | cup placing", 17.5, "x real time", "simulated time", ">= 20"),
            records.row("policy step", 0.25, "ms", "-")]
    record = {"bench": "controller", "command": "python tools/bench_controller.py", "commit": "abc1234",
              "date": "2026-01-01T00:00:00+00:00", "machine": {"cpu": "CPU", "cores": 2}, "rows": rows}
    page = tool.render({"controller": record})
    assert table_problems(page) == []
    assert "| [controller](#controller) | teleop, compiled substeps | 1.84 x | <= 2 | yes |" in page
    assert "| collection trial \\| cup placing | 17.5 | x real time | simulated time | >= 20 | **no** | – |" in page
    assert "## Not recorded yet" in page and "python tools/bench_link.py RUN_FOLDER" in page
    assert "`python tools/bench_controller.py`" in page and "abc1234" in page


# ---------------------------------------------------------------- the examples


def snippets() -> dict[tuple[str, str], list[str]]:
    """{(page, the heading above): its python blocks} of every page but the generated ones, in order."""
    out: dict[tuple[str, str], list[str]] = {}
    for page in PAGE_FILES:
        if page.parent == RESULTS:
            continue
        heading = ""
        for m in re.finditer(r"^(#{1,6} [^\n]+)$|^```python\n(.*?)^```", page.read_text(), flags=re.S | re.M):
            if m.group(1):
                heading = m.group(1).lstrip("#").strip()
            else:
                out.setdefault((page.name, heading), []).append(m.group(2))
    return out


def test_every_ecosystem_has_an_example():
    found = snippets()
    for name, (page, word) in ECOSYSTEMS.items():
        assert any(p == page and word in h and blocks for (p, h), blocks in found.items()), f"no {name} example in {page}"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """One working folder for all examples (the robomimic and LeRobot loaders read the exports)."""
    return tmp_path_factory.mktemp("docs")


@pytest.mark.parametrize("page", sorted({p for p, _ in snippets()}))
def test_the_examples_run_from_a_clean_install(page, installed, workdir):
    env = {"SSM_IMITATION_DATA": str(workdir / "demos")}
    ran = 0
    for (p, heading), blocks in snippets().items():
        if p != page:
            continue
        for i, code in enumerate(blocks):
            need = re.match(r"# needs: (\S+)", code)
            if need and importlib.util.find_spec(need.group(1)) is None:
                continue
            path = workdir / f"{re.sub(r'[^a-z]+', '_', (page + ' ' + heading).lower())}_{i}.py"
            path.write_text(code)
            out = installed.run(["-", str(path)], cwd=workdir, env=env, timeout=600)
            assert out.stdout.strip(), f"{page}, {heading}, block {i} printed nothing"
            ran += 1
    if not ran:
        pytest.skip(f"no example of {page} can run here")
