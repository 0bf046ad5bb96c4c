"""Where ``python -m runs.report`` writes: the repository's own records and report fill the
README's summary and docs/hybrid.md's tables; a report of other records writes only beside its
``--out``, unless ``--update-front-page`` asks for the front page too."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from runs import report
from usage import usage_error

REPO = Path(__file__).resolve().parent.parent
README = "# Project\n\n<!-- results-summary:start -->\nold summary\n<!-- results-summary:end -->\n"
HYBRID = "# Verdict\n\n<!-- verdict:start -->\nold tables\n<!-- verdict:end -->\n"


@pytest.fixture
def checkout(tmp_path, monkeypatch) -> Path:
    """A working directory laid out as the repository is (README.md, docs/hybrid.md with their
    markers, docs/results with a copy of the cartpole records), and a scratch copy of the same
    records beside it; the test runs in it."""
    root = tmp_path / "checkout"
    for records in (root / "docs" / "results", tmp_path / "scratch"):
        shutil.copytree(REPO / "docs" / "results" / "cartpole", records / "cartpole")
    (root / "README.md").write_text(README)
    (root / "docs" / "hybrid.md").write_text(HYBRID)
    monkeypatch.chdir(root)
    return root


def _pages(root: Path) -> tuple[str, str]:
    return (root / "README.md").read_text(), (root / "docs" / "hybrid.md").read_text()


def test_a_report_of_other_records_writes_only_beside_its_out(checkout, capsys):
    scratch = checkout.parent / "scratch"
    own_before = sorted(p.name for p in (checkout / "docs" / "results").iterdir())
    report.main(["--records", str(scratch), "--out", str(scratch / "results.md")])
    assert _pages(checkout) == (README, HYBRID)  # the front page is not the scratch report's
    assert sorted(p.name for p in (checkout / "docs" / "results").iterdir()) == own_before
    assert not (checkout / "docs" / "results.md").exists()
    assert (scratch / "results.md").is_file() and (scratch / "cartpole.png").is_file()
    assert (scratch / "headline.json").is_file()
    out = capsys.readouterr().out
    assert ("README.md, docs/hybrid.md: left untouched (the records or the report are not the "
            "repository's own; --update-front-page writes them)") in out

    elsewhere = checkout.parent / "elsewhere" / "report.md"  # a report of the own records
    report.main(["--out", str(elsewhere)])
    assert _pages(checkout) == (README, HYBRID)
    assert (elsewhere.parent / "cartpole.png").is_file()
    assert sorted(p.name for p in (checkout / "docs" / "results").iterdir()) == own_before


def test_the_repositorys_own_report_fills_the_front_page(checkout, capsys):
    report.main([])
    readme, hybrid = _pages(checkout)
    assert "old summary" not in readme and "| cartpole | ensemble |" in readme
    assert "![cartpole: best return so far, today's defaults](docs/results/cartpole.png)" in readme
    assert "old tables" not in hybrid and "| cartpole | epinet |" in hybrid
    assert (checkout / "docs" / "results.md").is_file()
    assert (checkout / "docs" / "results" / "cartpole.png").is_file()
    out = capsys.readouterr().out
    assert "README.md: results summary updated" in out
    assert "docs/hybrid.md: verdict tables updated" in out


def test_other_records_reach_the_front_page_only_when_asked(checkout, capsys):
    scratch = checkout.parent / "scratch"
    report.main(["--records", str(scratch), "--out", str(scratch / "results.md"),
                 "--update-front-page"])
    readme, hybrid = _pages(checkout)
    assert "old summary" not in readme and "old tables" not in hybrid
    assert "results summary updated" in capsys.readouterr().out


def test_an_out_that_cannot_be_written_is_one_line_before_any_work(checkout, capsys):
    (checkout / "a_file").write_text("")
    err = usage_error(report.main, ["--out", "a_file/results.md"], capsys)
    assert err == ("python -m runs.report: error: --out a_file/results.md: cannot write there "
                   f"({checkout / 'a_file'} is not a directory)")
    assert _pages(checkout) == (README, HYBRID)
    assert not (checkout / "docs" / "results.md").exists()
