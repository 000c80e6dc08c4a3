"""`inspector label FOLDER -o FOLDER`: the refusals a user sees (one line, exit 2)."""

from __future__ import annotations

from pathlib import Path

import pytest

from inspector.cli import main


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_an_empty_folder_is_refused(tmp_path: Path, capsys) -> None:
    (tmp_path / "raw").mkdir()
    assert main(["label", str(tmp_path / "raw"), "-o", str(tmp_path / "out")]) == 2
    assert _one_line(capsys) == (
        f"inspector label: error: {tmp_path / 'raw'}: no .mcap captures in this folder"
    )
    assert not (tmp_path / "out").exists()


def test_calibration_captures_of_a_folder_are_its_own(tmp_path: Path, capsys) -> None:
    argv = ["label", str(tmp_path), "-o", str(tmp_path / "out"), "--handeye", "he.mcap"]
    assert main(argv) == 2
    assert "drop --handeye / --tip" in _one_line(capsys)


@pytest.mark.parametrize("same", [True, False])
def test_the_output_must_be_another_folder(tmp_path: Path, same: bool, capsys) -> None:
    raw = tmp_path / "raw"
    raw.mkdir()
    (raw / "a.mcap").write_bytes(b"")
    out = raw if same else tmp_path / "file.mcap"
    if not same:
        out.write_bytes(b"x")
    assert main(["label", str(raw), "-o", str(out)]) == 2
    line = _one_line(capsys)
    assert ("is the folder of the raw captures" if same else "-o must be a folder") in line
