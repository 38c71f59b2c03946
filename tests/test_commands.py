"""The commands between the flags and their modules (harness/tools/commands.py): an interrupted
campaign or search exits 130 and says how to go on, and nothing else is printed."""

import pytest

from harness.cli import main

pytestmark = pytest.mark.cli


def interrupt(*args, **kwargs):
    raise KeyboardInterrupt


@pytest.mark.parametrize(
    "entry, argv, how",
    [
        ("harness.campaign.batch.run_campaign", ["batch", "paper-robustness"], "complete the campaign with\n  harness batch paper-robustness"),
        ("harness.falsify.search.run_falsify", ["falsify", "paper-wind"], "continue the search with\n  harness falsify paper-wind"),
    ],
)  # fmt: skip
def test_an_interrupt_says_how_to_go_on_and_exits_130(tmp_path, capsys, monkeypatch, entry, argv, how):
    monkeypatch.setattr(entry, interrupt)
    out = tmp_path / "o"
    assert main([*argv, "--out", str(out)]) == 130
    printed = capsys.readouterr()
    assert printed.out == ""
    assert printed.err.startswith(f"interrupted: the finished runs are in {out}; {how} --out {out} --resume")
    assert printed.err.count("\n") == 2
