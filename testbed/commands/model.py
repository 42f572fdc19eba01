"""``testbed model``: print the linear plant's matrices with their names."""

from __future__ import annotations

import numpy as np

from testbed.commands._common import add_json, add_vehicle, vehicle_and_plant
from testbed.report import emit, table


def register(sub) -> None:
    p = sub.add_parser("model", help="print the linear plant (A, B1, B2, C1, D1, C2, D2, Cy)")
    add_vehicle(p, measured=True)
    add_json(p)
    p.set_defaults(func=run)


def _render(data: dict) -> str:
    parts = [data["description"], ""]
    states = data["states"]
    for key in ("A", "B1", "B2"):
        m = np.array(data[key])
        header = ["state", *(states if key == "A" else [key])]
        parts += [table([[s, *row] for s, row in zip(states, m)], header, title=key), ""]
    for key, names in (("C1", ["body_acc"]), ("C2", data["z2"]), ("Cy", data["y"])):
        m = np.array(data[key])
        d = {"C1": data["D1"], "C2": data["D2"]}.get(key)
        header = ["output", *states] + (["D"] if d is not None else [])
        rows = [[n, *row] + ([d[i][0]] if d is not None else []) for i, (n, row) in enumerate(zip(names, m))]
        parts += [table(rows, header, title=key + (f", D{key[1]}" if d is not None else "")), ""]
    parts.append("z2 limits: " + ", ".join(f"{n} {v:g}" for n, v in zip(data["z2"], data["z2_limits"])))
    return "\n".join(parts)


def run(args) -> None:
    _, plant = vehicle_and_plant(args)
    emit(plant.to_json_dict(), args.json, _render)
