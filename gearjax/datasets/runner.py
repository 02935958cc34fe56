"""Running a dataset: chunks of samples simulated in this process or as Dask tasks.

One chunk (`chunk_size` consecutive samples) is one task: simulate, write its region
of the store, write its marker (`gearjax.datasets.store`). `generate` creates a store
and runs every chunk; with `resume` it first checks every recorded chunk (readable,
checksum, shape, finite where valid) and recomputes the chunks that fail, with the
ones never recorded. `verify` checks a store, and with `repair` recomputes too.

Bit-reproducibility: on XLA:CPU the float64 result of a vmapped draw depends (at the
1e-9 relative level) on the compiled batch width, not on the other lanes; the modal
solver's batched products may also round by lane. Every block of draws is therefore simulated at the fixed width `vmap_width` (a spec
value), blocks aligned to the (preset, grade) group so that sample g always runs in lane
(g - group start) % vmap_width, padded with copies of the chunk's end draws: a store's
bits do not depend on the chunk size, the order or the number of workers. The spec's
`solver` picks the modal solver (default) or the Simulator's ETDRK4. Draw g uses the key
`gearjax.random.draw_keys(seed, [g])`.

Dask: https://distributed.dask.org/en/stable/client.html (a task per chunk; a failed
task is retried once). Compile time is measured from JAX's monitoring events
(https://docs.jax.dev/en/latest/_autosummary/jax.monitoring.register_event_time_span_listener.html).
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import time
import uuid
from pathlib import Path
from typing import Callable, Iterator, Optional, Sequence

import numpy as np

import gearjax
from .. import _checks
from .._resources import available_memory_bytes
from . import store as S
from .spec import DatasetSpec, load_spec

__all__ = ["generate", "verify", "simulate_samples", "auto_chunk_size", "max_chunk_size", "run_chunk"]

CHUNK_BYTES_PER_VALUE = 32    # a chunk's float64 parts, its float32 copy and zarr's encode buffers
LABEL_BYTES_PER_SAMPLE = 160  # the label arrays written at creation, with their temporaries
_COMPILE_EVENTS = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/jaxpr_to_mlir_module_duration",
                   "/jax/core/compile/backend_compile_duration")


# ====================================================================== simulation
_SIMS: dict = {}


def method_of(spec: DatasetSpec):
    """The spec's method value (`gearjax.dynamics.methods`): `Modal` in the spec's precision
    with its event bound at the spec's fastest speed (at least 100 rps), or `ETDRK4`."""
    from ..dynamics.methods import ETDRK4, Modal

    if spec.method == "etdrk4":
        return ETDRK4()
    return Modal(dtype=spec.precision, max_speed_rps=max(100.0, max(spec.speeds_rps)))


def _simulator(spec: DatasetSpec, preset: str, fault=None, geometry: Optional[dict] = None):
    """Simulator for (preset, fs, duration, settle, channels, the spec's method[, a
    fault][, geometry overrides of the first stage]), cached per process."""
    from ..dynamics.simulate import Simulator
    from .spec import _train

    geo = tuple(sorted((geometry or {}).items()))
    q = spec.oversample or 1
    method = method_of(spec)
    key = (preset, spec.fs_hz, spec.duration_s, spec.settle_s, spec.channels, method) \
        + ((fault,) if fault else ()) + ((geo,) if geo else ()) + ((("oversample", q),) if q > 1 else ())
    if key not in _SIMS:
        _SIMS[key] = Simulator(_train(preset, dict(geo)), fs_hz=spec.fs_hz, duration_s=spec.duration_s,
                               settle_s=spec.settle_s, channels=spec.channels,
                               faults=None if fault is None else [fault], oversample=q, method=method)
    return _SIMS[key]


def _solver(spec: DatasetSpec, preset: str, fault=None, geometry: Optional[dict] = None):
    """The spec's method's solver (`AbstractSolver`) of `_simulator(spec, preset, fault,
    geometry)`."""
    return _simulator(spec, preset, fault, geometry).solver


def _shard(tree, width):
    """Shard the leading (batch) axis over the local devices when there are several."""
    import jax

    devs = jax.devices()
    if len(devs) < 2 or width % len(devs):
        return tree
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    sh = NamedSharding(Mesh(np.asarray(devs), ("batch",)), PartitionSpec("batch"))
    return jax.tree_util.tree_map(lambda v: jax.device_put(v, sh), tree)


