"""Campaigns and sweeps on a real Dask cluster (LocalCluster, 2 worker processes): the same table as
the local pool, a worker killed mid-run survived, an unreachable scheduler refused at once."""

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

pytest.importorskip("distributed")

from _campaigns import campaign, go  # noqa: E402
from dask.distributed import Client  # noqa: E402

from testbed import executors  # noqa: E402
from testbed.cli import main  # noqa: E402
from testbed.errors import InputError  # noqa: E402
from testbed.sweep import folder_name, load_sweep, run_sweep  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    """``--scheduler local``'s cluster (a LocalCluster of two one-thread worker processes, started by
    testbed.executors.DaskPool), shared by the tests, which connect to its address as they would to
    a `dask scheduler` with two `dask worker` processes."""
    with executors.open_executor("local", 2) as pool:
        assert pool.workers == 2
        yield pool.client.scheduler.address


def _worker_settings() -> tuple:
    import dask

    return (
        os.environ.get("MALLOC_TRIM_THRESHOLD_"),
        os.environ.get("OPENBLAS_NUM_THREADS"),
        dask.config.get("distributed.worker.profile.enabled"),
    )


_PROBE = """
import sys
from testbed import executors

def loaded(names):
    import sys
    return all(name in sys.modules for name in names)

if __name__ == "__main__":
    with executors.open_executor("local", 2) as pool:
        print(sorted(pool.client.run(loaded, executors.PRELOAD).values()))
"""


def test_the_workers_import_the_task_modules_when_the_pool_opens(tmp_path):
    # from a script that imports none of them (Dask's workers re-import the main module, as the
    # `testbed` command's or a benchmark's), before any task: else the first task spends 1.5 s on them
    (tmp_path / "probe.py").write_text(_PROBE)
    env = os.environ | {"PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run(
        [sys.executable, "probe.py"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[True, True]"


def test_workers_that_cannot_import_the_testbed_are_refused_before_any_task(monkeypatch):
    monkeypatch.setattr(executors, "PRELOAD", ("testbed.no_such_module",))
    with pytest.raises(InputError, match=r"cannot import the testbed .*no_such_module.*on every worker") as e:
        with executors.open_executor("local", 1):
            pass
    assert e.value.field == "scheduler"


def test_the_local_clusters_workers_keep_freed_memory_and_do_not_profile(cluster):
    # MALLOC_TRIM_THRESHOLD_=65536 (Dask's default) made a draw 30-40 % dearer (docs/campaigns.md)
    with Client(cluster, timeout=10) as client:
        settings = client.run(_worker_settings)
    assert len(settings) == 2 and all(s == (None, "1", False) for s in settings.values()), settings


def test_a_dask_cluster_gives_the_local_pools_table(tmp_path, cluster):
    c = campaign(tmp_path, samples=10)
    local = go(c, tmp_path / "pool", workers=2)["table"]
    dask = go(c, tmp_path / "dask", scheduler=cluster)
    assert dask["table"].equals(local)
    assert (tmp_path / "dask" / "c" / "table.parquet").read_bytes() == (
        tmp_path / "pool" / "c" / "table.parquet"
    ).read_bytes()


def test_a_worker_killed_mid_campaign_loses_nothing_and_its_draws_are_redone(tmp_path, cluster):
    c = campaign(tmp_path, samples=16, duration=1.0, chunk=1)
    reference = go(c, tmp_path / "pool", workers=1)["table"]
    parts = tmp_path / "dask" / "c" / "parts"
    killed = []

    def kill_one_worker_once_results_arrive():
        with Client(cluster, timeout=10) as client:
            pids = client.run(os.getpid)  # worker address -> pid
            deadline = time.time() + 60
            while not list(parts.glob("part-*.parquet")) and time.time() < deadline:
                time.sleep(0.01)
            pid = sorted(pids.values())[0]
            os.kill(pid, signal.SIGKILL)
            killed.append((pid, len(list(parts.glob("part-*.parquet")))))

    killer = threading.Thread(target=kill_one_worker_once_results_arrive)
    killer.start()
    result = go(c, tmp_path / "dask", scheduler=cluster)
    killer.join(timeout=60)
    assert killed and killed[0][1] < 16, "the worker was killed too late to test anything"
    assert result["table"].equals(reference)
    assert result["ran"] == 16


def test_a_sweep_on_dask_writes_the_same_run_folders_here(tmp_path, cluster):
    (tmp_path / "base.toml").write_text(
        'duration = 0.4\nplant = "linear"\n[road]\ntype = "iso"\n[outputs]\nplots = false\n'
    )
    (tmp_path / "s.toml").write_text('scenario = "base.toml"\nname = "s"\n[vary]\n"road.seed" = [0, 1, 2]\n')
    sweep = load_sweep(tmp_path / "s.toml")
    local = run_sweep(sweep, tmp_path / "pool", workers=2, progress=lambda label: None)
    dask = run_sweep(sweep, tmp_path / "dask", progress=lambda label: None, scheduler=cluster)
    assert dask["rows"] == local["rows"] and dask["ran"] == 3
    for row in local["rows"]:
        name = folder_name(sweep, row["index"])
        for file in ("metrics.json", "series_linear.csv", "controller.json"):
            assert (tmp_path / "dask" / "s" / name / file).is_file(), (name, file)
        mine = (tmp_path / "dask" / "s" / name / "series_linear.csv").read_bytes()
        assert mine == (tmp_path / "pool" / "s" / name / "series_linear.csv").read_bytes()
    again = run_sweep(sweep, tmp_path / "dask", progress=lambda label: None, scheduler=cluster)
    assert (again["ran"], again["skipped"]) == (0, 3)


def test_an_unreachable_scheduler_is_a_clear_error_within_seconds_and_nothing_is_written(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1.0)
    c = campaign(tmp_path, samples=2)
    t0 = time.perf_counter()
    with pytest.raises(InputError) as info:
        go(c, tmp_path / "out", scheduler="tcp://127.0.0.1:9")
    assert time.perf_counter() - t0 < 10
    assert info.value.field == "scheduler" and "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in str(info.value)
    assert not (tmp_path / "out").exists()
    (tmp_path / "s.toml").write_text('scenario = "base.toml"\n[vary]\n"road.seed" = [0]\n')
    assert (
        main(["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"), "--scheduler", "tcp://127.0.0.1:9"])
        == 2
    )
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err and not (tmp_path / "out").exists()
    assert main(["sweep", str(tmp_path / "s.toml"), "--scheduler", "somewhere"]) == 2
    assert "accepted: 'local'" in capsys.readouterr().err
