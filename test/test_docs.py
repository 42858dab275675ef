"""The docs say what the code does: the topic table against CONTRACT, the README's commands and
example, every link, the citation, and the tables scripts/ generate where docs/ holds them."""

from __future__ import annotations

import re
from pathlib import Path

from quad_common.topics import CONTRACT

REPO = Path(__file__).resolve().parents[1]


def _table_rows(text: str) -> dict[str, list[str]]:
    rows = {}
    for line in text.splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0].strip("`")] = cells
    return rows


def test_topic_table_matches_the_contract() -> None:
    contract_section = (REPO / "docs/topics.md").read_text().split("\n## ", 1)[0]
    rows = _table_rows(contract_section)
    assert set(rows) == {t.name for t in CONTRACT}
    for t in CONTRACT:
        row = rows[t.name]
        assert row[1] == t.type_name, t.name
        assert row[4] == t.publisher, t.name
        if t.frame_id:
            assert f"`{t.frame_id}`" in row[2], t.name


def test_readme_quick_start_has_exactly_two_commands_and_ci_runs_the_test_one() -> None:
    readme = (REPO / "README.md").read_text()
    quick = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```bash\n(.*?)```", quick, re.S)
    assert block is not None
    commands = [ln.split("#")[0].strip() for ln in block[1].splitlines() if ln.split("#")[0].strip()]
    assert commands == ["make main", "make test"]
    assert "make test" in (REPO / ".ci/run").read_text()


# --- The README as an entry, the docs' links and the tables scripts/ generate (issue 28) ---

DOCS = (
    "README.md",
    "benchmarks/README.md",
    *(f"docs/{p.name}" for p in sorted((REPO / "docs").glob("*.md"))),
)
PENDING: set[str] = set()
"""Linked before they exist (none now)."""
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
_PATH = re.compile(r"`((?:docs|scripts|test|benchmarks|studies|src|examples)/[\w./-]*\w)`")


def _section(text: str, title: str) -> str:
    return text.split(f"\n## {title}\n", 1)[1].split("\n## ", 1)[0]


def test_readme_is_an_entry() -> None:
    readme = (REPO / "README.md").read_text()
    assert len(readme.splitlines()) <= 165  # "at most about 150", with room for issue 23's example
    titles = re.findall(r"^## (.+)$", readme, re.M)
    for title in ("Quick start", "In Python", "Bring your own controller", "Commands", "What is here",
                  "Docs", "How to cite", "License"):  # fmt: skip
        assert title in titles, title
    assert titles.index("Bring your own controller") < titles.index("Commands")
    assert "docs/controllers.md" in _section(readme, "Bring your own controller")
    from quadsim.sim.scenario import shipped_scenarios

    assert all(f"`{name}`" in readme for name in shipped_scenarios())  # every one named, none buried
    # Speed lives in benchmarks/README.md only: no benchmark table in the entry.
    assert "x real time (" not in readme and "| ratio |" not in readme


def test_every_link_and_named_path_in_the_docs_exists() -> None:
    missing = []
    for doc in DOCS:
        text = (REPO / doc).read_text()
        for target in _LINK.findall(text):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue
            path = (REPO / doc).parent / target.split("#", 1)[0]
            if path.resolve().relative_to(REPO).as_posix() not in PENDING and not path.exists():
                missing.append(f"{doc}: link {target}")
        for named in _PATH.findall(text):
            if named not in PENDING and not (REPO / named).exists():
                missing.append(f"{doc}: `{named}`")
    assert not missing, "\n".join(missing)


def test_the_readme_python_example_runs(monkeypatch, capsys) -> None:
    """The README's example, as printed, on 2 s flights (the shipped durations: same code path)."""
    import quadsim.sim.scenario as scenario

    block = re.search(r"```python\n(.*?)```", _section((REPO / "README.md").read_text(), "In Python"), re.S)
    assert block is not None
    load = scenario.load_scenario
    monkeypatch.setattr(scenario, "load_scenario", lambda *a, **k: load(*a, **{**k, "duration": 2.0}))
    exec(compile(block[1], "README.md (In Python)", "exec"), {"__name__": "readme_example"})
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split(":")[0] for ln in lines] == ["pd", "adaptive", "adaptive_integral"]
    assert all("completed at 2.0 s" in ln for ln in lines), lines


