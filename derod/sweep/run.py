"""Running a sweep: the pending cases on dask.distributed (a LocalCluster or --scheduler)."""

from __future__ import annotations

import contextlib
import logging
import os
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from derod.errors import DerodError
from derod.scene.resources import check_memory
from derod.solvers.result import CONVERGED, ERROR
from derod.sweep.case import _error_record, run_case, warmup
from derod.sweep.spec import BLAS_ENV, SweepSpec
from derod.sweep.store import ResultsWriter, latest_records

log = logging.getLogger(__name__)

#: the wall time (s) a new LocalCluster costs beyond the cases' own time (start, spawn, warm-up):
#: 73 s measured by benchmarks/bench_sweep_small.py on the shared 2-core machine under load
#: (4 and 8 cases of 6 s: 2.98× and 2.29× slower than serial), 7 s implied by
#: benchmarks/bench_sweep.py on it when quiet (112 cases: 40.7 s on 2 workers, 67.5 s serial);
#: 30 s chooses right in all three (docs/outputs.md). A default sweep (no workers given) runs
#: its first case here and stays serial while the rest would not save more than this.
CLUSTER_OVERHEAD_S = 30.0

# --------------------------------------------------------------------------------------------
# running a sweep


@dataclass
class SweepSummary:
    results: Path
    total: int
    skipped: int
    counts: dict[str, int] = field(default_factory=dict)
    records: list[dict] = field(default_factory=list)  # this sweep's cases, in case order
    repaired: bool = False
    run_id: str = ""
    workers: int = 0
    why_serial: str = ""  # a default sweep run serially: why

    @property
    def ok(self) -> bool:
        return all(r.get("status") == CONVERGED for r in self.records)


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def run_sweep(spec: SweepSpec, workers: int | None = None, scheduler: str | None = None,
              progress: bool = True, retry_errors: bool = False,
              on_record: Callable[[dict], None] | None = None) -> SweepSummary:
    """Run every case of ``spec`` that has no record yet in ``spec.results``.

    ``workers=0`` runs serially in this process; ``workers=N`` on a new ``LocalCluster`` with
    N single-threaded worker processes, ``scheduler`` on that existing cluster. By default
    (``workers=None``) the first case runs in this process and the rest run serially too when
    a cluster (one worker per core) would not save more than :data:`CLUSTER_OVERHEAD_S` at that
    case's wall time (:func:`cluster_pays`), else on the cluster. ``retry_errors`` also
    re-runs cases whose last record has status ``error``. Records are appended as each case
    finishes.
    """
    if workers is not None and workers < 0:
        raise DerodError(f"--workers must be >= 0, got {workers}")
    if scheduler is not None and workers is not None:
        raise DerodError("give either --workers or --scheduler, not both")
    if spec.cases:  # every case's scene fits; now the ones that run at once
        copies = 1 if workers == 0 or scheduler is not None else (workers or default_workers())
        biggest = max(int(c.scene_raw["rod"]["edges"]) for c in spec.cases)
        check_memory(biggest, copies=min(copies, len(spec.cases)),
                     what="the largest case's rod.edges")
    run_id = uuid.uuid4().hex[:12]
    existed = Path(spec.results).exists()
    writer = ResultsWriter(spec.results)
    try:
        done = latest_records(writer.records)
        todo = []
        for case in spec.cases:
            prev = done.get(case.case_id)
            if prev is None or (retry_errors and prev.get("status") == ERROR):
                todo.append(case)
        summary = SweepSummary(results=spec.results, total=len(spec.cases),
                               skipped=len(spec.cases) - len(todo), repaired=writer.repaired,
                               run_id=run_id)
        tasks = [spec.task(c, run_id) for c in todo]

        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc=f"sweep {spec.title}"[:40], unit="case",
                   disable=True if not progress else None, dynamic_ncols=True)

        def record(rec: dict) -> None:
            writer.append(rec)
            done[rec["case_id"]] = rec
            bar.update(1)
            if rec.get("status") != CONVERGED:
                bad = sum(1 for c in todo if done.get(c.case_id, {}).get("status")
                          not in (None, CONVERGED))
                bar.set_postfix_str(f"{bad} not converged", refresh=False)
            if on_record is not None:
                on_record(rec)

        try:
            if not tasks:
                pass
            elif workers == 0:
                summary.workers = 0
                for t in tasks:
                    record(run_case(t))
            elif workers is None and scheduler is None:
                summary.workers, summary.why_serial = _run_auto(tasks, record, run_id)
            else:
                summary.workers = _run_distributed(tasks, workers, scheduler, record, run_id)
        finally:
            bar.close()
        summary.records = [done[c.case_id] for c in spec.cases if c.case_id in done]
        for r in summary.records:
            summary.counts[r.get("status", "?")] = summary.counts.get(r.get("status", "?"), 0) + 1
        return summary
    finally:
        writer.close()
        path = Path(spec.results)
        if not existed and path.exists() and path.stat().st_size == 0:
            path.unlink()  # nothing ran (e.g. no scheduler): leave no empty results file


