"""Batch runs: many scenarios in parallel processes, resumable, with a progress bar and a summary table.

:func:`run_batch` takes scenario files, directories (their ``*.yaml``/``*.yml``) and glob patterns,
expands sweeps, validates every run in the parent process (a broken file becomes one failed row,
the others go on), skips runs whose result is complete with the same ``inputs_sha256`` (unless
``force``), runs the rest on an executor and writes ``batch_summary.csv`` (one row per run) next to
the results.

Executors (same worker function, same results):

* ``local`` (default): ``concurrent.futures.ProcessPoolExecutor`` with ``jobs`` spawned processes;
  stage progress comes back through a ``multiprocessing`` queue. Needs no service. Workers die
  with the parent (``prctl(PR_SET_PDEATHSIG)``, even on ``kill -9``) and never take a new run once
  told to stop; an interrupt terminates them, reaps them and writes the summary of what finished.
* ``dask``: ``dask.distributed`` (optional extra ``softgrasp[distributed]``). Without a scheduler
  address, a ``LocalCluster`` of ``jobs`` single-threaded worker processes; with one
  (``tcp://host:8786``), that cluster's workers, which need softgrasp installed and the results and
  FMU cache directories on a shared filesystem (the worker writes ``<out>/<name>/`` itself). Stage
  progress comes back as worker events (``log_event`` / ``subscribe_topic``).

Why Dask rather than Ray: it is pure Python wheels (no large binary runtime), a ``LocalCluster``
starts in seconds for tests, and ``dask-jobqueue`` / ``dask-kubernetes`` reach HPC and cloud clusters
with the same client code; each scenario is one coarse task, so Ray's actor model buys nothing.
"""

from __future__ import annotations

import csv
import glob
import json
import queue as queue_mod
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError, SoftGraspError
from .inputs import inputs_hash
from .scenario import MAX_SWEEP_RUNS, STAGES, ScenarioError, _read_yaml, validate
from .sweeps import expand

__all__ = ["PlannedRun", "BatchResult", "collect", "is_complete", "run_batch", "map_tasks", "LocalPool", "SUMMARY_COLUMNS",
           "write_summary_csv"]

SUMMARY_COLUMNS = ["scenario", "status", "stable", "f1_N", "f2_N", "f3_N", "Q1", "Q2_mm", "epsilon",
                   "method", "increments", "equilibrium_pseudo_time_s", "executed", "settle_err_max_pct", "object_slip_mm", "robustness_passed",
                   "total_s", "mesh_s", "synthesis_s", "pregrasp_s", "arm_s", "fmu_s", "closing_s", "execution_s",
                   "robustness_s", "skipped", "failed_stage", "reason", "source", "result"]
PROGRESS_TOPIC = "softgrasp-progress"


@dataclass
class PlannedRun:
    name: str
    source: str
    doc: dict | None
    base_dir: str | None
    inputs_sha256: str | None = None
    error: str | None = None


@dataclass
class BatchResult:
    rows: list[dict]
    summary_csv: Path | None
    elapsed_s: float
    interrupted: bool = False

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.rows if r["status"] in ("error", "no_equilibrium")]

    @property
    def exit_code(self) -> int:
        if self.interrupted:
            return 130
        return 1 if self.failed else 0


# ------------------------------------------------------------------------------------------ collect

def _files(targets: list[str]) -> list[Path]:
    out: list[Path] = []
    for t in targets:
        p = Path(t)
        if p.is_dir():
            found = sorted([*p.glob("*.yaml"), *p.glob("*.yml")])
        elif any(c in t for c in "*?["):
            found = sorted(Path(x) for x in glob.glob(t, recursive=True) if Path(x).is_file())
        elif not p.exists():
            raise InputError("scenario file not found", source=t)
        else:
            found = [p]
        if not found:
            raise InputError("no scenario files match", field=t)
        out += [f for f in found if f not in out]
    return out


