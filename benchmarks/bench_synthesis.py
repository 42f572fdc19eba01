"""Synthesis timings: cor1 and thm1 end to end (search, solves, reconstruction, certificate) and
each certificate alone, with solver iterations, side by side in one run.

    python benchmarks/bench_synthesis.py

Targets on the 2-core CI machine: cor1 with constraints < 5 s, thm1 < 60 s, a certificate < 1 s.
"""

from __future__ import annotations

import time

from controllers.certificate import verify
from controllers.design import design
from testbed.plant import quarter_car
from testbed.report import table
from testbed.vehicle import load_vehicle

TARGETS = {"cor1": 5.0, "thm1": 60.0, "sf": 5.0}
CERT_TARGET = 1.0


def main() -> None:
    plant = quarter_car(load_vehicle())
    rows = []
    for name, kw in (("cor1", {}), ("sf", {}), ("thm1", {"delay": 0.005})):
        t0 = time.perf_counter()
        r = design(plant, name, (0.4, 1.0), **kw)
        total = time.perf_counter() - t0
        t1 = time.perf_counter()
        verify(r.controller, plant, (0.4, 1.0), delay=kw.get("delay", 0.0))
        cert = time.perf_counter() - t1
        rows.append([name, total, TARGETS[name], total / TARGETS[name], r.info["iterations"], len(r.info["search"]),
                     cert, cert / CERT_TARGET, r.gamma])
    print(table(rows, ["design", "end-to-end s", "target s", "ratio", "solver iterations", "LMI solves (search)",
                       "certificate s", "cert/target", "gamma"],
                title="synthesis on lambda in [0.4, 1] (Clarabel via cvxpy; ratio < 1 meets the target)"))


if __name__ == "__main__":
    main()