def cluster_pays(remaining: int, case_s: float, workers: int) -> bool:
    """Whether ``remaining`` cases of ``case_s`` seconds each finish sooner on a new cluster of
    ``workers`` processes: the time saved, remaining·case_s·(1 − 1/workers), must exceed the
    cluster's start-up :data:`CLUSTER_OVERHEAD_S`."""
    if remaining < 2 or workers < 2:
        return False
    w = min(workers, remaining)
    return remaining * case_s * (1.0 - 1.0 / w) > CLUSTER_OVERHEAD_S


def _run_auto(tasks: list[dict], record: Callable[[dict], None], run_id: str
              ) -> tuple[int, str]:
    """The default: the first case here (timed, after loading the kernels), then the rest
    serially or on a LocalCluster (:func:`cluster_pays`); (workers used, why serial)."""
    warmup()
    t0 = time.perf_counter()
    record(run_case(tasks[0]))
    case_s = time.perf_counter() - t0
    rest = tasks[1:]
    n = default_workers()
    if not cluster_pays(len(rest), case_s, n):
        why = (f"{len(tasks)} case{'s' if len(tasks) != 1 else ''} of about {case_s:.2g} s: a "
               f"local cluster (start-up about {CLUSTER_OVERHEAD_S:g} s) would not be faster")
        if n < 2:
            why = "one core: a local cluster would not be faster"
        log.info("sweep: serially (%s)", why)
        for t in rest:
            record(run_case(t))
        return 0, why
    log.info("sweep: first case took %.3g s; the other %d on a local cluster of %d workers",
             case_s, len(rest), n)
    return _run_distributed(rest, None, None, record, run_id), ""


def _run_distributed(tasks: list[dict], workers: int | None, scheduler: str | None,
                     record: Callable[[dict], None], run_id: str) -> int:
    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise DerodError(f"cannot connect to the dask scheduler at {scheduler}: {exc}"
                             ) from None
    else:
        n = min(workers or default_workers(), len(tasks))
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, env=dict(BLAS_ENV),
                               silence_logs=logging.ERROR)
        client = Client(cluster)
    futures: dict = {}
    try:
        if scheduler is not None:
            try:
                client.wait_for_workers(1, timeout=60)
            except TimeoutError:
                raise DerodError(f"no dask worker connected to {scheduler} within 60 s") from None
        addrs = list(client.nthreads())
        warm = [client.submit(warmup, key=f"derod-warmup-{run_id}-{i}", workers=[a],
                              allow_other_workers=False, pure=False)
                for i, a in enumerate(addrs)]
        client.gather(warm)
        for t in tasks:
            fut = client.submit(run_case, t, key=f"derod-case-{t['case_id'][:16]}-{run_id}",
                                pure=False)
            futures[fut] = t
        for fut in as_completed(list(futures)):
            t = futures.pop(fut)
            try:
                rec = fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. a worker died: record, go on
                rec = _error_record(t, exc)
            fut.release()
            record(rec)
        return len(addrs)
    finally:
        with contextlib.suppress(Exception):
            client.cancel(list(futures))
        client.close()
        if cluster is not None:
            cluster.close()


