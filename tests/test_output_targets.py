"""Output files that cannot be written are refused before any work, and nothing is left behind."""

import time

from testbed.cli import main


def test_synthesize_refuses_a_missing_folder_before_solving(tmp_path, capsys):
    t0 = time.perf_counter()
    assert main(["synthesize", "--design", "cor1", "--out", str(tmp_path / "no" / "c.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert time.perf_counter() - t0 < 1.0  # refused up front: a cor1 solve takes seconds


def test_mjcf_onto_a_folder_leaves_no_road_file(tmp_path, capsys):
    (tmp_path / "m.xml").mkdir()
    assert main(["mjcf", "--out", str(tmp_path / "m.xml")]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.xml"]
