"""Running a campaign: validate every draw, synthesise once, hand chunks to an executor, keep every
result as it arrives, stop early if asked, then the table, statistics, plots and worst cases.

    result = run_campaign(load_campaign("cor1_vs_thm1"), out="runs", workers=2)
    result = run_campaign(campaign, out="runs", scheduler="tcp://10.0.0.5:8786")   # a Dask cluster

Order (nothing is written before step 4, so bad input or an unreachable scheduler leave nothing):

1. the folder is checked (a foreign one, or another campaign's, is refused);
2. every draw of every base is validated and preflighted (:func:`testbed.campaign.spec.check_draws`);
3. the executor starts (:func:`testbed.executors.open_executor`) and each base's controller is built
   once in this process (a design synthesised or read from the cache) and its certificate recomputed
   once on the base's car; both go to the workers inside each chunk;
4. the folder is opened (its lock held), the rows kept earlier are loaded, and the draws not yet
   finished go out in chunks of consecutive draws, in draw order, a few per worker at a time
   (:func:`testbed.campaign.evaluate.evaluate_chunk` is the work unit); each chunk's rows are kept in
   a part file at once;
5. with a stopping rule, after every ``every`` consecutive finished draws the intervals are checked,
   and the campaign ends at the first check where all are narrower than ``width`` (a function of the
   draws only, so the same on any executor);
6. the table, ``summary.json``, the plots and ``worst/`` (replayed) are written, the parts compacted.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from pathlib import Path

from controllers.law import controller_from_dict
from testbed.atomic import check_out_dir, write_text
from testbed.build import controller_of, controller_rate_hz, physics_options, plant_of, vehicle_of
from testbed.campaign import plots, stats
from testbed.campaign.evaluate import BaseRun, Chunk, evaluate_chunk, run_digest
from testbed.campaign.replay import write_worst
from testbed.campaign.spec import Campaign, check_draws
from testbed.campaign.store import Store
from testbed.executors import open_executor
from testbed.pool import WorkerLost
from testbed.progress import Progress, fmt
from testbed.run_record import recomputed_certificate
from testbed.sweep import LIMITS

#: work per chunk aimed at by the default chunk size, s; and the largest default chunk, draws
CHUNK_TARGET_S, CHUNK_MAX = 2.0, 256
#: CPU cost per simulated step and run in a lockstep chunk, s, for chunking (measured by
#: benchmarks/bench_batch.py: 0.18 us linear and 6.6 us physics in batches of 256, more in narrower
#: ones; docs/batch.md). Too high a figure makes chunks small, which costs twice: narrow lockstep
#: batches and a scheduler round trip per few draws.
STEP_COST_S = {"linear": 1e-6, "physics": 8e-6}
#: how many times a local pool whose worker died is replaced (as Dask's allowed-failures)
LOST_WORKERS = 3


def prepare_bases(campaign: Campaign, log=None) -> list[BaseRun]:
    """Each base's controller (a design synthesised once, or read from the cache), as its file
    holds it, and the verdict of its certificate recomputed on the base's car at the base's rate."""
    out = []
    for base in campaign.bases:
        sc = base.scenario
        vehicle = vehicle_of(sc)
        plant = plant_of(sc, vehicle)
        ctrl = controller_from_dict(controller_of(sc, vehicle, plant, log).to_dict(), source=base.ref)
        cert = recomputed_certificate(ctrl, plant, controller_rate_hz(sc, ctrl))
        passed = None if cert is None else bool(cert.passed)
        out.append(BaseRun(base.label, sc, ctrl, ctrl.digest(), passed))
    return out


def chunk_size(campaign: Campaign, todo: int, workers: int) -> int:
    """Draws per work unit: ``chunk`` from the file, else about :data:`CHUNK_TARGET_S` of work, at
    most :data:`CHUNK_MAX`, small enough that every worker gets two, and with a stopping rule at most
    a worker's share of the draws between two checks (the table does not depend on it)."""
    if campaign.chunk:
        return campaign.chunk
    per_draw = 0.01 * len(campaign.bases)
    for base in campaign.bases:
        sc = base.scenario
        steps = sc["duration"] / physics_options(sc).dt
        per_draw += sum(STEP_COST_S[p] * steps for p in sc.plants)
    size = min(CHUNK_MAX, round(CHUNK_TARGET_S / per_draw), math.ceil(todo / (2 * workers)))
    if campaign.stop is not None:  # no chunk beyond a check: the stop comes at once
        size = min(size, math.ceil(campaign.stop.every / workers))
    return max(1, size)