def simulate_samples(spec: DatasetSpec, indices: Sequence[int]) -> tuple:
    """Simulate global samples `indices` (all of one (preset, grade) group) in float64.

    Returns (signals (n, n_channels, T) float64 with NaN for invalid draws, valid (n,)
    bool). Blocks of `spec.vmap_width` draws are run by `Simulator.run_batch`.
    """
    import jax.numpy as jnp

    from ..mesh.deviations import ProfileErrorSpec
    from ..random import draw_keys

    idx = np.asarray(indices, dtype=np.int64)
    if len(idx) == 0 or np.any(idx // spec.group_size != idx[0] // spec.group_size):
        raise ValueError("indices must be non-empty and in one (preset, grade) group")
    if np.any(np.diff(idx) != 1):
        raise ValueError("indices must be consecutive")
    from . import lanes as LN

    lab = spec.labels(idx)
    preset = lab["preset"][0]
    entry = spec.faults[int(lab["fault"][0])] if spec.faults is not None else None
    general = LN.uses_lanes(spec)
    if general:
        # a faulted group: the Simulator of the fault (its nominal sizes: mid-range), as
        # `Simulator(faults=...)`; random sizes enter as per-draw GMS tables (`lanes`)
        fault = entry.fault() if entry is not None and not entry.healthy else None
        geo = spec.geometry_of(int(idx[0]))
        sim, solver = _simulator(spec, preset, fault, geo), _solver(spec, preset, fault=fault, geometry=geo)
    else:
        sim, run = _simulator(spec, preset), _solver(spec, preset).run_batch
        pspec = ProfileErrorSpec(grade=int(lab["grade"][0]), source=spec.source)
    W = spec.vmap_width
    out = np.empty((len(idx), len(spec.channels), spec.n_time))
    g0 = (idx[0] // spec.group_size) * spec.group_size
    # blocks aligned to the group: sample g always runs in lane (g - g0) % W (CPU kernels
    # may round by lane), padded with copies of the chunk's first / last draw
    for a in range(g0 + (idx[0] - g0) // W * W, idx[-1] + 1, W):
        lanes = a + np.arange(W)
        pos = np.clip(lanes, idx[0], idx[-1]) - idx[0]
        keys = draw_keys(spec.seed, idx[pos])
        if general and spec.random_teeth_keys:
            y = _teeth_block(spec, preset, entry, lab, pos, idx)
        elif general:
            y = LN.run_block(spec, sim, solver, entry, {k: v[pos] for k, v in lab.items()}, keys)
        else:
            exc = sim.draw_excitations(keys, pspec)
            sp, ld = jnp.asarray(lab["speed_rps"][pos]), jnp.asarray(lab["load_nm"][pos])
            sp, ld, exc = _shard((sp, ld, exc), W)
            y = np.asarray(run(sp, ld, exc))
        keep = (lanes >= idx[0]) & (lanes <= idx[-1])
        out[lanes[keep] - idx[0]] = y[keep]
    out[np.isin(idx, spec.force_invalid_samples)] = np.nan
    out = LN.apply_chain(spec, out, lab)
    # |x| <= max_abs everywhere, NaN and inf included (max / min propagate NaN): two passes
    # over the chunk, no temporaries (nan_to_num, abs, isfinite and two reductions before)
    peak = np.maximum(np.max(out, axis=(1, 2)), -np.min(out, axis=(1, 2)))
    valid = np.isfinite(peak) & (peak <= spec.max_abs)
    out[~valid] = np.nan
    return out, valid


def _teeth_block(spec: DatasetSpec, preset: str, entry, lab: dict, pos, idx) -> np.ndarray:
    """A block whose lanes draw their teeth counts: one run per distinct count among them,
    on that assembly's own Simulator and solver (cached per count), at the full width with
    the other lanes filled by copies of one of its lanes (a lane's result depends on the
    width, not on the other lanes), each lane taken from the run of its own count."""
    from ..random import draw_keys
    from . import lanes as LN

    base = spec.geometry_of(int(idx[pos[0]]))            # the group's grid values and mid-ranges
    geos = [tuple(sorted(dict(base, **{k: int(lab[k][p]) for k in spec.random_teeth_keys}).items())) for p in pos]
    fault = entry.fault() if entry is not None and not entry.healthy else None
    y = None
    for geo in sorted(set(geos)):
        mine = np.array([g == geo for g in geos])
        p_c = np.where(mine, pos, pos[np.argmax(mine)])
        sim = _simulator(spec, preset, fault, dict(geo))
        solver = _solver(spec, preset, fault=fault, geometry=dict(geo))
        y_c = LN.run_block(spec, sim, solver, entry, {k: v[p_c] for k, v in lab.items()}, draw_keys(spec.seed, idx[p_c]))
        y = np.empty_like(y_c) if y is None else y
        y[mine] = y_c[mine]
    return y


class _CompileClock:
    """Seconds JAX spent tracing, lowering and compiling while the clock was active
    (the union of the spans of JAX's compile events, so nested traces count once)."""

    _spans: Optional[list] = None
    _registered = False

    def __enter__(self):
        import jax.monitoring

        if not _CompileClock._registered:
            jax.monitoring.register_event_time_span_listener(_CompileClock._listen)
            _CompileClock._registered = True
        _CompileClock._spans = []
        return self

    def __exit__(self, *exc):
        spans, _CompileClock._spans = sorted(_CompileClock._spans or []), None
        self.seconds, end = 0.0, -math.inf
        for a, b in spans:
            self.seconds += max(0.0, b - max(a, end))
            end = max(end, b)

    @staticmethod
    def _listen(event, start, end, **_):
        if _CompileClock._spans is not None and event in _COMPILE_EVENTS:
            _CompileClock._spans.append((start, end))


def _segments(spec: DatasetSpec, a: int, b: int) -> list:
    """Split [a, b) at (preset, grade) group boundaries."""
    G = spec.group_size
    out, s = [], a
    while s < b:
        out.append((s, min(b, (s // G + 1) * G)))
        s = out[-1][1]
    return out


def run_chunk(store: str, spec_json: str, k: int, a: int, b: int) -> dict:
    """Task: simulate chunk k = samples [a, b), write its region, then its marker.
    The marker records task_s, setup_s (Simulator builds), sim_s and compile_s, and the
    wall-clock (Unix) seconds when the task started and when its simulation ended (for the
    steady throughput across processes: benchmarks/bench_runner.py)."""
    t0, wall0 = time.perf_counter(), time.time()
    spec = DatasetSpec.from_dict(json.loads(spec_json))
    segs = _segments(spec, a, b)
    for s, _ in segs:
        lab = spec.labels([s])
        e = spec.faults[int(lab["fault"][0])] if spec.faults is not None else None
        _simulator(spec, lab["preset"][0], None if e is None or e.healthy else e.fault(), spec.geometry_of(s))
    S.open_for_writes(store)          # the store's imports and zarr's I/O loop: set-up too
    t1 = time.perf_counter()
    with _CompileClock() as clock:
        parts = [simulate_samples(spec, range(s, e)) for s, e in segs]
    t2 = time.perf_counter()
    y = np.empty((b - a,) + parts[0][0].shape[1:], np.float32)     # one pass: float64 -> float32
    for (s, e), p in zip(segs, parts):
        y[s - a:e - a] = p[0]
    v = np.concatenate([p[1] for p in parts])
    return S.write_chunk(store, k, a, b, y, v, task_s=t2 - t0, setup_s=t1 - t0, sim_s=t2 - t1,
                         compile_s=clock.seconds, started_unix_s=wall0, simulated_unix_s=wall0 + (t2 - t0))


# ====================================================================== sizes
def _solve_bytes(spec: DatasetSpec) -> int:
    """Memory of one block of vmap_width solves (`dynamics.simulate.solve_bytes`)."""
    from ..dynamics.simulate import solve_bytes
    from ..presets import get_train

    n = max(len(get_train(p).dof_names) for p in spec.presets)
    q = spec.oversample or 1                       # the fine grid of `Simulator(oversample=q)`
    return spec.vmap_width * solve_bytes(n, spec.n_time * q + 50 * q, len(spec.channels))


def _memory_fit(spec: DatasetSpec, workers: int, mem: int) -> int:
    """Samples whose chunk buffers fit, beside one block of solves, in half the available
    memory per worker (ValueError naming duration_s if not even one does)."""
    per = CHUNK_BYTES_PER_VALUE * spec.sample_values
    budget = mem // (2 * max(1, workers))
    fit = int((budget - _solve_bytes(spec)) // per)
    if fit < 1:
        hi = spec.duration_s * budget / (per + _solve_bytes(spec))
        raise ValueError(f"duration_s = {_checks.fmt(spec.duration_s)} is outside its valid range "
                         f"(0, {hi:.3g}] s on this machine (one sample and a block of vmap_width solves need "
                         f"{(per + _solve_bytes(spec)) / 2**30:.3g} GiB, {budget / 2**30:.3g} GiB per worker)")
    return fit


def max_chunk_size(spec: DatasetSpec, workers: int = 1, memory_bytes: Optional[int] = None) -> int:
    """Largest chunk: at most the sample count, and buffers in half the memory per worker."""
    mem = available_memory_bytes() if memory_bytes is None else memory_bytes
    return min(spec.n_samples, _memory_fit(spec, workers, mem))


def _check_chunk_size(spec: DatasetSpec, chunk_size, workers: int) -> int:
    fit = _memory_fit(spec, workers, available_memory_bytes())
    return _checks.integer("--chunk-size", chunk_size, 1, min(spec.n_samples, fit),
                           note=f"{spec.n_samples} samples; memory holds chunks of {fit} per worker")


def auto_chunk_size(spec: DatasetSpec, workers: int = 1, memory_bytes: Optional[int] = None) -> int:
    """Samples per chunk: a multiple of vmap_width with a ~16 MB float32 zarr chunk, a
    float64 chunk buffer below 1/16 of the available memory per worker, at least two
    chunks per worker when the dataset allows it, and at most `max_chunk_size`."""
    W = spec.vmap_width
    per = spec.sample_values
    mem = available_memory_bytes() if memory_bytes is None else memory_bytes
    c = min((16 << 20) // (4 * per), mem // (16 * max(1, workers) * 8 * per))
    c = min(c, math.ceil(spec.n_samples / (2 * max(1, workers))))
    return int(min(max(W, (c // W) * W), max_chunk_size(spec, workers, mem)))


def _check_feasible(spec: DatasetSpec, out: Path, memory_bytes: Optional[int] = None) -> None:
    """Refuse a store whose labels cannot be held in memory at creation, or whose
    float32 signals cannot fit on the disk (before anything is written)."""
    mem = available_memory_bytes() if memory_bytes is None else memory_bytes
    folder = out.parent if str(out.parent) else Path(".")
    free = shutil.disk_usage(folder).free
    combos = spec.n_samples // spec.draws
    for per, have, what in ((2 * LABEL_BYTES_PER_SAMPLE, mem, "of memory for their labels"),
                            (4 * spec.sample_values, free, f"of disk for their signals at {folder}")):
        if spec.n_samples * per > have:
            raise ValueError(f"draws = {spec.draws} is outside its valid range [1, {have // per // combos}] "
                             f"on this machine ({spec.n_samples} samples need {spec.n_samples * per / 2**30:.3g} "
                             f"GiB {what}, {have / 2**30:.3g} GiB available)")


# ====================================================================== executors
class _Executor:
    """Runs chunk tasks in this process, or on Dask (local processes or a scheduler)."""

    def __init__(self, workers: Optional[int], scheduler: Optional[str]):
        self.workers, self.scheduler = workers, scheduler
        self.client = self.cluster = None

    def connect(self) -> None:
        """Start the cluster / connect to the scheduler (ValueError if unreachable)."""
        if self.client is not None or not (self.workers or self.scheduler):
            return
        import dask
        from dask.distributed import Client, LocalCluster

        if self.scheduler:
            timeout = dask.config.get("distributed.comm.timeouts.connect")
            try:
                self.client = Client(self.scheduler, timeout=timeout)
            except (OSError, TimeoutError, ValueError) as e:
                raise ValueError(f"--scheduler {self.scheduler}: cannot connect ({type(e).__name__}: "
                                 f"{str(e).splitlines()[0] if str(e) else 'no reply'})") from None
        else:
            # as many workers as cores or more: each worker on one core, XLA's intra-op threads
            # off (threads of two processes on two cores thrash; benchmarks/bench_runner.py)
            pin = self.workers >= len(_cores())
            env = {"XLA_FLAGS": (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()} if pin else {}
            # no statistical profiler (a stack sample every 10 ms) or GIL monitor in the workers:
            # they take the core from the simulation (benchmarks/bench_runner.py)
            with dask.config.set({"distributed.worker.profile.enabled": False,
                                  "distributed.admin.system-monitor.gil.enabled": False}):
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                            dashboard_address=None, memory_limit=0, env=env)
            self.client = Client(self.cluster)
            if pin:
                self.client.run(_pin_worker)

    def map(self, tasks: list) -> Iterator[dict]:
        if not (self.workers or self.scheduler):
            for t in tasks:
                yield run_chunk(*t)
            return
        from dask.distributed import as_completed

        self.connect()
        tag = uuid.uuid4().hex[:8]
        futs = [self.client.submit(run_chunk, *t, pure=False, key=f"gearjax-chunk-{t[2]}-{tag}", retries=1)
                for t in tasks]
        for f in as_completed(futs):
            yield f.result()

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _cores() -> list:
    """The cores this process may run on (all of them where the OS has no affinity call)."""
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:
        return list(range(os.cpu_count() or 1))


def _pin_worker(dask_worker=None) -> None:
    """Pin every thread of this local Dask worker to core (worker name mod cores); a no-op
    where the OS has no affinity call."""
    setaffinity = getattr(os, "sched_setaffinity", None)
    if setaffinity is None or dask_worker is None:
        return
    cores = _cores()
    core = {cores[int(dask_worker.name) % len(cores)]}
    for tid in os.listdir("/proc/self/task") if os.path.isdir("/proc/self/task") else [0]:
        try:
            setaffinity(int(tid), core)
        except OSError:
            pass


@contextlib.contextmanager
def _executor(workers, scheduler) -> Iterator[_Executor]:
    ex = _Executor(workers, scheduler)
    try:
        yield ex
    finally:
        ex.close()


def _check_parallel(workers, scheduler) -> None:
    if workers is not None:
        _checks.integer("--workers", workers, 1, 4096)
    if workers and scheduler:
        raise ValueError("--workers and --scheduler are mutually exclusive")
    if scheduler is not None and not isinstance(scheduler, str):
        raise ValueError(f"--scheduler must be an address such as tcp://HOST:8786, got {scheduler!r}")


# ====================================================================== checking and running
def _audit(store: Path, log: Optional[Callable]) -> tuple:
    """(good records, recorded chunks that fail: k -> problem, unrecorded chunks)."""
    view = S.StoreView(store)
    recs = S.markers(store)
    good, bad = {}, {}
    for k in range(len(view.bounds)):
        if k not in recs:
            continue
        problem = view.check(k, recs[k], deep=True)
        if problem is None:
            good[k] = recs[k]
        else:
            bad[k] = problem
            if log:
                log(f"{view.describe(k)}: {problem}")
    pending = [k for k in range(len(view.bounds)) if k not in recs]
    if log and recs:
        log(f"checked {len(recs)} recorded chunks: {len(bad)} failed, {len(pending)} not yet written")
    return good, bad, pending


def _run(out: Path, spec: DatasetSpec, chunk: int, done: dict, todo: list, ex: _Executor,
         progress: Optional[Callable], log: Optional[Callable]) -> tuple:
    """Run the chunks `todo` (records added to `done`); returns (new records, wall s)."""
    bounds = S.chunk_bounds(spec.n_samples, chunk)
    n_done = sum(r["stop"] - r["start"] for r in done.values())
    if progress:
        progress(n_done, spec.n_samples)
    new, t0 = [], time.perf_counter()
    sj = spec.to_json()
    for rec in ex.map([(str(out), sj, k, *bounds[k]) for k in todo]):
        done[rec["chunk"]] = rec
        new.append(rec)
        n_done += rec["stop"] - rec["start"]
        if progress:
            progress(n_done, spec.n_samples)
        if log:
            el = time.perf_counter() - t0
            log(f"chunk {rec['chunk']} (samples {rec['start']}-{rec['stop'] - 1}) of {len(bounds)}: "
                f"{len(rec['invalid'])} invalid, {rec['task_s']:.1f} s; {n_done}/{spec.n_samples} done, "
                f"{sum(r['stop'] - r['start'] for r in new) / max(el, 1e-9):.2f} samples/s")
    wall = time.perf_counter() - t0
    if len(done) == len(bounds) and not S.is_complete(out):
        S.finalize(out, spec, done)
    return new, wall


def _throughput(spec: DatasetSpec, new: list, wall: float) -> dict:
    """Kept signal seconds simulated per wall second, with and without the Simulator
    builds and JAX compiles (per process, averaged over the processes that ran)."""
    samples = sum(r["stop"] - r["start"] for r in new)
    pids = {r["pid"] for r in new} or {0}
    overhead = sum(r.get("setup_s", 0.0) + r.get("compile_s", 0.0) for r in new) / len(pids)
    kept = samples * spec.duration_s
    return {"simulation_wall_s": wall, "setup_and_compile_s": overhead,
            "kept_draw_seconds_per_s": kept / (wall - overhead) if samples and wall > overhead else None,
            "kept_draw_seconds_per_s_incl_compile": kept / wall if samples and wall > 0 else None}


def _prepare(spec: DatasetSpec, out: Path, chunk_size: Optional[int], resume: bool, workers: int) -> int:
    """Validate the output path and chunk size; returns the chunk size. Writes nothing."""
    if out.exists() or out.is_symlink():
        info = S.store_info(out)
        if info is None:
            raise ValueError(f"--out {out}: exists and is not a gearjax dataset store; refusing to touch it")
        if not resume:
            raise ValueError(f"--out {out}: store exists; pass --resume to finish it (or choose a new path)")
        if info.get("spec") != spec.to_dict():
            raise ValueError(f"--out {out}: the store was made from a different spec; refusing to resume "
                             f"(diff: {_spec_diff(info.get('spec'), spec.to_dict())})")
        c = int(info["chunk_size"])
        if chunk_size is not None and chunk_size != c:
            raise ValueError(f"--chunk-size = {chunk_size} differs from the store's chunk size {c}")
        if not os.access(out, os.W_OK):
            raise ValueError(f"--out {out}: store is not writable")
        return c
    if out.suffix != ".zarr":
        raise ValueError(f"--out {out}: the store name must end in .zarr")
    _probe_writable(out.parent if str(out.parent) else Path("."), "--out")
    chunk = auto_chunk_size(spec, workers) if chunk_size is None else _check_chunk_size(spec, chunk_size, workers)
    _check_feasible(spec, out)
    from .lanes import check_fault_gms

    check_fault_gms(spec)
    return chunk


def _spec_diff(a, b) -> str:
    def flat(d):
        d = d or {}
        return {**{k: v for k, v in d.items() if k != "advanced"},
                **{f"advanced.{k}": v for k, v in d.get("advanced", {}).items()}}

    fa, fb = flat(a), flat(b)
    keys = sorted(k for k in set(fa) | set(fb) if fa.get(k) != fb.get(k))
    return ", ".join(f"{k}: {fa.get(k)!r} -> {fb.get(k)!r}" for k in keys[:4]) or "?"


def _probe_writable(folder: Path, flag: str) -> None:
    if not folder.exists():
        raise ValueError(f"{flag} {folder}: directory does not exist")
    if not folder.is_dir():
        raise ValueError(f"{flag} {folder}: not a directory")
    probe = folder / f".gearjax-probe-{uuid.uuid4().hex[:8]}"
    try:
        probe.mkdir()
        probe.rmdir()
    except OSError as e:
        raise ValueError(f"{flag} {folder}: directory is not writable ({e.strerror})") from None


# ====================================================================== entry points
def generate(spec, out, chunk_size: Optional[int] = None, resume: bool = False, workers: Optional[int] = None,
             scheduler: Optional[str] = None, progress: Optional[Callable] = None, log: Optional[Callable] = None,
             max_chunks: Optional[int] = None) -> dict:
    """Simulate every sample of `spec` (DatasetSpec or TOML path) into the zarr store `out`.

    chunk_size: samples per chunk/task (None: `auto_chunk_size`); resume: finish a store
    of the same spec, recomputing recorded chunks that fail their check; workers: local
    dask processes (None: this process); scheduler: address of a running dask scheduler
    (shared filesystem needed); progress(done, total); log(str): per-chunk lines;
    max_chunks: stop after that many new chunks (store left incomplete; for tests).
    Everything is validated, and the scheduler reached, before anything is written.
    Returns a summary dict (samples, invalid, throughput, store_bytes, ...).
    """
    if not isinstance(spec, DatasetSpec):
        spec = load_spec(spec)
    out = Path(out)
    _check_parallel(workers, scheduler)
    t0 = time.perf_counter()
    chunk = _prepare(spec, out, chunk_size, resume, workers or 1)
    S.remove_dead_leftovers(out)
    with _executor(workers, scheduler) as ex:
        creating = not out.exists()
        if creating or scheduler:
            ex.connect()                      # an unreachable scheduler leaves nothing behind
        if creating:
            S.create_store(spec, out, chunk)
        with S.locked(out):
            done, bad, pending = _audit(out, log)
            if bad and S.is_complete(out):
                S.mark_incomplete(out)
            for k in bad:
                S.drop_marker(out, k)
            todo = sorted(pending + list(bad))[:max_chunks]
            resumed = sum(r["stop"] - r["start"] for r in done.values())
            new, sim_wall = _run(out, spec, chunk, done, todo, ex, progress, log)
    wall = time.perf_counter() - t0
    n_new = sum(r["stop"] - r["start"] for r in new)
    return {"store": str(out), "complete": S.is_complete(out), "samples": spec.n_samples,
            "samples_written_now": n_new, "samples_resumed": resumed,
            "invalid": sum(len(r["invalid"]) for r in done.values()),
            "chunks": len(S.chunk_bounds(spec.n_samples, chunk)), "chunk_size": chunk,
            "chunks_recomputed": sorted(bad), "vmap_width": spec.vmap_width, "workers": workers or 0,
            "scheduler": scheduler, "wall_s": wall, "samples_per_s": n_new / wall if wall > 0 else 0.0,
            **_throughput(spec, new, sim_wall), "store_bytes": S.store_bytes(out),
            "gearjax_version": gearjax.__version__}


def verify(store, repair: bool = False, workers: Optional[int] = None, scheduler: Optional[str] = None,
           progress: Optional[Callable] = None, log: Optional[Callable] = None) -> dict:
    """Check every chunk of `store` (marker, file sizes, decoding, shape, checksums,
    NaN exactly where not valid). repair: recompute the chunks that fail or were never
    written, and finish the store. Returns a report with one entry per chunk."""
    store = Path(store)
    info = S.store_info(store)
    if info is None:
        raise ValueError(f"--verify {store}: not a gearjax dataset store")
    _check_parallel(workers, scheduler)
    spec = DatasetSpec.from_dict(info["spec"])
    chunk = int(info["chunk_size"])
    with contextlib.ExitStack() as stack:
        if repair:
            if not os.access(store, os.W_OK):
                raise ValueError(f"--verify {store}: store is not writable (needed by --repair)")
            stack.enter_context(S.locked(store, "--verify"))
        good, bad, pending = _audit(store, log)
        repaired = []
        if repair and (bad or pending):
            ex = stack.enter_context(_executor(workers, scheduler))
            if S.is_complete(store):
                S.mark_incomplete(store)
            for k in bad:
                S.drop_marker(store, k)
            new, _ = _run(store, spec, chunk, dict(good), sorted(pending + list(bad)), ex, progress, log)
            repaired = sorted(r["chunk"] for r in new)
    bounds = S.chunk_bounds(spec.n_samples, chunk)
    rows = [{"chunk": k, "start": a, "stop": b,
             "status": "ok" if k in good else ("failed" if k in bad else "missing"),
             "problem": bad.get(k, "not recorded (no marker)" if k in pending else None),
             "repaired": k in repaired} for k, (a, b) in enumerate(bounds)]
    return {"store": str(store), "chunks": len(bounds), "ok": len(good), "failed": sorted(bad),
            "missing": pending, "repaired": repaired, "complete": S.is_complete(store), "per_chunk": rows}
