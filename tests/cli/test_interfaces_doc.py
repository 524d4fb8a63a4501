"""docs/interfaces.md says what the code does: the generated CLI and REST sections match the
parser and the OpenAPI document, and the policy-file section names every metadata key."""

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def interfaces():
    spec = importlib.util.spec_from_file_location("interfaces_script", ROOT / "scripts" / "interfaces.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_page_is_what_the_script_writes(interfaces):
    assert (ROOT / "docs" / "interfaces.md").read_text() == interfaces.render(), \
        "docs/interfaces.md is out of date: run .venv/bin/python scripts/interfaces.py"


def test_every_command_and_option_is_on_the_page(interfaces):
    from warehouse.cli import build_parser

    text = interfaces.render()
    for name, parser in interfaces._commands(build_parser(), "warehouse"):
        section = text.split(f"### `{name}`\n", 1)
        assert len(section) == 2, f"no section for {name}"
        body = section[1].split("\n### ", 1)[0]
        for action in parser._actions:
            for option in action.option_strings:
                if option not in ("-h", "--help"):
                    assert f"`{option}`" in body, f"{name} {option} missing from its section"


def test_every_route_is_on_the_page(interfaces):
    text = interfaces.rest_section()
    for route in ("/healthz", "/fleets/{fleet_id}", "/tasks/{task_id}/cancel", "/training-runs/{run_id}/cancel",
                  "/policies/{policy_id}/file", "/metrics"):
        assert f"`{route}`" in text


def test_check_mode_reports_a_stale_page(interfaces, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(interfaces, "DOC", tmp_path / "interfaces.md")
    assert interfaces.main(["--check"]) == 1
    assert "out of date" in capsys.readouterr().err
    assert interfaces.main([]) == 0
    assert interfaces.main(["--check"]) == 0


def test_the_policy_section_names_every_metadata_key(interfaces):
    from curricula.train import train_policy
    from warehouse.layout import default_layout

    documented = set(re.findall(r"`([a-z_0-9]+)`", interfaces.POLICY_SECTION))
    plain, _ = train_policy(default_layout(), episodes=(20, 20, 20, 40), seed=0)
    lifelong, _ = train_policy(default_layout(), episodes=(20, 20, 20, 40), seed=0, lifelong_episodes=5)
    assert "lifelong_stage" in lifelong.metadata
    for policy in (plain, lifelong):
        missing = set(policy.metadata) - documented
        assert not missing, f"policy metadata keys not in docs/interfaces.md: {sorted(missing)}"
