"""The campaign's work unit: a chunk of draws evaluated by one function, on whatever executor.

    result = evaluate_chunk(chunk)        # {"rows": [...], "cpu_s": ...}: one row per draw, base and plant

A :class:`Chunk` carries everything its runs need (the resolved base scenarios, their controllers,
the certificate verdicts computed by the client, the drawn values), so a worker on another machine
needs no file, cache or output folder, and returns only rows: the time series are dropped as soon
as their metrics are computed. The three steps:

1. :func:`prepare`: each run's scenario, car, plant, road and stability envelope (per draw: the
   envelope is cheap, the full certificate is not, see docs/campaigns.md);
2. :func:`plant_metrics`: the simulation of every prepared run on one plant, stepped in lockstep
   by :func:`testbed.sim.simulate_batch` (results equal to one :func:`testbed.sim.simulate` per
   run) and reduced on the fly to :func:`testbed.metrics.series_metrics`, or the TestbedError the
   run raised;
3. :func:`table_row`: the row (drawn values, every metric, pass/fail per hard limit, certified, status).
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
from typing import Any

from threadpoolctl import threadpool_limits

from controllers.envelope import Envelope, run_envelope
from controllers.law import Controller
from testbed.build import check_controller, controller_rate_hz, plant_of, road_of, run_conditions, sim_run, vehicle_of
from testbed.errors import SimulationDiverged, TestbedError
from testbed.metrics import SIGNALS
from testbed.plant import LinearPlant
from testbed.road import RoadProfile
from testbed.run_record import faulted_car_envelopes
from testbed.scenario import Scenario
from testbed.sim import PLANTS, simulate_batch
from testbed.sweep import LIMITS
from testbed.vehicle import Vehicle

#: row columns after the drawn values, in table order (types in testbed.campaign.store)
METRIC_COLUMNS = (
    *(f"{s}_rms" for s in SIGNALS),
    "body_acc_wk_rms",
    *(f"{s}_peak" for s in SIGNALS),
    *(f"{k}_ratio" for k in LIMITS),
    "lift_off_fraction",
)
CHECK_COLUMNS = (*(f"{k}_ok" for k in LIMITS), "limits_ok", "certified", "envelope_inside")
ENVELOPE_COLUMNS = ("delay_margin_s", "max_real_pole", "sampled_spectral_radius")


@dataclasses.dataclass(frozen=True)
class BaseRun:
    """What every draw of one base scenario shares: its label, resolved scenario, controller (with
    its content digest) and the verdict of the controller's certificate recomputed on the base's
    car at the base's rate (None: the controller claims nothing)."""

    label: str
    scenario: Scenario
    controller: Controller
    controller_digest: str
    certificate_passed: bool | None


@dataclasses.dataclass(frozen=True)
class Chunk:
    """A work unit: ``draws`` = ``((draw index, {key: value}), ...)``, each run on every base."""

    bases: tuple[BaseRun, ...]
    draws: tuple[tuple[int, dict[str, Any]], ...]


@dataclasses.dataclass
class PreparedRun:
    """One draw on one base, built and ready to simulate."""

    draw: int
    base: int
    values: dict[str, Any]
    scenario: Scenario
    vehicle: Vehicle
    plant: LinearPlant
    controller: Controller
    profile: RoadProfile | None
    envelope: Envelope | None
    certified: bool | None
    run_digest: str
    error: TestbedError | None = None


def run_digest(scenario_digest: str, controller_digest: str) -> str:
    """What identifies one run's result: its scenario and its controller's content."""
    return hashlib.sha256(f"{scenario_digest}:{controller_digest}".encode()).hexdigest()[:16]


_LIMITED = False


def _one_blas_thread() -> None:
    """Once per worker process: the matrices are tiny, more BLAS threads only contend."""
    global _LIMITED
    if not _LIMITED:
        threadpool_limits(1)
        _LIMITED = True


def evaluate_chunk(chunk: Chunk) -> dict[str, Any]:
    """Every run of the chunk: ``{"rows": [row, ...] (draw, then base, then plant order),
    "cpu_s": CPU seconds this took}``. A run that diverges or fails is a row with its status."""
    _one_blas_thread()
    t0 = time.process_time()
    runs = prepare(chunk)
    rows = {}
    for plant in PLANTS:
        todo = [r for r in runs if plant in r.scenario.plants and r.error is None]
        for run, outcome in zip(todo, plant_metrics(todo, plant)):
            rows[(run.draw, run.base, PLANTS.index(plant))] = table_row(chunk.bases[run.base], run, plant, outcome)
    for run in runs:
        if run.error is not None:
            rows[(run.draw, run.base, -1)] = table_row(chunk.bases[run.base], run, "", run.error)
    return {"rows": [rows[k] for k in sorted(rows)], "cpu_s": time.process_time() - t0}


