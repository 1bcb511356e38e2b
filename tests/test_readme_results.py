"""The committed report and the README's results come from the stored trials alone: rerunning
`grasp_report` on results/table (its figures' provenance kept) writes docs/results.md as it is,
and the README's table is `grasp_report --headline` of the same trials."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from grasp_learning import report

REPO = Path(__file__).resolve().parents[1]
TABLE = REPO / "results" / "table"
DOC = REPO / "docs" / "results.md"

pytestmark = pytest.mark.skipif(
    not (TABLE / "trials.jsonl").exists(), reason="no stored table in results/table"
)


def test_docs_results_is_the_report_of_the_stored_trials(tmp_path) -> None:
    shutil.copytree(DOC.parent / report.FIGURES_DIR, tmp_path / report.FIGURES_DIR)
    out = tmp_path / "results.md"
    assert report.main(["--results", str(TABLE), "--out", str(out)]) == 0
    assert out.read_text() == DOC.read_text(), "docs/results.md differs: rerun grasp_report"


def test_readme_table_is_the_headline_of_the_stored_trials() -> None:
    readme = (REPO / "README.md").read_text()
    table = report.headline(*report.load(TABLE))
    assert table in readme, "README's results table differs: grasp_report --headline"
