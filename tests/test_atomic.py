"""Files and folders written whole or not at all."""

from __future__ import annotations

from pathlib import Path

import pytest

from mav_common.atomic import create_dir_whole, replace_text


def test_a_folder_appears_with_all_it_was_filled_with(tmp_path: Path) -> None:
    run = tmp_path / "work" / "run"
    create_dir_whole(run, lambda folder: (folder / "learner.json").write_text("{}"))
    assert [p.name for p in run.iterdir()] == ["learner.json"]
    assert list((tmp_path / "work").iterdir()) == [run]


def test_a_folder_whose_filling_fails_leaves_nothing_behind(tmp_path: Path) -> None:
    def fail(folder: Path) -> None:
        (folder / "half").write_text("x")
        raise OSError("disk full")

    with pytest.raises(OSError):
        create_dir_whole(tmp_path / "run", fail)
    assert list(tmp_path.iterdir()) == []


def test_a_folder_takes_the_place_of_an_empty_one(tmp_path: Path) -> None:
    (tmp_path / "run").mkdir()
    create_dir_whole(tmp_path / "run", lambda folder: (folder / "a").write_text("1"))
    assert (tmp_path / "run" / "a").read_text() == "1"


def test_a_file_is_replaced_whole(tmp_path: Path) -> None:
    path = tmp_path / "result.json"
    replace_text(path, "old")
    replace_text(path, "new")
    assert path.read_text() == "new"
    assert list(tmp_path.iterdir()) == [path]
