"""Many sequences in one run, on any `concurrent.futures` executor: serial, a local process pool, or
an existing Dask cluster (`distributed.Client(address).get_executor()`), interchangeably.

`curbnet detect` with a folder of sequences (or several paths) runs one task per sequence (the
tracker is per sequence) and writes OUT/<sequence>/ (<frame>.npz, summary.json, map.png) plus
OUT/run.json: per sequence its status (ok / failed / skipped), frames, milliseconds and, for a
failure, its one-line error. A bad sequence fails alone; the others finish. `curbnet evaluate`
runs its (dataset, sequence, method group) tasks on the same executors (curbnet.evaluate.run).

Every task runs with one torch / OpenMP / BLAS thread in its worker, so N workers use N cores and
the outputs are the same bits whichever executor ran them (tests/fleet).

Benchmark (`curbnet detect` serially against --workers 2 on simulated sequences): `python -m curbnet.fleet --bench`.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import logging
import multiprocessing
import os
import sys
import time
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence

from . import config as config_mod
from .errors import CurbnetInputError
from .io.atomic import atomic_path
from .label_modes import LABEL_MODES

log = logging.getLogger(__name__)
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
RUN_SUMMARY = "run.json"


# --------------------------------------------------------------------------------------------
# executors

class SerialExecutor(Executor):
    """Runs each task at `submit`, in this process: the default, and the reference the others match."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        fut: Future = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:   # the caller sees it from fut.result(), as from a pool
            fut.set_exception(exc)
        return fut


def _one_thread_worker() -> None:
    """Process-pool initializer: one OpenMP / BLAS / torch thread per worker (N workers, N cores)."""
    for var in THREAD_VARS:
        os.environ[var] = "1"      # read by OpenMP (open3d, torch) when first loaded in this worker
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


@contextlib.contextmanager
def _one_thread_env() -> Iterator[None]:
    """OMP / BLAS thread variables at 1 while worker processes start (they inherit the environment)."""
    old = {v: os.environ.get(v) for v in THREAD_VARS}
    os.environ.update({v: "1" for v in THREAD_VARS})
    try:
        yield
    finally:
        for v, x in old.items():
            if x is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = x


def describe_executor(workers: int = 0, scheduler: str | None = None) -> str:
    return f"dask {scheduler}" if scheduler else (f"processes x{workers}" if workers > 0 else "serial")


def _pool_context(preload: Sequence[str]):
    """Worker processes forked from a fork server that has imported `preload` once (curbnet's
    detector stack takes seconds to import, per worker); spawned where there is no fork server.
    Never plain fork: a forked child of a process that ran torch / OpenMP can hang."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(preload))
    return ctx


def start_fork_server(labels: str) -> None:
    """Start the pool's fork server now, importing `worker_preload(labels)`, so that its imports (seconds)
    run on another core while this process still imports and reads its config; the pool made later
    forks its workers from it. Does nothing where there is no fork server (spawn)."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return
    from multiprocessing import forkserver
    _pool_context(worker_preload(labels))
    with _one_thread_env():
        forkserver.ensure_running()


class RespawningPool(Executor):
    """A local process pool (one thread per worker) that `run_tasks` can replace when a worker dies.

    A worker killed by a crash, the OOM killer or os._exit breaks a ProcessPoolExecutor: every task
    in it then fails with BrokenProcessPool, the innocent ones too. `respawn()` starts a fresh pool
    so those can run again (see run_tasks for who is retried).
    """

    def __init__(self, workers: int, preload: Sequence[str] = ()):
        self.workers, self.preload = workers, list(preload)
        self._pool = self._start()

    def _start(self) -> ProcessPoolExecutor:
        with _one_thread_env():   # the fork server and the workers start with one thread each
            return ProcessPoolExecutor(self.workers, mp_context=_pool_context(self.preload),
                                       initializer=_one_thread_worker)

    def respawn(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = self._start()

    def submit(self, fn, /, *args, **kwargs) -> Future:
        return self._pool.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)


