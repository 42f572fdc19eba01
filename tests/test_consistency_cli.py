"""``testbed consistency``: the table and its JSON."""

import json

from testbed.cli import main


def test_consistency_cli_json_has_fractions_under_case_tyre_signal_keys(capsys):
    assert main(["consistency", "--no-contact", "--controller", "riccati", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    key = "iso_b_40kmh_fault04_delay5ms.force.body_acc"
    assert key in data["nrms"] and 0 < data["nrms"][key] < 1e-3  # a fraction, not a percent
    assert data["eigenvalue_max_rel_err"] < 1e-4
    assert data["controllers"]["bump_passive"] == "passive"


def test_consistency_cli_refuses_a_missing_controller_file(tmp_path, capsys):
    assert main(["consistency", "--no-contact", "--controller", str(tmp_path / "none.json")]) == 2
    assert "cannot read controller file" in capsys.readouterr().err
