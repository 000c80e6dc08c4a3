"""Commands that take labelled recordings: a glob's prediction / track files are skipped, said
once; a derived file named alone is refused with what it is."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import pytest

from inspector.cli import main
from inspector.errors import InputError, RecordingError
from inspector.recording import SequenceReader
from inspector.recording.inputs import describe_file, labelled_recordings, require_labels

SAMPLES = Path(__file__).resolve().parents[2] / "recordings"
NAMES = ("sample.mcap", "sample.pred-ssdaf-stereo3d.mcap", "sample.track-ssdaf-stereo3d.mcap")


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("labelled")
    for name in NAMES:
        shutil.copyfile(SAMPLES / name, d / name)
    return d


def test_a_folder_or_a_glob_keeps_the_labelled_recordings(
    folder: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING)
    assert labelled_recordings([folder]) == [folder / "sample.mcap"]
    globbed = sorted(folder.glob("*.mcap"))  # what the shell makes of data/labelled/*.mcap
    assert len(globbed) == 3
    assert labelled_recordings(globbed) == [folder / "sample.mcap"]
    said = [r.getMessage() for r in caplog.records]
    assert len(said) == 2  # once per call, not once per file
    assert all(
        "skipped 1 predictions file, 1 track file (not labelled recordings)" in m for m in said
    )


def test_a_derived_file_alone_is_kept_and_then_named(folder: Path) -> None:
    pred = folder / "sample.pred-ssdaf-stereo3d.mcap"
    assert labelled_recordings([pred]) == [pred]
    with SequenceReader(pred) as rd:
        assert describe_file(pred, rd.kind) == "a predictions file (kind predictions)"
        with pytest.raises(RecordingError, match="give the labelled recording it was made"):
            require_labels(rd)
    track = folder / "sample.track-ssdaf-stereo3d.mcap"
    with SequenceReader(track) as rd:
        assert describe_file(track, rd.kind) == "a track file (kind predictions)"


def test_nothing_labelled_left(tmp_path: Path) -> None:
    shutil.copyfile(SAMPLES / NAMES[1], tmp_path / NAMES[1])
    with pytest.raises(InputError, match="no labelled recordings in .*: only 1 predictions file"):
        labelled_recordings([tmp_path])
    with pytest.raises(InputError, match="no such file or folder"):
        labelled_recordings([tmp_path / "missing"])


def test_stats_over_a_glob_after_predict(
    folder: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    caplog.set_level(logging.WARNING)
    globbed = [str(p) for p in sorted(folder.glob("*.mcap"))]
    assert main(["stats", *globbed, "--out", str(tmp_path / "stats")]) == 0
    assert "1 sequences, 60 frames" in capsys.readouterr().out
    assert json.loads((tmp_path / "stats" / "stats.json").read_text())["counts"]["total"] == 60
    assert sum("skipped 1 predictions file, 1 track file" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize(
    ("name", "what"),
    [
        (NAMES[1], "a predictions file (kind predictions)"),
        (NAMES[2], "a track file (kind predictions)"),
    ],
)
def test_stats_of_a_derived_file_says_what_it_is(
    folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, what: str
) -> None:
    assert main(["stats", str(folder / name), "--out", str(tmp_path / "stats")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    assert f"{what} has no /labels: give the labelled recording it was made from" in err[0]
    assert "inspector label" not in err[0]  # the wrong advice of before
