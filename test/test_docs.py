"""The docs say what the code does: the topic table against CONTRACT, the README's commands."""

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