class _Stopper:
    """The stopping rule's checks, at draws ``every``, ``2 every``, ... once all before are finished."""

    def __init__(self, campaign: Campaign, store: Store, done: set[int]):
        self.campaign, self.store, self.done = campaign, store, done
        self.prefix = 0
        self.next = campaign.stop.every if campaign.stop else math.inf

    def check(self) -> int | None:
        """The draw count to stop at, if a check is due and met; else None."""
        while self.prefix in self.done:
            self.prefix += 1
        while self.next <= min(self.prefix, self.campaign.samples - 1):
            groups = stats.summarize(self.store.rows(self.next), [b.label for b in self.campaign.bases])
            if stats.stop_met(groups, self.campaign.stop.width):
                return self.next
            self.next += self.campaign.stop.every
        return None


def _label(campaign: Campaign, draw: int, rows: list[dict]) -> str:
    values = " ".join(f"{k}={fmt(v)}" for k, v in campaign.values(draw).items())
    plants = {r["plant"] for r in rows}
    said = []
    for r in rows:
        where = r["controller"] + (f" {r['plant']}" if len(plants) > 1 else "")
        if r["status"] != "ok":
            said.append(f"{where} {r['status'].upper()}")
        else:
            broken = [f"{k} {r[f'{k}_ratio']:.3f}" for k in LIMITS if r[f"{k}_ok"] is False]
            said.append(f"{where} " + (("violates " + ", ".join(broken)) if broken else "ok"))
    return f"draw {draw}: {values} -> " + "; ".join(said)


def _execute(
    campaign: Campaign, bases: list[BaseRun], store: Store, ex, done: set[int], progress, cpu: list, log
) -> int:
    """Run every unfinished draw (or until the stopping rule is met); return the draws used. The
    workers' CPU seconds per chunk are appended to ``cpu``."""
    stopper = _Stopper(campaign, store, done)
    stop = stopper.check()
    if stop is not None:
        return stop
    todo = [i for i in range(campaign.samples) if i not in done]
    size = chunk_size(campaign, len(todo), ex.workers)
    if log:
        where = f"Dask at {ex.scheduler}" if getattr(ex, "scheduler", None) else "the local pool"
        log(f"campaign {campaign.name}: {len(todo)} draws to run on {where} ({ex.workers} workers), {size} per chunk")
    chunks = (
        (Chunk(tuple(bases), tuple((i, campaign.values(i)) for i in todo[s : s + size])),)
        for s in range(0, len(todo), size)
    )
    for _, result in ex.run(evaluate_chunk, chunks, window=2 * ex.workers):
        store.add(result["rows"])
        cpu.append(result["cpu_s"])
        by_draw: dict[int, list[dict]] = {}
        for row in result["rows"]:
            by_draw.setdefault(row["draw"], []).append(row)
        for draw, rows in by_draw.items():
            done.add(draw)
            progress(_label(campaign, draw, rows))
        stop = stopper.check()
        if stop is not None:
            return stop
    return campaign.samples


