"""`inspector COMMAND --help`: every option of every command says what it does and its default."""

from __future__ import annotations

import argparse

import pytest

from inspector.cli import COMMANDS, HelpFormatter, build_parser, main


def _subparser(name: str) -> argparse.ArgumentParser:
    parser = build_parser(name)
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


@pytest.mark.parametrize("name", [name for name, _, _ in COMMANDS])
def test_every_option_has_help_and_its_default(name: str) -> None:
    p = _subparser(name)
    fmt = HelpFormatter(prog=name)
    for action in p._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        what = f"inspector {name} {'/'.join(action.option_strings) or action.dest}"
        assert action.help and action.help.strip(), f"{what}: no help"
        shown = all(action.default is not v for v in (None, False, argparse.SUPPRESS))
        if action.option_strings and shown:
            assert "(default" in fmt._get_help_string(action), f"{what}: default not shown"
    p.format_help()  # every help string formats (no stray %)


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("train", ["--steps STEPS", "(default: 20000)", "--batch-size", "(default: 16)"]),
        ("train", ["--lr LR", "(default: 0.002)", "--holdout", "(default: 2)"]),
        ("train", ["--checkpoint-every", "(default: 250)", "--seed SEED", "--no-augment"]),
        ("eval", ["--ckpt CKPT", "stereo3d.pt)", "--runtime", "(default: torch)"]),
        ("predict", ["--top-k TOP_K", "(default: 5)", "--threads THREADS", "(default: 0)"]),
        ("score", ["--batch-size", "--threshold-mm"]),
        ("review", ["--port PORT", "(default: 8080)"]),
    ],
)
def test_the_help_shows_defaults(
    name: str, expected: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for needle in expected:
        assert needle in text, needle
