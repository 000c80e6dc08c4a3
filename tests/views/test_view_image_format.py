"""`inspector view` / `demo`: which image format each output gets by default."""

from __future__ import annotations

import argparse

import pytest

from inspector.cli import main
from inspector.commands.view import _image_format


def _args(**kw: object) -> argparse.Namespace:
    return argparse.Namespace(**{"image_format": None, "png": False, **kw})


def test_web_sends_jpeg_unless_asked_for_lossless() -> None:
    assert _image_format(_args(), "web") == "jpeg"
    assert _image_format(_args(png=True), "web") == "source"
    assert _image_format(_args(image_format="png"), "web") == "png"
    # Files and the native viewer keep the recording's own (lossless) bytes.
    assert _image_format(_args(), "save") == "source"
    assert _image_format(_args(), "spawn") == "source"


def test_png_and_another_image_format_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["view", "missing.mcap", "--web", "--png", "--image-format", "jpeg"])
    assert code == 2
    err = capsys.readouterr().err
    assert err.strip() == (
        "inspector view: error: field 'png': --png and --image-format jpeg disagree: give one"
    )