def collect(targets: list[str], *, stop_after: str | None = None, max_runs: int = MAX_SWEEP_RUNS) -> list[PlannedRun]:
    """Every run of every scenario file (sweeps expanded, validated); broken files give runs with ``error``.
    A sweep of more than ``max_runs`` runs is refused before it is expanded."""
    runs: list[PlannedRun] = []
    seen: dict[str, str] = {}
    for path in _files(targets):
        src = str(path)
        try:
            raw = _read_yaml(path)
            expanded = expand(raw, source=src, max_runs=max_runs)
        except ScenarioError as exc:
            runs.append(PlannedRun(path.stem, src, None, None, error=str(exc)))
            continue
        for doc, values in expanded:
            name = str(doc.get("name", path.stem)) if isinstance(doc, dict) else path.stem
            if stop_after is not None and isinstance(doc, dict):
                doc = {**doc, "stop_after": stop_after}
            try:
                scn = validate(doc, source=src)
            except ScenarioError as exc:
                msg = str(exc) + (f" (sweep value {values})" if values else "")
                runs.append(PlannedRun(name, src, None, None, error=msg))
                continue
            if scn.name in seen:
                runs.append(PlannedRun(scn.name, src, None, None, error=f"{src}: name: {scn.name!r} is already used "
                                       f"by {seen[scn.name]}; results would overwrite each other"))
                continue
            seen[scn.name] = src
            runs.append(PlannedRun(scn.name, src, doc, str(path.parent.resolve()), inputs_hash(scn)))
    return runs


