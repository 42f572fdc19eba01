"""``testbed reproduce TARGET``: the paper's numbers beside ours, with ratios.

Targets are registered in :data:`TARGETS` (name -> "module:function"); each function
takes the parsed args and returns ``(data, render)``.
"""

from __future__ import annotations

import importlib

from testbed.commands._common import add_json
from testbed.report import emit

TARGETS = {
    "table2": "testbed.experiments.table2:run",
}


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="print the paper's numbers beside ours, with ratios")
    p.add_argument("target", choices=list(TARGETS), help="which experiment")
    p.add_argument("--vehicle", metavar="FILE", help="vehicle TOML (default: the shipped car)")
    add_json(p)
    p.set_defaults(func=run)


def run(args) -> None:
    module, func = TARGETS[args.target].split(":")
    data, render = getattr(importlib.import_module(module), func)(args)
    emit(data, args.json, render)
