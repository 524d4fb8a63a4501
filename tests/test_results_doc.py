"""The results tables of README.md and docs/ are what the raw files under docs/results/ give, the README
stays a manual (short, no dated or process headings), and every kept result folder has its manifest
and is cited by a page."""

import json
import re
import shutil
from pathlib import Path

import pytest

from warehouse import report

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_every_generated_block_is_what_the_raw_files_give():
    pages = report.render_all(ROOT)
    assert ROOT / "README.md" in pages, "README.md has no generated results block"
    for path, text in pages.items():
        assert path.read_text() == text, f"{path.relative_to(ROOT)} is out of date: run make results"


def test_the_readme_carries_the_headline_blocks():
    text = (ROOT / "README.md").read_text()
    for name in ("table12", "scalability", "layouts", "lifelong", "peers", "timings"):
        assert f"<!-- results:{name} begin -->" in text, f"README.md lacks the {name} block"


def _data_rows(markdown: str) -> list[str]:
    return [line for line in markdown.splitlines() if line.startswith("| ") and not line.startswith("| configuration")]


@pytest.mark.parametrize("name", ["table12", "ablation"])
def test_the_generator_reproduces_the_study_own_table(name):
    """The study prints its own table (table12.md, ablation.md); the generator's statistics from the CSV
    give the same rows."""
    own = (ROOT / "docs" / "results" / name / f"{name}.md").read_text()
    generated = report.block("table12-full" if name == "table12" else "ablation", ROOT)
    assert sorted(_data_rows(generated)) == sorted(_data_rows(own))


def test_the_thesis_column_is_the_thesis():
    from curricula.stages import THESIS_SUCCESS

    assert report._thesis(ROOT) == dict(THESIS_SUCCESS)


def _copy(tmp_path: Path) -> Path:
    root = tmp_path / "repo"
    shutil.copytree(ROOT / "docs", root / "docs")
    shutil.copy(ROOT / "README.md", root / "README.md")
    return root


def test_check_names_a_page_whose_raw_file_changed(tmp_path, capsys):
    root = _copy(tmp_path)
    csv_path = root / "docs" / "results" / "table12" / "table12.csv"
    lines = csv_path.read_text().splitlines()
    header = lines[0].split(",")
    first = lines[1].split(",")
    # the schedule is quoted ("900,1400,..."), so count the success column from the end
    first[len(first) - (len(header) - header.index("success_rate"))] = "0.5"
    lines[1] = ",".join(first)
    csv_path.write_text("\n".join(lines) + "\n")
    assert report.main(["--check", "--root", str(root)]) == 1
    err = capsys.readouterr().err
    assert "README.md is out of date" in err and "docs/results.md is out of date" in err
    assert report.main(["--root", str(root)]) == 0
    assert report.main(["--check", "--root", str(root)]) == 0
    assert "0.900 ± 0.224" in (root / "README.md").read_text()


def test_a_manifest_without_its_commit_is_refused(tmp_path, capsys):
    root = _copy(tmp_path)
    path = root / "docs" / "results" / "scalability" / "manifest.json"
    manifest = json.loads(path.read_text())
    del manifest["commit"]
    path.write_text(json.dumps(manifest))
    assert report.main(["--check", "--root", str(root)]) == 2
    err = capsys.readouterr().err
    assert "scalability/manifest.json: missing commit" in err


def test_an_unknown_or_unclosed_block_is_refused_with_its_place(tmp_path):
    with pytest.raises(report.ReportError, match=r"README.md:3: unknown results block 'nope'"):
        report.fill("a\n\n<!-- results:nope begin -->\n<!-- results:nope end -->\n", ROOT, "README.md")
    with pytest.raises(report.ReportError, match="README.md: block 'timings' has no end marker"):
        report.fill("<!-- results:timings begin -->\n", ROOT, "README.md")
    with pytest.raises(report.ReportError, match="README.md:1: end of block 'timings' without its begin"):
        report.fill("<!-- results:timings end -->\n", ROOT, "README.md")


def test_a_missing_column_names_the_file_and_the_column(tmp_path):
    path = tmp_path / "runs.csv"
    path.write_text("layout,seed\ndefault,0\n")
    with pytest.raises(report.ReportError, match=r"runs.csv: missing column\(s\) starts, robots"):
        report.read_csv(path, report.LAYOUT_COLUMNS)


def test_the_readme_is_a_short_manual():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 400, f"README.md has {len(text.splitlines())} lines (at most 400)"
    for line in text.splitlines():
        if line.startswith("#"):
            assert not re.search(r"\b(19|20)\d\d\b", line), f"dated heading: {line}"
            assert not re.search(r"\b(later|before|history|this branch|issue)\b", line, re.I), \
                f"process word in a heading: {line}"


def _prose(text: str) -> str:
    """The page without its generated blocks (their source lines carry the run's date on purpose)."""
    return re.sub(r"<!-- results:(\S+) begin -->.*?<!-- results:\1 end -->", "", text, flags=re.S)


@pytest.mark.parametrize("path", PAGES, ids=lambda p: p.name)
def test_no_page_tells_history(path):
    if path.name in ("interfaces.md", "service.md", "results.md"):
        pytest.skip("generated or written elsewhere")
    prose = _prose(path.read_text())
    for pattern in (r"\b20\d\d-\d\d-\d\d\b", r"\bthis branch\b", r"\bthe issue'?s?\b", r"\*History\*"):
        found = re.search(pattern, prose, re.I)
        assert not found, f"{path.name}: {found.group(0)!r}"


def _result_folders() -> list[Path]:
    base = ROOT / "docs" / "results"
    return sorted({p.parent for p in base.rglob("*") if p.is_file() and p.name != "manifest.json"})


def test_every_result_folder_has_a_manifest_and_is_cited():
    base = ROOT / "docs" / "results"
    cited = "\n".join(p.read_text() for p in PAGES)
    for folder in _result_folders():
        owner = next((f for f in [folder, *folder.parents] if (f / "manifest.json").exists()), None)
        assert owner is not None and owner != base.parent, f"{folder.relative_to(ROOT)}: no manifest.json"
        manifest = json.loads((owner / "manifest.json").read_text())
        for key in report.MANIFEST_KEYS:
            assert manifest.get(key), f"{owner.relative_to(ROOT)}/manifest.json: no {key}"
        rel = owner.relative_to(base).as_posix()
        assert f"results/{rel}/" in cited, f"docs/results/{rel}/ is cited by no page"


def test_the_report_command_registers_as_a_subcommand(capsys):
    import argparse

    parser = argparse.ArgumentParser(prog="warehouse")
    report.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["report", "--check"])
    assert args.func is report.run
    assert args.func(args) == 0
    assert capsys.readouterr().err == ""


def test_a_root_without_results_is_refused(tmp_path, capsys):
    assert report.main(["--root", str(tmp_path)]) == 2
    assert "no docs/results/ folder" in capsys.readouterr().err


def test_a_detour_tuning_run_missing_a_layout_is_refused_naming_it(tmp_path):
    base = tmp_path / report.DETOUR_TUNING
    shutil.copytree(ROOT / report.DETOUR_TUNING, base)
    path = base / "price_2.5" / "priority_tradeoff.csv"
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], *(x for x in lines[1:] if not x.startswith("rooms_33,"))]) + "\n")
    with pytest.raises(report.ReportError, match="budget 1.25 at price 2.5 lacks a layout of"):
        report.priority_detour_tuning(tmp_path)
    shutil.rmtree(base)
    with pytest.raises(report.ReportError, match="no price_\\* folder with a manifest"):
        report.priority_detour_tuning(tmp_path)