def prepare(chunk: Chunk) -> list[PreparedRun]:
    """Build every run of the chunk (a run that cannot be built carries its error)."""
    out = []
    for draw, values in chunk.draws:
        for b, base in enumerate(chunk.bases):
            sc = base.scenario.with_overrides(values)
            vehicle = vehicle_of(sc)
            plant = plant_of(sc, vehicle)
            run = PreparedRun(draw, b, values, sc, vehicle, plant, base.controller, None, None, None, "")
            run.run_digest = run_digest(sc.digest(), base.controller_digest)
            try:
                check_controller(sc, base.controller, plant)
                run.profile = road_of(sc)
                run.envelope, run.certified = _envelope(base, run)
            except TestbedError as exc:
                run.error = exc
            out.append(run)
    return out


def _envelope(base: BaseRun, run: PreparedRun) -> tuple[Envelope | None, bool | None]:
    """The run's envelope, and ``certified``: the envelope holds and models every effect of the run
    (:attr:`controllers.envelope.Envelope.covers_run`) and the controller's certificate, recomputed on
    the base's car and rate, passed (where it claims one)."""
    same_car = run.vehicle.digest() == vehicle_of(base.scenario).digest()
    passed = base.certificate_passed if same_car else None
    rate = controller_rate_hz(run.scenario, run.controller)
    cond = run_conditions(run.scenario, rate)
    env = run_envelope(run.controller, run.plant, cond, passed)
    if env is None:
        return None, None
    faulted = faulted_car_envelopes(run.scenario, run.controller, run.plant, cond)  # the degraded cars too
    inside = env.covers_run and all(c["inside"] for c in faulted)
    return env, bool(inside and base.certificate_passed is not False)


def plant_metrics(runs: list[PreparedRun], plant: str) -> list[dict | TestbedError]:
    """Each run simulated on ``plant`` and reduced to its metrics (:func:`testbed.metrics.series_metrics`),
    or the TestbedError it raised; in the order of ``runs``. The runs are stepped in lockstep
    (:func:`testbed.sim.simulate_batch`: the same results as one run at a time, bit for bit on the
    physics model and to 1e-14 on the linear twin), on one thread: the workers are the parallelism."""
    batch = [sim_run(r.scenario, r.vehicle, r.plant, r.controller, r.profile) for r in runs]
    # Both ways a batch computes metrics give a run the same numbers in any batch (the table does
    # not depend on the chunk size or the workers). On the physics model the series are kept and
    # reduced by series_metrics itself, so a worst run's replay by `testbed run` is exact; the
    # twin's running sums (in time order, not pairwise) agree with it to 1e-15, as its replays
    # must to LINEAR_REPLAY_RTOL, and cost a third of keeping twelve columns per run.
    results = simulate_batch(batch, plant=plant, threads=1, keep_series=plant == "physics")
    return [r.metrics if r.ok else r.error for r in results]


def table_row(base: BaseRun, run: PreparedRun, plant: str, outcome: dict | TestbedError) -> dict[str, Any]:
    """One row of the campaign table (columns: testbed.campaign.store.columns)."""
    row: dict[str, Any] = {
        "draw": run.draw,
        "scenario": base.label,
        "controller": run.controller.name,
        "plant": plant,
        **run.values,
        "certified": run.certified,
        "envelope_inside": None if run.envelope is None else run.envelope.inside,
        **{k: None if run.envelope is None else getattr(run.envelope, k) for k in ENVELOPE_COLUMNS},
        "run_digest": run.run_digest,
    }
    if isinstance(outcome, TestbedError):
        status = "diverged" if isinstance(outcome, SimulationDiverged) else "failed"
        return row | {"status": status, "error": str(outcome), "limits_ok": False}
    m = outcome
    row |= {f"{s}_rms": m["rms"].get(s) for s in SIGNALS}
    row |= {f"{s}_peak": m["peak"].get(s) for s in SIGNALS}
    row |= {f"{k}_ratio": m["limits"].get(k) for k in LIMITS}
    row |= {f"{k}_ok": None if m["limits"].get(k) is None else bool(m["limits"][k] <= 1.0) for k in LIMITS}
    row |= {
        "body_acc_wk_rms": m["body_acc_wk_rms"],
        "lift_off_fraction": m["lift_off_fraction"],
        "limits_ok": m["limits_ok"],
        "status": "ok",
        "error": None,
    }
    return row
