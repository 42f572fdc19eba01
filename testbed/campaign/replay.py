"""The worst runs of a campaign written back as scenarios that ``testbed run`` replays exactly.

    index = write_worst(folder, campaign, bases, worst_rows)     # <folder>/worst/

``worst/`` holds one scenario file per worst draw and base (``<label>-draw00017.toml``: the base
scenario with the drawn values, its car written out key by key, every key explicit), the controller
each base ran as a file beside them (``<label>.controller.json``, where it is a design or a file:
the replay needs no synthesis, cache or other file), and ``index.json`` (rank, draw, plant, the
largest limit ratio, the drawn values, and whether the replay matched). Each worst scenario is then
run by :func:`testbed.runner.run_scenario` (what ``testbed run`` does) into ``worst/runs/<name>/``, the
series of the worst runs, and its metrics are compared with the campaign's row.
"""

from __future__ import annotations

import json
from pathlib import Path

from testbed.atomic import atomic_folder, write_text
from testbed.campaign.evaluate import BaseRun
from testbed.campaign.spec import Campaign
from testbed.errors import TestbedError
from testbed.metrics import SIGNALS
from testbed.runner import run_scenario
from testbed.scenario import load_scenario
from testbed.sweep import LIMITS
from testbed.tomlfile import dumps_toml

INDEX = "index.json"
_DESIGN_KEYS = ("design", "gain", "lambda_min", "lambda_max", "delay", "mu", "constraints", "options")


def controller_file(base: BaseRun) -> str | None:
    """The controller file written beside the worst scenarios of ``base`` (None: passive or a
    reference gain, which the scenario names itself)."""
    return f"{base.label}.controller.json" if base.scenario["controller.type"] in ("design", "file") else None


def replay_data(campaign: Campaign, base: BaseRun, values: dict, draw: int) -> dict:
    """The TOML structure of one draw on one base, replayable on its own."""
    data = base.scenario.with_overrides(values).to_toml_dict()
    data["name"] = f"{campaign.name}-{base.label}-draw{draw:05d}"
    data["description"] = f"campaign {campaign.name}, draw {draw} on {base.label}"
    data["outputs"] = {"plots": True, "record": False, "series": "csv"}
    ctrl = controller_file(base)
    if ctrl is not None:
        for key in _DESIGN_KEYS:
            data["controller"].pop(key, None)
        data["controller"] |= {"type": "file", "file": ctrl}
    return data


def _header(campaign: Campaign, base: BaseRun, row: dict) -> str:
    drawn = ", ".join(f"{k} = {row[k]!r}" for k in campaign.keys)
    return (
        f"Worst case {row['rank']} of campaign {campaign.name} ({campaign.source}) for {base.label}, "
        f"{row['group_plant']} plant: draw {row['draw']}, largest hard-limit ratio {row['severity']:.4g}, "
        f"status {row['status']}.\nDrawn: {drawn}\n"
        "Replay: testbed run THIS_FILE (the car is written out key by key and the controller file lies beside "
        "it: no synthesis, cache or other file is needed)."
    )


def write_worst(folder: Path, campaign: Campaign, bases: list[BaseRun], worst: list[dict], log=None) -> list[dict]:
    """Write ``folder/worst/`` (replacing an earlier one), replay every worst scenario into
    ``worst/runs/`` and return the index (also ``worst/index.json``)."""
    by_label = {b.label: b for b in bases}
    index, files = [], {}
    for row in worst:
        base = by_label[row["scenario"]]
        name = f"{base.label}-draw{row['draw']:05d}.toml"
        files.setdefault(name, (base, row))
        index.append(
            {
                "file": name,
                "scenario": base.label,
                "plant": row["group_plant"],
                "rank": row["rank"],
                "draw": row["draw"],
                "severity": row["severity"],
                "status": row["status"],
                "values": {k: row[k] for k in campaign.keys},
                "replay_equal": None,
            }
        )
    with atomic_folder(folder, "worst", owned=lambda p: (p / INDEX).is_file(), what="worst-case folder") as tmp:
        for base in {by_label[r["scenario"]].label: by_label[r["scenario"]] for r in worst}.values():
            if controller_file(base):
                base.controller.save(tmp / controller_file(base))
        for name, (base, row) in files.items():
            data = replay_data(campaign, base, {k: row[k] for k in campaign.keys}, row["draw"])
            (tmp / name).write_text(dumps_toml(data, _header(campaign, base, row)))
        (tmp / INDEX).write_text(json.dumps(index, indent=2) + "\n")
    worst_dir = folder / "worst"
    replays = {name: _replay(worst_dir / name, log) for name in files}
    for entry, row in zip(index, worst):
        entry["replay_equal"] = _same(replays[entry["file"]], row, entry["plant"])
    write_text(worst_dir / INDEX, json.dumps(index, indent=2) + "\n")
    return index


def _replay(path: Path, log) -> dict | None:
    """metrics.json of the replay of one worst scenario, its series kept, without the plot (a
    ``testbed run`` of the file draws it); None if it failed: the row says why."""
    try:
        sc = load_scenario(path).with_overrides({"outputs.plots": False})
        return run_scenario(sc, path.parent / "runs", log=log).metrics
    except TestbedError:
        return None


#: how close a replay on the linear twin must come to its campaign row: the campaign steps its
#: draws in lockstep (testbed.sim.simulate_batch), which sums the twin's exact ZOH update in
#: another order than the one-run twin of `testbed run` (measured: 1e-15 relative), and sums its
#: RMS in time order where series_metrics sums pairwise (1.2e-15 on 67 draws of 20 s); the physics
#: model is the same bit for bit and its rows are series_metrics of the series, so its replays
#: must be exact.
LINEAR_REPLAY_RTOL = 1e-9


def _same(metrics: dict | None, row: dict, plant: str) -> bool:
    """Whether a replay's metrics equal the campaign row's: exactly on the physics model, to
    :data:`LINEAR_REPLAY_RTOL` on the linear twin (a diverged row: both diverged)."""
    if metrics is None or plant not in metrics["plants"]:
        return row["status"] != "ok" and metrics is None
    m = metrics["plants"][plant]
    pairs = [(m["rms"].get(s), row[f"{s}_rms"]) for s in SIGNALS] + [
        (m["peak"].get(s), row[f"{s}_peak"]) for s in SIGNALS
    ]
    pairs += [(m["limits"].get(k), row[f"{k}_ratio"]) for k in LIMITS]
    pairs += [(m["body_acc_wk_rms"], row["body_acc_wk_rms"]), (m["lift_off_fraction"], row["lift_off_fraction"])]
    rtol = 0.0 if plant == "physics" else LINEAR_REPLAY_RTOL
    return row["status"] == "ok" and all(a == b or abs(a - b) <= rtol * max(abs(a), abs(b)) for a, b in pairs)