@contextlib.contextmanager
def make_executor(workers: int = 0, scheduler: str | None = None, preload: Sequence[str] = ()) -> Iterator[Executor]:
    """A `concurrent.futures.Executor`: serial (workers 0), a pool of `workers` processes, or the
    executor of the Dask cluster at `scheduler` (e.g. tcp://10.0.0.5:8786).

    `preload`: modules the pool's fork server imports once for all its workers. Dask workers start
    with OMP_NUM_THREADS=1 and friends (the nanny's default environment); the tasks set torch to
    one thread themselves.
    """
    if workers < 0:
        raise CurbnetInputError("--workers", f"must be >= 0, got {workers}")
    if scheduler and workers:
        raise CurbnetInputError("--workers", "give --workers (a local pool) or --scheduler (a Dask cluster), not both")
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise CurbnetInputError("--scheduler", "needs dask.distributed (pip install distributed)") from None
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise CurbnetInputError(f"--scheduler {scheduler}", f"no Dask scheduler answered ({type(exc).__name__}: "
                                    f"{str(exc).splitlines()[0] if str(exc) else 'timeout'})") from None
        try:
            with client.get_executor() as ex:
                yield ex
        finally:
            client.close()
    elif workers > 0:
        pool = RespawningPool(workers, preload)
        try:
            yield pool
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
    else:
        yield SerialExecutor()


def run_tasks(executor: Executor, fn: Callable, tasks: Sequence, on_error: Callable, progress: str = "") -> list:
    """fn(task) for every task on `executor`; results in task order.

    A task whose future raises (fn raised, or its worker died) becomes on_error(task, exc), so one
    broken task never stops the others. When a worker dies in a RespawningPool, every task then in
    the pool fails with it: those run again in a fresh pool, and the ones that fail so a second
    time run alone, one at a time, so that only a task that kills its worker by itself fails
    ("worker process died").
    """
    from tqdm import tqdm
    out: list = [None] * len(tasks)
    respawn = getattr(executor, "respawn", None)
    strikes = [0] * len(tasks)    # times each task was in a pool that broke
    todo = list(range(len(tasks)))
    with tqdm(total=len(tasks), desc=progress or "tasks", unit="task", disable=not progress or len(tasks) < 2) as bar:
        while todo:
            together = [i for i in todo if strikes[i] < 2]
            # tasks that broke a pool twice run alone: the batch is one of them
            batch = together if together else todo[:1]
            futures = {executor.submit(fn, tasks[i]): i for i in batch}
            broke = []
            for fut in as_completed(futures):
                i = futures[fut]
                try:
                    out[i] = fut.result()
                except BrokenProcessPool as exc:
                    strikes[i] += 1
                    if respawn is None or (len(batch) == 1 and strikes[i] >= 2):
                        out[i] = on_error(tasks[i], BrokenProcessPool(f"worker process died running this task ({exc})"))
                    else:
                        broke.append(i)
                        continue
                except Exception as exc:   # noqa: BLE001 -- isolated per task, reported in its record
                    out[i] = on_error(tasks[i], exc)
                bar.update(1)
            if respawn is not None and any(isinstance(f.exception(), BrokenProcessPool) for f in futures):
                respawn()
            done = set(batch) - set(broke)
            todo = [i for i in todo if i not in done]
    return out


def error_line(exc: BaseException) -> str:
    """One line for a failed task: a CurbnetInputError's own message, else the type and first line."""
    if isinstance(exc, CurbnetInputError):
        return str(exc)
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


# --------------------------------------------------------------------------------------------
# detect over many sequences

def is_sequence(path: Path) -> bool:
    """A folder curbnet.io.load_sequence reads (PandaSet, organized, KITTI, plain clouds), or one
    with lidar/ (which fails loudly as its own task if it does not read)."""
    from .io import sequence_kind
    return (Path(path) / "lidar").is_dir() or sequence_kind(path) is not None


def find_sequences(paths: Iterable[str | Path], exclude: Path | None = None) -> list[tuple[str, Path]]:
    """(name, folder) of every sequence: each path is a sequence, or a folder whose subfolders are.

    In a folder of sequences every visible subfolder counts (one without lidar/ fails as its own
    task, loudly); `exclude` (the output folder) is left out. Names must be unique: they name OUT/<name>/.
    """
    found: list[tuple[str, Path]] = []
    for p in map(Path, paths):
        if not p.is_dir():
            raise CurbnetInputError(p, "folder not found")
        if is_sequence(p):
            found.append((p.resolve().name, p))
            continue
        subs = sorted(q for q in p.iterdir() if q.is_dir() and not q.name.startswith(".")
                      and (exclude is None or q.resolve() != exclude.resolve()))
        if not any(is_sequence(q) for q in subs):
            raise CurbnetInputError(p, "neither a sequence nor a folder of sequences")
        found += [(q.name, q) for q in subs]
    seen: dict[str, Path] = {}
    for name, p in found:
        if name in seen:
            raise CurbnetInputError(p, f"two sequences named {name!r} ({seen[name]} and {p}): outputs would collide")
        seen[name] = p
    return found