def is_complete(result_dir: Path, inputs_sha256: str) -> dict | None:
    """The summary of a complete result with these inputs, else None."""
    try:
        s = json.loads((Path(result_dir) / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if not s.get("complete") or s.get("inputs_sha256") != inputs_sha256:
        return None
    if s.get("status") == "execution_error":  # the execution crashed: run it again
        return None
    if not all((Path(result_dir) / f).exists() for f in s.get("files", [])):
        return None
    return s


# -------------------------------------------------------------------------------------------- rows

def _row(name: str, summary: dict | None, *, source: str, result: str = "", status: str | None = None,
         reason: str = "", failed_stage: str = "", skipped: bool = False) -> dict:
    row = {c: "" for c in SUMMARY_COLUMNS}
    row.update(scenario=name, source=source, result=result, skipped=skipped, failed_stage=failed_stage, reason=reason)
    if summary is None:
        row["status"] = status or "error"
        return row
    row["status"] = status or summary.get("status", "")
    syn = summary.get("synthesis", {})
    row.update(Q1=syn.get("Q1", ""), Q2_mm=syn.get("Q2_mm", ""), epsilon=syn.get("epsilon", ""))
    clo = summary.get("closing")
    if clo:
        row.update(stable=clo["stable"], method=clo.get("method", "dynamic"), increments=clo.get("increments", ""),
                   equilibrium_pseudo_time_s="" if clo.get("equilibrium_pseudo_time_s") is None
                   else clo["equilibrium_pseudo_time_s"])
        row.update({f"f{f + 1}_N": clo["thresholds_N"][f] for f in range(3)})
        row["reason"] = reason or clo["reason"]
    exe = summary.get("execution")
    if exe:
        row["executed"] = exe.get("success", False)
        err = exe.get("settle_error_rel")
        row["settle_err_max_pct"] = 100 * max(abs(v) for v in err) if err else ""
        row["object_slip_mm"] = "" if exe.get("object_slip_max_mm") is None else exe["object_slip_max_mm"]
        rob = exe.get("robustness")
        row["robustness_passed"] = f"{rob['passed']}/{rob['cases']}" if rob else ""
        if exe.get("status") == "error":
            row["reason"] = reason or exe["reason"]
    t = summary.get("timings_s", {})
    row.update(total_s=t.get("total", ""), **{f"{k}_s": t.get(k, "") for k in ("mesh", "synthesis", "pregrasp", "arm", "fmu",
                                                                                "closing", "execution", "robustness")})
    return row


# ------------------------------------------------------------------------------------------ worker

def _reporter(channel):
    if channel is None:
        return lambda name, stage: None
    kind, target = channel
    if kind == "queue":
        return lambda name, stage: target.put((name, stage))

    def dask_report(name, stage):
        try:
            from distributed import get_worker

            get_worker().log_event(target, {"name": name, "stage": stage})
        except Exception:  # progress is best effort
            pass

    return dask_report


#: State of a local worker *process* (set once by :func:`_worker_init` in each spawned worker): its
#: progress queue and whether it is being terminated. Never used in the parent.
_WORKER: dict = {}


def _worker_init(progress_queue, parent_pid: int) -> None:
    """Start of a local worker process: die with the parent, leave Ctrl-C to the parent, and turn
    SIGTERM into an unwinding exit (temporary folders are removed on the way out)."""
    import signal

    from ..processes import set_parent_death_signal

    set_parent_death_signal(signal.SIGTERM, parent_pid=parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _worker_terminate)
    _WORKER["queue"] = progress_queue


def _worker_terminate(signum, frame):
    _WORKER["terminating"] = True
    raise SystemExit(128 + signum)


def _in_worker(fn, *args):
    """``fn(*args)`` in a local worker; once terminating, the process exits instead of taking the next task."""
    import os

    try:
        return fn(*args)
    except BaseException:
        if _WORKER.get("terminating"):
            os._exit(143)
        raise



def run_one(doc: dict, source: str, base_dir: str, out_root: str, channel=None) -> dict:
    """Run one validated scenario mapping; returns its summary row (never raises for a scenario failure)."""
    from .pipeline import run_scenario

    report = _reporter(channel)
    name = str(doc.get("name"))
    last = {"stage": "load"}

    def progress(stage):
        last["stage"] = stage
        report(name, stage)

    try:
        scn = validate(doc, source=source, base_dir=base_dir)
        rep = run_scenario(scn, out_root, progress=progress)
        reason = ""
        if rep.status == "no_equilibrium":
            reason = rep.summary["closing"]["reason"]
        row = _row(name, rep.summary, source=source, result=str(rep.out_dir), reason=reason)
    except SoftGraspError as exc:
        row = _row(name, None, source=source, reason=str(exc), failed_stage=last["stage"])
    except Exception as exc:  # a bug: recorded, the batch goes on
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        row = _row(name, None, source=source, reason=f"internal error: {tb}", failed_stage=last["stage"])
    report(name, "done")
    return row


# ------------------------------------------------------------------------------------------ driver

class _Display:
    """A rich progress bar (scenarios done / total, and the stage of each running one) on a terminal;
    one line per event otherwise."""

    def __init__(self, total: int, enabled: bool, stream=None):
        self.total, self.done, self.running = total, 0, {}
        self.stream = stream or sys.stderr
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.quiet = not enabled
        self.progress = None
        if self.tty:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.progress = Progress(TextColumn("[bold]batch"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                                     TextColumn("{task.description}"), console=Console(file=self.stream), transient=False)
            self.task = self.progress.add_task("", total=total)
            self.progress.start()

    def _line(self) -> str:
        return "  ".join(f"{n}: {s}" for n, s in sorted(self.running.items()))

    def event(self, name: str, stage: str, status: str | None = None) -> None:
        if stage == "done":
            self.running.pop(name, None)
            return
        self.running[name] = stage
        if self.progress:
            self.progress.update(self.task, description=self._line())
        elif not self.quiet:
            print(f"[{self.done}/{self.total}] {name}: {stage}", file=self.stream, flush=True)

    def finished(self, row: dict) -> None:
        self.done += 1
        self.running.pop(row["scenario"], None)
        if self.progress:
            self.progress.update(self.task, advance=1, description=self._line())
        elif not self.quiet:
            what = row["status"] + (" (skipped: result up to date)" if row["skipped"] else "")
            print(f"[{self.done}/{self.total}] {row['scenario']}: {what}", file=self.stream, flush=True)

    def close(self) -> None:
        if self.progress:
            self.progress.stop()


def run_batch(targets: list[str], *, out_root: str | Path = "results", jobs: int = 1, force: bool = False,
              executor: str = "local", scheduler: str | None = None, stop_after: str | None = None,
              summary_csv: str | Path | None = None, progress: bool = True, stream=None,
              max_runs: int = MAX_SWEEP_RUNS) -> BatchResult:
    """Run every scenario run of ``targets``; see the module docstring.

    An interrupt (KeyboardInterrupt: Ctrl-C, or SIGTERM through the command line) stops the workers
    at once, writes the summary of what finished (the other runs are listed as ``interrupted``) and
    returns with ``interrupted`` set (exit code 130); a rerun resumes."""
    from ..files import check_output_file, check_output_root, clean_stale, clean_stale_scratch

    if jobs < 1:
        raise InputError(f"must be at least 1, got {jobs}", field="jobs")
    if executor not in ("local", "dask"):
        raise InputError(f"must be local or dask, got {executor!r}", field="executor")
    if stop_after is not None and stop_after not in STAGES:
        raise InputError(f"must be one of {', '.join(STAGES)}, got {stop_after!r}", field="stop_after")
    if max_runs < 1:
        raise InputError(f"must be at least 1, got {max_runs}", field="max_runs")
    if scheduler and executor != "dask":
        raise InputError("a scheduler address needs --executor dask", field="scheduler")
    t0 = time.perf_counter()
    out_root = check_output_root(out_root, field="out_root")
    csv_path = (check_output_file(summary_csv, field="summary_csv") if summary_csv is not None
                else check_output_file(out_root / "batch_summary.csv", field="out_root"))
    planned = collect(targets, stop_after=stop_after, max_runs=max_runs)
    rows: dict[int, dict] = {}
    todo: list[tuple[int, PlannedRun]] = []
    display = _Display(len(planned), progress, stream)
    interrupted = False
    runner = None
    try:
        for i, run in enumerate(planned):
            if run.error is not None:
                rows[i] = _row(run.name, None, source=run.source, reason=run.error, failed_stage="load")
                display.finished(rows[i])
                continue
            prev = None if force else is_complete(out_root / run.name, run.inputs_sha256)
            if prev is not None:
                rows[i] = _row(run.name, prev, source=run.source, result=str(out_root / run.name), skipped=True)
                display.finished(rows[i])
                continue
            todo.append((i, run))
        if todo:
            runner = (_run_dask if executor == "dask" else _run_local)(todo, out_root, jobs, scheduler, display)
            for i, row in runner:
                rows[i] = row
                display.finished(row)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if runner is not None:
            runner.close()  # stops and reaps the workers if they are still running
        display.close()
    if interrupted:
        for i, run in todo:
            if i not in rows:
                rows[i] = _row(run.name, None, source=run.source, status="interrupted",
                               reason="interrupted before it finished; a rerun runs it")
        clean_stale(out_root)
        clean_stale_scratch()
    ordered = [rows[i] for i in sorted(rows)]
    write_summary_csv(ordered, csv_path)
    return BatchResult(ordered, csv_path, time.perf_counter() - t0, interrupted)


class LocalPool:
    """``jobs`` spawned worker processes kept for several maps (the ranking plans its candidates and
    closes them on the same workers, so they start and import once). Leaving the block normally
    shuts them down; leaving it on an exception or an interrupt terminates them (SIGTERM, then
    SIGKILL after a grace period) and reaps them. Workers start at once (:meth:`start`), so their
    start-up overlaps what the parent does next."""

    def __init__(self, jobs: int):
        import multiprocessing as mp
        import os
        from concurrent.futures import ProcessPoolExecutor

        self.jobs = max(1, int(jobs))
        self._ctx = mp.get_context("spawn")  # no forked copies of pinocchio/fmpy/gmsh state
        self.queue = self._ctx.Queue()
        self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=self._ctx, initializer=_worker_init,
                                         initargs=(self.queue, os.getpid()))

    def start(self, warm=None) -> None:
        """Spawn every worker now; ``warm()`` (a module-level function: imports) runs once in each."""
        for _ in range(self.jobs):
            self._pool.submit(_in_worker, warm or _no_op)

    def imap(self, fn, tasks: list[tuple], tick=None):
        """``fn(*task)`` for every task; yields (task index, result, exception or None) as tasks finish,
        and calls ``tick(progress queue)`` every 0.2 s."""
        from concurrent.futures import FIRST_COMPLETED, wait

        futures = {self._pool.submit(_in_worker, fn, *task): i for i, task in enumerate(tasks)}
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                if tick is not None:
                    tick(self.queue)
                for fut in sorted(done, key=futures.get):
                    try:
                        result, error = fut.result(), None
                    except Exception as exc:  # the worker process died, or fn raised
                        result, error = None, exc
                    yield futures[fut], result, error
            if tick is not None:
                tick(self.queue)
        finally:
            for fut in pending:
                fut.cancel()

    def map(self, fn, tasks: list[tuple]) -> list:
        """``fn(*task)`` for every task, the results in task order; an exception of a task is raised here."""
        return _in_order(self.imap(fn, tasks), len(tasks))

    def close(self, *, stop: bool = False) -> None:
        if stop:
            _stop_workers(self._ctx)
        self._pool.shutdown(wait=not stop, cancel_futures=True)
        self.queue.close()
        self.queue.cancel_join_thread()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(stop=exc_type is not None)
        return False


def _no_op() -> None:
    return None


def _local_map(fn, tasks: list[tuple], jobs: int, tick=None):
    """``fn(*task)`` for every task on ``jobs`` spawned worker processes (a :class:`LocalPool` of its
    own); yields (task index, result, exception or None) as tasks finish, and calls ``tick(progress
    queue)`` every 0.2 s. Closing the generator early (an interrupt) terminates the workers (SIGTERM,
    then SIGKILL after a grace period) and reaps them."""
    pool = LocalPool(min(jobs, len(tasks)))
    finished = False
    try:
        yield from pool.imap(fn, tasks, tick)
        finished = True
    finally:
        pool.close(stop=not finished)


def _dask_map(fn, tasks: list[tuple], jobs: int, scheduler: str | None = None, *, keys=None, on_event=None):
    """``fn(*task)`` for every task on dask.distributed (a LocalCluster of ``jobs`` single-threaded worker
    processes, or the cluster at ``scheduler``); yields (task index, result, exception or None) as tasks
    finish. ``on_event``: a callback for the worker events of :data:`PROGRESS_TOPIC`."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise InputError("the dask executor needs dask.distributed: pip install 'softgrasp[distributed]'",
                         field="executor") from None
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=max(1, min(jobs, len(tasks))), threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        if on_event is not None:
            client.subscribe_topic(PROGRESS_TOPIC, on_event)
        futures = {client.submit(fn, *task, pure=False, **({"key": keys[i]} if keys else {})): i
                   for i, task in enumerate(tasks)}
        for fut in as_completed(list(futures)):
            try:
                result, error = fut.result(), None
            except Exception as exc:
                result, error = None, exc
            yield futures[fut], result, error
    finally:
        if on_event is not None:
            try:
                client.unsubscribe_topic(PROGRESS_TOPIC)
            except Exception:
                pass
        client.close()
        if cluster is not None:
            cluster.close()


def map_tasks(fn, tasks: list[tuple], *, jobs: int = 2, executor: str = "local", scheduler: str | None = None,
              pool: LocalPool | None = None):
    """``fn(*task)`` for every task on the batch executors (``local``: spawned processes; ``dask``:
    dask.distributed), ``jobs`` at a time; returns the results in task order. ``fn`` must be importable
    by the workers (a module-level function); an exception of a task is raised here. ``pool``: the
    local workers of an open :class:`LocalPool` (``executor`` local only). Used by the ranking of grasp
    candidates (:mod:`orchestrator.run.ranking`)."""
    if pool is not None:
        return pool.map(fn, tasks)
    if jobs < 1:
        raise InputError(f"must be at least 1, got {jobs}", field="jobs")
    if executor not in ("local", "dask"):
        raise InputError(f"must be local or dask, got {executor!r}", field="executor")
    if not tasks:
        return []
    return _in_order(_local_map(fn, tasks, jobs) if executor == "local" else _dask_map(fn, tasks, jobs, scheduler),
                     len(tasks))


def _in_order(gen, n: int) -> list:
    """The results of a stream of (task index, result, exception or None) in task order; the first
    exception is raised (the stream is closed: its workers stop)."""
    out: dict[int, object] = {}
    try:
        for i, result, error in gen:
            if error is not None:
                raise error
            out[i] = result
    finally:
        gen.close()
    return [out[i] for i in range(n)]


def _run_local(todo, out_root: Path, jobs: int, scheduler, display):
    """Run ``todo`` on spawned worker processes; yields (index, row) as runs finish (see :func:`_local_map`)."""
    if scheduler:
        raise InputError("a scheduler address needs --executor dask", field="scheduler")
    tasks = [(run.doc, run.source, run.base_dir, str(out_root)) for _i, run in todo]
    gen = _local_map(_run_in_worker_task, tasks, jobs, tick=lambda q: _drain(q, display))
    try:
        for k, row, error in gen:
            i, run = todo[k]
            if error is not None:  # the worker process died
                row = _row(run.name, None, source=run.source, reason=f"worker failed: {error!r}", failed_stage="worker")
            yield i, row
    finally:
        gen.close()


def _run_in_worker_task(doc: dict, source: str, base_dir: str, out_root: str) -> dict:
    """run_one in a local worker (called through :func:`_in_worker`), its progress through the worker's queue."""
    return run_one(doc, source, base_dir, out_root, ("queue", _WORKER["queue"]))


def _stop_workers(ctx, grace: float = 5.0) -> None:
    """Terminate every live child process (the pool's workers): SIGTERM, a grace period for them to
    unwind (their temporary folders are removed), then SIGKILL; all are reaped."""
    import multiprocessing as mp

    children = mp.active_children()
    for p in children:
        p.terminate()
    deadline = time.monotonic() + grace
    for p in children:
        p.join(max(0.0, deadline - time.monotonic()))
    for p in children:
        if p.is_alive():
            p.kill()
            p.join(1.0)


def _drain(q, display) -> None:
    while True:
        try:
            name, stage = q.get_nowait()
        except queue_mod.Empty:
            return
        except (EOFError, OSError):
            return
        display.event(name, stage)


def _run_dask(todo, out_root: Path, jobs: int, scheduler, display):
    """Run ``todo`` on dask.distributed; yields (index, row) as runs finish (see :func:`_dask_map`)."""
    events: queue_mod.Queue = queue_mod.Queue()

    def show():
        while not events.empty():
            ev = events.get_nowait()
            if isinstance(ev, dict):
                display.event(ev.get("name", "?"), ev.get("stage", "?"))

    tasks = [(run.doc, run.source, run.base_dir, str(out_root), ("dask", PROGRESS_TOPIC)) for _i, run in todo]
    keys = [f"softgrasp-{run.name}-{i}" for i, run in todo]
    gen = _dask_map(run_one, tasks, jobs, scheduler, keys=keys,
                    on_event=lambda ev: events.put(ev[1] if isinstance(ev, tuple) else ev))
    try:
        for k, row, error in gen:
            show()
            i, run = todo[k]
            if error is not None:
                row = _row(run.name, None, source=run.source, reason=f"worker failed: {error!r}", failed_stage="worker")
            yield i, row
    finally:
        gen.close()


def write_summary_csv(rows: list[dict], path: Path) -> Path:
    """The summary table as CSV, written through a temporary sibling (never half-written)."""
    import io

    from ..files import write_atomic

    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS)
    w.writeheader()
    for r in rows:
        w.writerow({k: _cell(r.get(k, "")) for k in SUMMARY_COLUMNS})
    return write_atomic(path, buf.getvalue())


def _cell(v):
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def table_text(rows: list[dict]) -> str:
    """The summary table as plain text (for terminals without rich)."""
    cols = ["scenario", "status", "stable", "f1_N", "f2_N", "f3_N", "Q1", "Q2_mm", "method", "increments", "total_s"]
    cells = [[_fmt(r.get(c, "")) for c in cols] for r in rows]
    widths = [max(len(c), *(len(x[i]) for x in cells)) for i, c in enumerate(cols)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(cols, widths))]
    lines += ["  ".join(x.ljust(w) for x, w in zip(row, widths)) for row in cells]
    for r in rows:
        if r["status"] in ("error", "no_equilibrium", "interrupted"):
            lines.append(f"{r['scenario']}: {r['status']}" + (f" at {r['failed_stage']}" if r['failed_stage'] else "")
                         + f": {r['reason']}")
    return "\n".join(lines)


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
