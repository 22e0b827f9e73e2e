"""A real dask cluster: `dask scheduler` and two `dask worker` processes on localhost, a sweep
run against it with --scheduler, one worker killed mid-sweep; every case is recorded exactly
once and converged (dask reschedules the lost worker's tasks)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

DASK = shutil.which("dask") or str(Path(sys.executable).with_name("dask"))

SWEEP = """
base = "fig1b"
run = ["relax"]
[set]
"rod.edges" = 100
[vary]
"rod.length" = { range = [20.0, 90.0, 8] }
[output]
results = "cluster.jsonl"
"""


def _wait(pred, timeout: float, what: str, procs=()) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return
        for p in procs:
            if p.poll() is not None:
                raise AssertionError(f"{what}: a process ended early: {p.args}")
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.mark.slow
@pytest.mark.skipif(not Path(DASK).exists(), reason="the dask command is not installed")
def test_sweep_on_a_real_cluster_survives_a_killed_worker(tmp_path):
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    sched_file = tmp_path / "scheduler.json"
    procs: list[subprocess.Popen] = []
    log = (tmp_path / "cluster.log").open("w")
    try:
        procs.append(subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(sched_file)], env=env, stdout=log, stderr=log))
        _wait(sched_file.exists, 60, "the scheduler file", procs)
        _wait(lambda: "address" in sched_file.read_text() and sched_file.read_text().endswith("}"),
              30, "the scheduler address", procs)
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):
            procs.append(subprocess.Popen(
                [DASK, "worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                 "--host", "127.0.0.1", "--no-dashboard", "--nworkers", "1"],
                env=env, stdout=log, stderr=log))
        (tmp_path / "sweep.toml").write_text(SWEEP, encoding="utf-8")
        results = tmp_path / "cluster.jsonl"
        sweep = subprocess.Popen(
            [sys.executable, "-m", "derod.cli.main", "sweep", "sweep.toml", "--scheduler",
             address, "--quiet"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
        procs.append(sweep)
        # kill one worker once the first case is recorded
        _wait(lambda: results.exists() and results.read_bytes().count(b"\n") >= 1, 300,
              "the first record", [sweep])
        midway = sweep.poll() is None and results.read_bytes().count(b"\n") < 8
        procs[1].send_signal(signal.SIGKILL)
        assert midway, "the sweep finished before a worker could be killed"
        out, err = sweep.communicate(timeout=600)
        assert sweep.returncode == 0, err
        recs = [json.loads(line) for line in results.read_text().splitlines()]
        assert len(recs) == 8
        assert len({r["case_id"] for r in recs}) == 8  # each case exactly once
        assert all(r["status"] == "converged" for r in recs)
        assert sorted(r["params"]["rod.length"] for r in recs) == pytest.approx(
            [20.0 + 10.0 * i for i in range(8)])
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log.close()