def test_citation_cff_cites_the_project_and_the_paper() -> None:
    import yaml

    cff = yaml.safe_load((REPO / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0"
    assert cff["type"] == "software" and cff["license"] == "Apache-2.0"
    assert cff["message"] and cff["title"].startswith("quadsim") and cff["authors"]
    assert all(a.get("name") or a.get("family-names") for a in cff["authors"])
    paper = cff["references"][0]
    assert paper["type"] == "article"
    readme = (REPO / "README.md").read_text()
    assert f"*{paper['title']}*" in readme  # the title the README's first lines name
    cite = re.sub(r"^> ?", "", _section(readme, "How to cite"), flags=re.M)
    assert " ".join(paper["title"].split()) in " ".join(cite.split())
    for a in paper["authors"]:
        assert f"{a['given-names']} {a['family-names']}" in cite, a
    assert "CITATION.cff" in cite


def _scripts_importable() -> None:
    import sys

    scripts = str(REPO / "scripts")  # the scripts import their sibling doctables
    if scripts not in sys.path:
        sys.path.insert(0, scripts)


def _script(name: str):
    import importlib.util

    _scripts_importable()
    spec = importlib.util.spec_from_file_location(f"scripts_{name}", REPO / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _keys(rows: list[str], n: int = 2) -> list[tuple[str, ...]]:
    return [tuple(c.strip().strip("`") for c in r.strip("|").split("|")[:n]) for r in rows]


def test_the_results_tables_are_what_the_script_prints() -> None:
    """docs/results.md holds scripts/results_table.py's two tables: every scenario and controller,
    and the hover rows (and one goals row) flown again here give the same digits."""
    from quadsim.sim.scenario import shipped_scenarios

    rt = _script("results_table")
    from doctables import rows_under

    text = (REPO / "docs/results.md").read_text()
    rows = rows_under(text, rt.HEADER)
    def own(s: str) -> list[str]:
        return [label for label, _ in rt.OWN.get(s, ())]

    assert _keys(rows) == [(s, c) for s in shipped_scenarios() for c in [*rt.CONTROLLERS, *own(s)]]
    goals = rows_under(text, rt.GOALS_HEADER)
    assert _keys(goals) == [
        (s, c)
        for s in rt.GOALS
        for c in [*rt.CONTROLLERS, *own(s), *([rt.PRINTED_LABEL] if s == "paper-sim-feasible" else [])]
    ]
    for controller in rt.CONTROLLERS:
        assert rt._fmt("hover", controller, rt._row("hover", controller)) in rows, controller
    assert rt._goal_row("payload-step", "adaptive", rt._row("payload-step", "adaptive")) in goals


def test_the_other_generated_tables_have_their_scripts_headers_and_rows() -> None:
    """The tables whose flights are too long for a test (RotorPy, the sweeps): their header rows
    are the scripts' own, and their rows the ones each script prints."""
    pt = _script("plants_table")
    from doctables import rows_under

    plants_doc = (REPO / "docs/plants.md").read_text()
    assert _keys(rows_under(plants_doc, pt.HEADER)) == [(c, p) for c in pt.CONTROLLERS for p in pt.PLANTS]
    assert _keys(rows_under(plants_doc, pt.ABLATION_HEADER), 1) == [(label,) for label, _, _ in pt.ABLATION]
    results_doc = (REPO / "docs/results.md").read_text()
    mc = _script("montecarlo_table")
    shipped = ("adaptive", "adaptive_integral", "pd")
    assert _keys(rows_under(results_doc, mc.HEADER), 1) == [
        *((c,) for c in shipped), *((f"{c}, before",) for c in shipped)
    ]
    bl = _script("boundary_layer_study")
    assert {k[0] for k in _keys(rows_under(results_doc, bl.HEADER), 1)} == set(bl.STYLE)


def test_doctables_replace_only_the_rows_under_their_header() -> None:
    _scripts_importable()
    from doctables import replace_rows, rows_under, separator

    header = "| a | b |"
    text = f"before\n\n{header}\n{separator(header)}\n| 1 | 2 |\n| 3 | 4 |\n\nafter\n"
    new = replace_rows(text, header, ["| 5 | 6 |"])
    assert new == f"before\n\n{header}\n|---|---|\n| 5 | 6 |\n\nafter\n"
    assert rows_under(new, header) == ["| 5 | 6 |"]


def test_the_readme_controller_example_flies(tmp_path: Path) -> None:
    """The README's own controller, as printed, in a file: it holds hover's 1 m, and its
    parameter reaches it through controller.params."""
    from quadsim.sim.flight import fly
    from quadsim.sim.scenario import load_scenario

    section = _section((REPO / "README.md").read_text(), "Bring your own controller")
    block = re.search(r"```python\n(.*?)```", section, re.S)
    assert block is not None
    (tmp_path / "hover.py").write_text(block[1])
    spec = f"{tmp_path / 'hover.py'}:Hover"
    result = fly(load_scenario("hover", ["controller.params.kz=6"], duration=6.0, controller=spec))
    assert result.status.value == "completed"
    assert abs(result.log.position[-1][2] - 1.0) < 0.01