def run_campaign(
    campaign: Campaign,
    out: str | Path = "runs",
    workers: int | None = None,
    scheduler: str | None = None,
    progress=None,
    log=None,
    plots: bool = True,
) -> dict:
    """Run a campaign into ``<out>/<name>/`` (see the module docstring); returns
    ``{"folder", "summary", "plots", "table", "ran", "reused", "wall_s", "worker_cpu_s"}`` (``table``:
    the pyarrow table written; ``wall_s``: the draws' wall time; ``worker_cpu_s``: the CPU time the
    chunks took in the workers). ``progress(label)`` is told each finished draw (default: a progress bar);
    ``plots=False`` skips the PNG files."""
    folder = check_out_dir(Path(out) / campaign.name)
    store = Store(folder, campaign)
    store.check()
    if log:
        log(f"campaign {campaign.name}: checking {campaign.samples} draws on {len(campaign.bases)} base scenario(s)")
    digests = check_draws(campaign)
    with contextlib.ExitStack() as outer:
        running = outer.enter_context(contextlib.ExitStack())
        ex = running.enter_context(open_executor(scheduler, workers or campaign.workers or 1, LOST_WORKERS, log))
        bases = prepare_bases(campaign, log)
        expected = [[run_digest(d, b.controller_digest) for d in digests[i]] for i, b in enumerate(bases)]
        outer.enter_context(store.open())
        done = store.load(expected)
        reused = len(done)
        if progress is None:
            progress = running.enter_context(Progress(campaign.samples, f"campaign {campaign.name}", done=reused))
        t0, cpu = time.perf_counter(), []
        try:
            used = _execute(campaign, bases, store, ex, done, progress, cpu, log)
        except BaseException as exc:
            _say_interrupted(campaign, store, done, reused, exc, log)
            if isinstance(exc, WorkerLost):
                raise WorkerLost(f"campaign {campaign.name}: {exc}", exc.field) from exc
            raise
        running.close()  # the executor stops (a LocalCluster's workers) before the outputs are written
        wall = time.perf_counter() - t0
        result = _write_outputs(campaign, bases, store, used, log, plots)
    return result | {"ran": len(done) - reused, "reused": reused, "wall_s": wall, "worker_cpu_s": sum(cpu)}


def _say_interrupted(campaign: Campaign, store: Store, done: set[int], reused: int, exc: BaseException, log) -> None:
    if log is None:
        return
    why = "interrupted" if isinstance(exc, KeyboardInterrupt) else "stopped"
    log(
        f"campaign {campaign.name} {why}: {len(done)} of {campaign.samples} draws finished and kept in "
        f"{store.folder / 'parts'} ({len(done) - reused} in this run); no table written; running it again does the rest"
    )


def _write_outputs(campaign: Campaign, bases: list[BaseRun], store: Store, used: int, log, draw_plots: bool) -> dict:
    """The table, summary.json, the plots and worst/ (replayed); the parts compacted."""
    labels = [b.label for b in bases]
    table = store.rows(used)
    store.write_table(table)
    groups = stats.summarize(table, labels)
    worst = write_worst(store.folder, campaign, bases, stats.worst_rows(table, labels, campaign.worst), log)
    written = _plots(campaign, store, table, labels) if draw_plots else []
    summary = {
        "campaign": campaign.name,
        "source": campaign.source,
        "identity": campaign.identity(),
        "sampler": campaign.sampler,
        "seed": campaign.seed,
        "samples": campaign.samples,
        "draws": used,
        "stopped_early": used < campaign.samples,
        "stop": None if campaign.stop is None else {"width": campaign.stop.width, "every": campaign.stop.every},
        "keys": list(campaign.keys),
        "distributions": {d.key: d.describe() for d in campaign.distributions},
        "interval": f"{stats.LEVEL:.0%} {stats.METHOD}",
        "groups": groups,
        "paired": stats.paired(table, labels),
        "worst": worst,
    }
    write_text(store.folder / "summary.json", json.dumps(summary, indent=2, default=str) + "\n")
    store.compact()
    return {"folder": str(store.folder), "summary": summary, "plots": written, "table": table}


def _plots(campaign: Campaign, store: Store, table, labels) -> list[str]:
    written = []
    for key, name, what, scale, unit in (
        ("actuator.thrust_loss", "violation_vs_fault.png", "thrust loss", 100.0, "%"),
        ("actuator.delay", "violation_vs_delay.png", "actuator delay", 1e3, "ms"),
    ):
        if key in campaign.keys:
            written.append(str(plots.violation_plot(store.folder / name, table, labels, key, what, scale, unit)))
    written.append(str(plots.rms_plot(store.folder / "body_acc_rms.png", table, labels)))
    return written
