"""Output files that cannot be written are refused before any work, and nothing is left behind."""

import controllers
from testbed.cli import main


def test_synthesize_refuses_a_missing_folder_before_solving(tmp_path, capsys, monkeypatch):
    def no_solve(*args, **kwargs):
        raise AssertionError("the design ran although its output cannot be written")

    monkeypatch.setattr(controllers, "design", no_solve)
    assert main(["synthesize", "--design", "cor1", "--out", str(tmp_path / "no" / "c.json")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_mjcf_onto_a_folder_leaves_no_road_file(tmp_path, capsys):
    (tmp_path / "m.xml").mkdir()
    assert main(["mjcf", "--out", str(tmp_path / "m.xml")]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.xml"]