@dataclass(frozen=True)
class DetectTask:
    """One sequence to detect (what a worker needs; picklable)."""

    name: str                  # OUT/<name>/
    data: str                  # the sequence folder, as given
    out: str                   # the sequence's output folder
    labels: str                # "gt" or "model"
    config: dict               # DetectorConfig as config.to_dict gives it (checked; the worker rebuilds it)
    checkpoint: str | None     # RangeNet checkpoint for labels "model" (None: shipped)
    threads: int = 1           # torch threads in the worker
    with_map: bool = True
    sensor: str | None = None  # sensor profile for KITTI / plain clouds (curbnet.io.load_sequence)


def complete(out: Path, labels: str, config) -> bool:
    """True if `out` holds a finished run of these labels and config (a DetectorConfig or its
    config.to_dict): summary.json (written last) parses, matches them, and every frame it names has
    its .npz (and map.png if it drew one)."""
    try:
        s = json.loads((Path(out) / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    if s.get("labels") != labels or s.get("config") != (config if isinstance(config, dict) else config_mod.to_dict(config)):
        return False
    names = s.get("names") or []
    return (len(names) == s.get("frames") and all((Path(out) / f"{n}.npz").is_file() for n in names)
            and ("map" not in s or (Path(out) / "map.png").is_file()))


def _record(task: DetectTask, status: str, seconds: float = 0.0, summary: dict | None = None, error: str | None = None,
            cpu: float = 0.0) -> dict:
    summary = summary or {}
    med, frames = summary.get("median_ms", {}), summary.get("frames", 0)
    return {"name": task.name, "data": task.data, "status": status, "frames": frames, "seconds": round(seconds, 3),
            "cpu_seconds": round(cpu, 3),      # this task's process CPU time: its share of the cores
            "ms_per_frame": round(1e3 * seconds / frames, 1) if frames else None,   # wall, loading included
            "median_ms": {k: med[k] for k in ("geometric", "total") if k in med}, "error": error}


def detect_task(task: DetectTask) -> dict:
    """Detect one sequence into task.out (written whole or not at all); its run record, never raises
    for bad input: a failure is its record's one-line error."""
    from .detector import DetectorConfig
    from .io import load_sequence
    from .runner import detect_sequence, make_detector
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        cfg = config_mod.from_dict(DetectorConfig, task.config)
        seq = load_sequence(task.data, task.sensor)
        det = make_detector(task.labels, cfg, Path(task.checkpoint) if task.checkpoint else None, task.threads)
        # detect_sequence writes OUT whole (io.atomic.run_folder: temp beside it, lock, stale temps cleaned)
        summary = detect_sequence(seq, det, Path(task.out), task.labels, cfg, task.data, task.with_map,
                                  progress=False)
    except Exception as exc:   # noqa: BLE001 -- a bad sequence fails alone
        log.debug("sequence %s failed", task.name, exc_info=True)
        return _record(task, "failed", time.perf_counter() - t0, error=error_line(exc), cpu=time.process_time() - c0)
    return _record(task, "ok", time.perf_counter() - t0, summary, cpu=time.process_time() - c0)


def sequence_bytes(path: Path) -> int:
    """Bytes of every file under a sequence folder: its length for scheduling (frames x points), read
    without opening a frame (0 for a folder that cannot be listed; that task fails on its own)."""
    total = 0
    try:
        for root, _dirs, files in os.walk(path):
            total += sum(os.stat(os.path.join(root, f)).st_size for f in files)
    except OSError:
        return 0
    return total


def worker_preload(labels: str) -> list[str]:
    """Modules a pool's fork server imports once for all its workers: the detector stack, and what
    its first frame and its map would otherwise import in every worker (open3d for registration,
    ~1.5 s a process; pypcd4 for the organized frames; the Agg backend and the truth rule for map.png). With as many workers as
    cores this saves CPU and memory (pages shared with the fork server), not wall time: the part
    that overlaps the main process's own imports (start_fork_server) is what shortens the run."""
    return (["curbnet.runner", "curbnet.detector", "curbnet.truth", "curbnet.viz.sequence_map", "open3d",
             "matplotlib.backends.backend_agg", "pypcd4"] + (["curbnet.hybrid"] if labels == "model" else []))


def load_config(path: str | Path | None) -> dict:
    """The detector config YAML at `path` (None: the defaults), checked, as config.to_dict gives it
    (a plain dict: it pickles without the detector stack). A bad config raises CurbnetInputError,
    which a pool's future re-raises in the caller as itself."""
    from .detector import DetectorConfig
    return config_mod.to_dict(config_mod.load(DetectorConfig, path))


def detect_many(paths: Sequence[str | Path], out: Path, labels: str, config, checkpoint: Path | None = None,
                threads: int = 1, with_map: bool = True, workers: int = 0, scheduler: str | None = None,
                resume: bool = False, progress: bool = True, sensor: str | None = None) -> dict:
    """Detect every sequence under `paths` into OUT/<name>/ on the chosen executor; writes and
    returns the run summary OUT/run.json (per sequence: status, frames, seconds, error).

    config : a DetectorConfig, or the path of its YAML (None: the defaults), which a local pool's
        worker loads and checks (load_config) before any task: so `curbnet detect --workers N` never
        imports the detector stack (seconds of CPU) in this process, only in the pool's fork server.
    """
    out = Path(out)
    seqs = find_sequences(paths, exclude=out)
    t0 = time.perf_counter()
    done: dict[str, dict] = {}
    with make_executor(workers, scheduler, worker_preload(labels)) as ex:
        if config is None or isinstance(config, (str, Path)):
            # on a local pool, a worker loads it (a remote Dask worker may not see the file: here)
            cfg = ex.submit(load_config, config).result() if isinstance(ex, RespawningPool) else load_config(config)
        else:
            cfg = config_mod.to_dict(config)
        tasks = [DetectTask(name, str(p), str(out / name), labels, cfg, str(checkpoint) if checkpoint else None,
                            threads, with_map, sensor) for name, p in seqs]
        todo = [t for t in tasks if not (resume and complete(Path(t.out), labels, cfg))]
        # longest first: a long sequence started last would run alone at the end while the other workers idle
        todo.sort(key=lambda t: -sequence_bytes(Path(t.data)))
        if todo:
            recs = run_tasks(ex, detect_task, todo, lambda t, exc: _record(t, "failed", error=error_line(exc)),
                             progress="detect sequences" if progress else "")
            done = {r["name"]: r for r in recs}
    records = [done.get(t.name) or _record(t, "skipped", error=None) for t in tasks]
    run = {"command": "detect", "labels": labels, "executor": describe_executor(workers, scheduler),
           "seconds": round(time.perf_counter() - t0, 3),
           **{k: sum(r["status"] == k for r in records) for k in ("ok", "failed", "skipped")},
           "sequences": records}
    with atomic_path(out / RUN_SUMMARY) as tmp:
        tmp.write_text(json.dumps(run, indent=1))
    return run


# --------------------------------------------------------------------------------------------
# benchmark: python -m curbnet.fleet --bench

def _timed_python(argv: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds (user + sys, of the process and the children it waited for: not a pool's
    fork server and its workers) of `python ARGV`, one thread per library."""
    import resource
    import subprocess

    def cpu() -> float:
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        return ru.ru_utime + ru.ru_stime

    env = {**os.environ, **{v: "1" for v in THREAD_VARS}}   # serial pinned to one thread too: one core a sequence
    c0, t0 = cpu(), time.perf_counter()
    proc = subprocess.run([sys.executable, *argv], env=env, capture_output=True, text=True)
    wall, used = time.perf_counter() - t0, cpu() - c0
    if proc.returncode:
        raise RuntimeError(f"benchmark run failed: python {' '.join(argv)}: {proc.stderr.strip()[-500:]}")
    return wall, used


def makespan(seconds: Sequence[float], workers: int) -> float:
    """Seconds until `workers` workers finish tasks of these durations taken in this order, each
    free worker taking the next (what a pool does with tasks submitted at once)."""
    free = [0.0] * workers
    for s in seconds:
        free[free.index(min(free))] += s
    return max(free)


def bench(root: Path, sequences: int = 4, frames: int = 80, workers: int = 2, labels: str = "gt", repeats: int = 1) -> dict:
    """`curbnet detect` over `sequences` simulated streets (made once under root/seqs_<frames>f), serially and
    with `--workers N`, back to back `repeats` times, each a fresh command as a user runs it (imports,
    pool start and map.png included); prints and returns wall and CPU times and the speed-ups."""
    import shutil
    import statistics
    from . import sim
    scen = ("straight", "curve", "intersection", "parked-cars", "s-curve", "driveways")
    data = Path(root) / f"seqs_{frames}f"   # per length: a kept 20-frame set must not stand in for --frames 80
    for i in range(sequences):
        d = data / f"{scen[i % len(scen)]}_{i}"
        if not (d / "poses.json").is_file():
            sim.write_sequence(d, scen[i % len(scen)], frames, seed=500 + i)
    runs = (("serial", []), (f"workers{workers}", ["--workers", str(workers)]))
    res: dict = {"sequences": sequences, "frames": frames, "labels": labels, "cpus": os.cpu_count(),
                 **{f"{k}_s": [] for k, _ in runs}, **{f"{k}_cpu_s": [] for k, _ in runs}, "speedup": [], "load": []}
    preload = ", ".join(worker_preload(labels))
    res["idle_estimate_speedup"] = []
    for _ in range(repeats):
        res["load"].append(round(os.getloadavg()[0], 2))
        for key, extra in runs:
            out = Path(root) / f"out_{key}"
            shutil.rmtree(out, ignore_errors=True)
            wall, used = _timed_python(["-m", "curbnet.cli", "detect", str(data), "--out", str(out), "--labels", labels, *extra])
            res[f"{key}_s"].append(round(wall, 2))
            res[f"{key}_cpu_s"].append(round(used, 2))   # with the pool: its main process only
            res.setdefault(f"{key}_task_cpu_s", []).append(
                [r["cpu_seconds"] for r in json.loads((out / RUN_SUMMARY).read_text())["sequences"]])
        res["speedup"].append(round(res["serial_s"][-1] / res[f"workers{workers}_s"][-1], 3))
        # Load-proof estimate of the idle ratio, from CPU seconds alone: serial, the whole command; the
        # pool, the main process's imports up to the fork server's start, then the rest of the main
        # process or the fork server's imports (they overlap), whichever is longer, then the tasks as
        # the pool schedules them (longest first, as detect_many submits them).
        _, light_cpu = _timed_python(["-c", "import curbnet.cli.detect"])
        _, preload_cpu = _timed_python(["-c", f"import {preload}"])
        recs = json.loads((Path(root) / f"out_workers{workers}" / RUN_SUMMARY).read_text())["sequences"]
        recs.sort(key=lambda r: -sequence_bytes(Path(r["data"])))
        main_cpu = res[f"workers{workers}_cpu_s"][-1]
        pool = light_cpu + max(main_cpu - light_cpu, preload_cpu) + makespan([r["cpu_seconds"] for r in recs], workers)
        res["idle_estimate_speedup"].append(round(res["serial_cpu_s"][-1] / pool, 3))
    s, p = statistics.median(res["serial_s"]), statistics.median(res[f"workers{workers}_s"])
    print(f"fleet bench: curbnet detect, {sequences} simulated sequences x {frames} frames, --labels {labels}, "
          f"{os.cpu_count()} CPUs, {repeats} back-to-back pairs: serial {s:.1f} s, --workers {workers} {p:.1f} s "
          f"(medians); speed-up per pair {min(res['speedup']):.2f}-{max(res['speedup']):.2f}x, median "
          f"{statistics.median(res['speedup']):.2f}x; CPU {statistics.median(res['serial_cpu_s']):.1f} s serial, "
          f"{statistics.median(res[f'workers{workers}_cpu_s']):.1f} s with the pool; load average at the starts "
          f"{min(res['load']):.1f}-{max(res['load']):.1f}; with the cores to itself (estimated from CPU seconds, "
          f"which the load does not change) {min(res['idle_estimate_speedup']):.2f}-{max(res['idle_estimate_speedup']):.2f}x")
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m curbnet.fleet", description="fleet benchmark: serial against --workers N")
    p.add_argument("--bench", action="store_true", required=True)
    p.add_argument("--root", type=Path, default=Path("runs/fleet_bench"), help="scratch folder (sequences are kept for re-runs)")
    p.add_argument("--sequences", type=int, default=4)
    p.add_argument("--frames", type=int, default=80,
                   help="frames per sequence (80: a PandaSet sequence; at 20 the run's start-up, paid once, dominates)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--labels", choices=LABEL_MODES, default="gt")
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args(argv)
    res = bench(a.root, a.sequences, a.frames, a.workers, a.labels, a.repeats)
    (a.root / "bench.json").write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":   # the guard spawned workers need
    sys.exit(main())
