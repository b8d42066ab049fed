"""`loli sweep STUDY --out DIR`: damper files × roads × speeds × vehicles through the packed
quarter_car.fmu on Dask, one row a run, resumable.

The study file (TOML or JSON) names the factors and the design; every run is a point of it with
a stable id (a hash of its factor values), so a sweep stopped by Ctrl-C and started again computes
only the runs whose id has no row yet. Runs are batched into tasks of about a second; each worker
unzips the FMU once and keeps one instance, reset between runs. A batch's rows are written
atomically as a Parquet part; the table, its CSV copy, the conflict diagram and the summary are
made from all parts at the end. A run whose FMU call fails is a row with status = error and the
FMU's message."""
import argparse
import hashlib
import itertools
import json
import math
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

FIGURES = ["comfort_wk_rms", "tyre_load_dyn_rms", "tyre_liftoff_fraction", "travel_rms", "travel_max", "damper_power_mean"]
ROAD_CLASSES = "ABCDEFGH"
VEHICLE_KEYS = ["m1", "m2", "k1", "k2"]


class StudyError(Exception):
    pass


def load_study(path: Path) -> dict:
    text = path.read_text()
    try:
        if path.suffix == ".toml":
            import tomllib
            study = tomllib.loads(text)
        else:
            study = json.loads(text)
    except Exception as e:  # noqa: BLE001 - the parser's own message, with the file
        raise StudyError(f"{path}: not a valid {'TOML' if path.suffix == '.toml' else 'JSON'} study file: {e}") from e
    for key in ["dampers", "roads", "speeds_kmh"]:
        if key not in study:
            raise StudyError(f"{path}: the study names no '{key}' (expected: dampers, roads, speeds_kmh; optional: vehicles, "
                             "duration, metrics_start, design)")
    return study


def expand(study: dict, base: Path) -> list:
    """Every run of the study: a dict of its factor values and its id."""
    dampers = [str((base / d).resolve()) for d in study["dampers"]]
    for d in dampers:
        if not Path(d).is_file():
            raise StudyError(f"study: damper file {d} does not exist")
    roads = []
    for r in study["roads"]:
        cls = r["class"] if isinstance(r, dict) else r
        if cls not in ROAD_CLASSES:
            raise StudyError(f"study: road class {cls!r} is not one of {', '.join(ROAD_CLASSES)}")
        for seed in (r.get("seeds", [1]) if isinstance(r, dict) else [1]):
            roads.append((cls, int(seed)))
    vehicles = study.get("vehicles", [{"name": "default"}])
    duration = float(study.get("duration", 20.0))
    metrics_start = float(study.get("metrics_start", 2.0))
    if not (0.0 <= metrics_start < duration):
        raise StudyError(f"study: metrics_start = {metrics_start} s must lie in [0, duration = {duration} s): the figures need a window")
    design = study.get("design", {"kind": "full"})
    kind = design.get("kind", "full")
    if kind == "full":
        speeds = [float(s) for s in study["speeds_kmh"]]
        points = [dict(speed_kmh=s, **{k: v[k] for k in VEHICLE_KEYS if k in v}, vehicle=v.get("name", f"vehicle{i}"))
                  for s in speeds for i, v in enumerate(vehicles)]
    elif kind in ("lhs", "sobol"):
        # quasi-random points over ranges: speed_kmh and any of m1, m2, k1, k2
        from scipy.stats import qmc
        ranges = design.get("ranges", {"speed_kmh": [min(study["speeds_kmh"]), max(study["speeds_kmh"])]})
        names = list(ranges)
        lo, hi = [ranges[n][0] for n in names], [ranges[n][1] for n in names]
        n = int(design.get("n", 16))
        sampler = qmc.LatinHypercube(d=len(names), seed=design.get("seed", 0)) if kind == "lhs" else \
            qmc.Sobol(d=len(names), scramble=True, seed=design.get("seed", 0))
        unit = sampler.random(n)
        points = [dict(zip(names, qmc.scale(u[None, :], lo, hi)[0].tolist()), vehicle=f"{kind}{i}") for i, u in enumerate(unit)]
    else:
        raise StudyError(f"study: design kind {kind!r} is not full, lhs or sobol")
    runs = []
    for damper, (cls, seed), p in itertools.product(dampers, roads, points):
        run = {"damper": damper, "damper_name": Path(damper).stem, "road_class": cls, "road_seed": seed,
               "duration": duration, "metrics_start": metrics_start, **p}
        key = json.dumps({k: run[k] for k in sorted(run)}, sort_keys=True)
        run["run_id"] = hashlib.sha1(key.encode()).hexdigest()[:16]
        runs.append(run)
    return runs


# --- the worker side: one unzipped FMU and one instance per worker process ---------------

def _cache() -> dict:
    """This worker process's FMUs. On the worker object, not in a module global: the task
    functions travel by value (this file runs as a script), and a global would start empty
    with every task."""
    try:
        from dask.distributed import get_worker
        w = get_worker()
    except (ImportError, ValueError):
        w = sys.modules[__name__]
    if not hasattr(w, "loli_fmus"):
        w.loli_fmus = {"created": 0}
    return w.loli_fmus


def _instance(fmu_path: str):
    _WORKER = _cache()
    if fmu_path not in _WORKER:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description(fmu_path)
        unzipped = extract(fmu_path, unzipdir=tempfile.mkdtemp(prefix="loli-sweep-"))
        messages = []

        def logger(component, name, status, category, message):
            messages.append(message.decode(errors="replace"))

        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="sweep")
        callbacks = fmi2CallbackFunctions()
        cb_logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.logger = cb_logger
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:  # fmpy formats the FMU's printf-style messages in a native proxy
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(callbacks)
        except Exception:  # noqa: BLE001
            pass
        fmu.instantiate(callbacks=callbacks, loggingOn=True)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        _WORKER[fmu_path] = (fmu, vr, messages, md.guid, (callbacks, cb_logger), None)
        _WORKER["created"] += 1
    return _WORKER[fmu_path]


def _warm(fmu_path: str) -> None:
    _instance(fmu_path)


def run_batch(fmu_path: str, batch: list) -> list:
    fmu, vr, messages, guid, _, _ = _instance(fmu_path)
    rows = []
    for run in batch:
        t0 = time.perf_counter()
        messages.clear()
        row = {**run, "status": "ok", "message": "", "fmu_guid": guid}
        try:
            fmu.reset()
            fmu.setupExperiment(startTime=0.0)
            fmu.setString([vr["parameterFile"]], [run["damper"]])
            fmu.setInteger([vr["road"], vr["road_class"], vr["road_seed"]], [2, ROAD_CLASSES.index(run["road_class"]) + 1, run["road_seed"]])
            reals = {"vehicle_speed": run["speed_kmh"] / 3.6, "metrics_start": run["metrics_start"]}
            reals.update({k: run[k] for k in VEHICLE_KEYS if run.get(k) is not None})
            fmu.setReal([vr[k] for k in reals], list(reals.values()))
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            fmu.doStep(0.0, run["duration"])
            for f, x in zip(FIGURES, fmu.getReal([vr[f] for f in FIGURES])):
                row[f] = x
            row["damper_fingerprint"] = fmu.getInteger([vr["damper_fingerprint"]])[0]
        except Exception as e:  # noqa: BLE001 - any FMU failure is this run's row, never the sweep's end
            row["status"] = "error"
            row["message"] = "; ".join(messages) or str(e)
            for f in FIGURES:
                row.setdefault(f, math.nan)
            row.setdefault("damper_fingerprint", -1)
        row["seconds"] = time.perf_counter() - t0
        row["worker_pid"] = os.getpid()
        row["fmu_instances"] = _cache()["created"]  # FMU instances this worker process made so far
        rows.append(row)
    return rows


# --- the client side ----------------------------------------------------------------------

COLUMNS = ["run_id", "damper_name", "damper", "road_class", "road_seed", "speed_kmh", "vehicle", "m1", "m2", "k1", "k2",
           "duration", "metrics_start", *FIGURES, "status", "message", "seconds", "damper_fingerprint", "fmu_guid", "worker_pid",
    "fmu_instances"]


def write_parquet_atomic(rows: list, path: Path):
    import pyarrow as pa
    import pyarrow.parquet as pq
    table = pa.table({c: [r.get(c) for r in rows] for c in COLUMNS})
    tmp = path.with_suffix(".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def read_parts(parts: Path) -> list:
    import pyarrow.parquet as pq
    rows = []
    for p in sorted(parts.glob("batch-*.parquet")):
        rows.extend(pq.read_table(p).to_pylist())
    return rows


def progress(done: int, total: int, t0: float, skipped: int):
    rate = (done - skipped) / max(time.time() - t0, 1e-9)
    left = (total - done) / rate if rate > 0 else float("inf")
    bar = "#" * int(30 * done / max(total, 1))
    sys.stderr.write(f"\rsweep [{bar:<30}] {done}/{total} runs, {rate:.1f} runs/s, {left:.0f} s left ")
    sys.stderr.flush()


def pareto(points):
    """The non-dominated points (both figures smaller is better), sorted by the first."""
    front = []
    for p in sorted(points):
        if not front or p[1] < front[-1][1]:
            front.append(p)
    return front


def conflict_diagram(rows: list, path: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ok = [r for r in rows if r["status"] == "ok"]
    fig, ax = plt.subplots(figsize=(8, 6))
    markers = dict(zip(ROAD_CLASSES, "osD^vP*X"))
    dampers = sorted({r["damper_name"] for r in ok})
    colors = dict(zip(dampers, plt.rcParams["axes.prop_cycle"].by_key()["color"] * 4))
    for (d, cls, veh, seed) in sorted({(r["damper_name"], r["road_class"], r["vehicle"], r["road_seed"]) for r in ok}):
        pts = sorted((r["speed_kmh"], r["tyre_load_dyn_rms"], r["comfort_wk_rms"]) for r in ok
                     if (r["damper_name"], r["road_class"], r["vehicle"], r["road_seed"]) == (d, cls, veh, seed))
        ax.plot([p[1] for p in pts], [p[2] for p in pts], "-", marker=markers[cls], color=colors[d], lw=1, ms=4,
                label=f"{d}" if (cls, veh, seed) == min((r["road_class"], r["vehicle"], r["road_seed"]) for r in ok) else None)
    # each road class's Pareto front: in every condition (class, seed, speed, vehicle) the dampers
    # that no other damper beats in both figures, ringed; the fronts drawn per class and speed
    first = True
    for cond in sorted({(r["road_class"], r["road_seed"], r["speed_kmh"], r["vehicle"]) for r in ok}):
        here = [(r["tyre_load_dyn_rms"], r["comfort_wk_rms"]) for r in ok
                if (r["road_class"], r["road_seed"], r["speed_kmh"], r["vehicle"]) == cond]
        front = pareto(here)
        ax.plot([p[0] for p in front], [p[1] for p in front], "k:", lw=0.6)
        ax.plot([p[0] for p in front], [p[1] for p in front], "o", mfc="none", mec="k", ms=8,
                label="Pareto front of its road, speed and load" if first else None)
        first = False
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("road holding: dynamic tyre load RMS / static load")
    ax.set_ylabel("comfort: ISO 2631-1 W_k RMS of body acceleration [m/s²]")
    ax.set_title("Conflict diagram: one curve per damper, road and load across speeds\n(markers: road class A o, B s, C D, D ^)", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)


def summary(rows: list, path: Path, seconds: float, workers: int):
    ok = [r for r in rows if r["status"] == "ok"]
    errors = [r for r in rows if r["status"] != "ok"]
    conditions = sorted({(r["road_class"], r["road_seed"], r["speed_kmh"], r["vehicle"]) for r in ok})
    dampers = sorted({r["damper_name"] for r in ok})
    # each figure relative to the best damper in the same condition, averaged: 1 is best everywhere
    score = {d: {"comfort": [], "holding": []} for d in dampers}
    for c in conditions:
        here = [r for r in ok if (r["road_class"], r["road_seed"], r["speed_kmh"], r["vehicle"]) == c]
        best_c = min(r["comfort_wk_rms"] for r in here)
        best_h = min(r["tyre_load_dyn_rms"] for r in here)
        if not (best_c > 0 and best_h > 0):
            continue
        for r in here:
            score[r["damper_name"]]["comfort"].append(r["comfort_wk_rms"] / best_c)
            score[r["damper_name"]]["holding"].append(r["tyre_load_dyn_rms"] / best_h)
    mean = lambda x: sum(x) / len(x) if x else math.nan  # noqa: E731
    ranked = sorted(dampers, key=lambda d: mean(score[d]["comfort"]) + mean(score[d]["holding"]))
    L = ["# Damper sweep", "",
         f"{len(rows)} runs ({len(ok)} ok, {len(errors)} errors) over {len(conditions)} conditions "
         f"(road class × seed × speed × vehicle), {seconds:.1f} s on {workers} Dask workers.", "",
         "Ranking: each damper's comfort and road holding relative to the best damper in the same condition, "
         "averaged over the conditions (1.00 = the best everywhere; lower is better).", "",
         "| rank | damper | comfort (rel.) | road holding (rel.) | mean comfort W_k RMS [m/s²] | mean tyre load RMS | lift-off runs |",
         "|---|---|---|---|---|---|---|"]
    for i, d in enumerate(ranked, 1):
        mine = [r for r in ok if r["damper_name"] == d]
        L.append(f"| {i} | {d} | {mean(score[d]['comfort']):.3f} | {mean(score[d]['holding']):.3f} | "
                 f"{mean([r['comfort_wk_rms'] for r in mine]):.3f} | {mean([r['tyre_load_dyn_rms'] for r in mine]):.3f} | "
                 f"{sum(r['tyre_liftoff_fraction'] > 0 for r in mine)} |")
    if errors:
        L += ["", "Runs that failed (status = error):", ""]
        L += [f"- `{r['run_id']}` {r['damper_name']}, class {r['road_class']}, {r['speed_kmh']:g} km/h: {r['message']}"
              for r in errors[:20]]
    L += ["", "![conflict diagram](conflict.png)", ""]
    tmp = path.with_suffix(".tmp")
    tmp.write_text("\n".join(L))
    os.replace(tmp, path)


def bench(study: dict, base: Path, fmu: str, n_runs: int, duration: float, out: Path) -> dict:
    """The sweep's cost against the bare FMU computation of the same runs, and its scaling from 1
    to 2 workers: the study's points with more seeds until there are `n_runs`, `duration` s each."""
    from dask.distributed import Client, LocalCluster
    s = dict(study, duration=duration, metrics_start=min(float(study.get("metrics_start", 2.0)), 0.5 * duration))
    runs = []
    seed = 1
    while len(runs) < n_runs:
        s["roads"] = [{"class": (r["class"] if isinstance(r, dict) else r), "seeds": [seed]} for r in study["roads"]]
        runs += expand(s, base)
        seed += 1
    runs = runs[:n_runs]
    per_run = 0.05 + 0.05 * duration
    size = max(1, int(1.0 / per_run))
    batches = [runs[i:i + size] for i in range(0, len(runs), size)]
    # bare: the same runs in this process, one FMU instance, no scheduler and no files
    _instance(fmu)
    t0 = time.perf_counter()
    for b in batches:
        run_batch(fmu, b)
    bare = time.perf_counter() - t0
    result = {"runs": len(runs), "duration": duration, "batch": size, "bare_seconds": bare, "workers": {}}
    for n in [1, 2]:
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, Client(cluster) as client:
            client.run(_warm, fmu)  # the one-off unzip and instantiation, before the clock
            t0 = time.perf_counter()
            rows = [r for f in [client.submit(run_batch, fmu, b, pure=False) for b in batches] for r in f.result()]
            parts = out / f"bench-{n}"
            parts.mkdir(parents=True, exist_ok=True)
            write_parquet_atomic(rows, parts / "batch-00000.parquet")
            wall = time.perf_counter() - t0
        result["workers"][n] = {"seconds": wall, "runs_per_second": len(runs) / wall}
    result["overhead_1_worker"] = result["workers"][1]["seconds"] / bare - 1.0
    result["speedup_2_workers"] = result["workers"][2]["runs_per_second"] / result["workers"][1]["runs_per_second"]
    return result


def main(argv=None):
    ap = argparse.ArgumentParser(prog="loli sweep", description=__doc__.splitlines()[0])
    ap.add_argument("study", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--fmu", type=Path, help="quarter_car.fmu (default: the study's `fmu`, or out/fmu/quarter_car.fmu)")
    ap.add_argument("--scheduler", help="an existing Dask cluster, tcp://HOST:8786 (default: a local cluster on this machine's cores)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--batch-seconds", type=float, default=1.0, help="aim of a task's length [s]")
    ap.add_argument("--bench", type=int, metavar="RUNS",
                    help="benchmark instead: RUNS runs of the study's points (more seeds as needed), bare against 1 and 2 workers")
    ap.add_argument("--bench-duration", type=float, default=1.0, help="simulated seconds of a benchmark run")
    a = ap.parse_args(argv)
    try:
        study = load_study(a.study)
        runs = expand(study, a.study.parent)
    except (StudyError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    fmu = a.fmu or (a.study.parent / study["fmu"] if "fmu" in study else Path("out/fmu/quarter_car.fmu"))
    if not Path(fmu).is_file():
        print(f"error: {fmu}: no quarter_car.fmu (`loli pack` writes it; or give --fmu)", file=sys.stderr)
        return 2
    fmu = str(Path(fmu).resolve())
    out = a.out
    if a.bench:
        out.mkdir(parents=True, exist_ok=True)
        b = bench(study, a.study.parent, fmu, a.bench, a.bench_duration, out)
        (out / "bench.json").write_text(json.dumps(b, indent=2))
        print(f"sweep bench: {b['runs']} runs of {b['duration']:g} s in tasks of {b['batch']}: bare {b['bare_seconds']:.2f} s, "
              f"1 worker {b['workers'][1]['seconds']:.2f} s ({b['workers'][1]['runs_per_second']:.1f} runs/s, overhead "
              f"{100 * b['overhead_1_worker']:.1f} %), 2 workers {b['workers'][2]['seconds']:.2f} s "
              f"({b['workers'][2]['runs_per_second']:.1f} runs/s, {b['speedup_2_workers']:.2f}x)")
        return 0
    parts = out / "parts"
    parts.mkdir(parents=True, exist_ok=True)
    done_ids = {r["run_id"] for r in read_parts(parts)}
    todo = [r for r in runs if r["run_id"] not in done_ids]
    skipped = len(runs) - len(todo)
    if skipped:
        print(f"sweep: {skipped} of {len(runs)} runs already done in {parts}; {len(todo)} to go", file=sys.stderr)
    # a task of about batch_seconds: a run on the built-in ISO road costs about 50 ms per
    # simulated second on one core here, and 50 ms to set up
    per_run = 0.05 + 0.05 * float(study.get("duration", 20.0))
    size = max(1, int(a.batch_seconds / per_run))
    batches = [todo[i:i + size] for i in range(0, len(todo), size)]
    next_part = max([int(p.stem.split("-")[1]) for p in parts.glob("batch-*.parquet")], default=-1) + 1
    t0 = time.time()
    from dask.distributed import Client, LocalCluster, wait
    # Ctrl-C only asks to stop: the loop below looks at it between tasks. Raised as an
    # exception wherever the main thread happens to be, it can land inside Dask's own code,
    # which may take it (seen once in a loaded CI run: the sweep ran on to the end).
    stop = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: stop.set())
    cluster = None
    if a.scheduler:
        client = Client(a.scheduler)
    else:
        cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    workers = len(client.scheduler_info()["workers"])
    done = skipped
    progress(done, len(runs), t0, skipped)
    try:
        pending = [client.submit(run_batch, fmu, b, pure=False) for b in batches]
        while pending and not stop.is_set():
            try:
                ready, left = wait(pending, timeout=0.25, return_when="FIRST_COMPLETED")
            except TimeoutError:
                continue
            # in submission order, as they finished together
            now = [f for f in pending if f in ready]
            pending = [f for f in pending if f in left]
            for fut in now:
                # A task whose worker dies after it finished (a Ctrl-C to the process group
                # reaches the workers too) loses its result and is run again; with no worker
                # left, never: `result()` without a bound waited for it without end (seen in a
                # CI run). Once a stop is asked, such a task stays undone.
                rows = None
                while rows is None:
                    try:
                        rows = fut.result(timeout=1.0)
                    except TimeoutError:
                        if stop.is_set():
                            break
                if rows is None:
                    break
                write_parquet_atomic(rows, parts / f"batch-{next_part:05d}.parquet")
                next_part += 1
                done += len(rows)
                progress(done, len(runs), t0, skipped)
        if stop.is_set():
            print(f"\nsweep: stopped; {done} of {len(runs)} runs are in {parts}, run the same command again to finish", file=sys.stderr)
            return 130
    finally:
        signal.signal(signal.SIGINT, previous)
        # Bounded: a Ctrl-C to the whole process group reaches the workers too, and a close
        # that waits for them without end kept a stopped sweep alive (seen once in a CI run).
        for close in [client.close] + ([cluster.close] if cluster is not None else []):
            try:
                close(timeout=30)
            except TimeoutError as e:
                print(f"sweep: the Dask cluster did not close within 30 s ({e!r}); its parts are kept", file=sys.stderr)
    sys.stderr.write("\n")
    rows = [r for r in read_parts(parts) if r["run_id"] in {x["run_id"] for x in runs}]
    write_parquet_atomic(rows, out / "results.parquet")
    import csv
    tmp = out / "results.csv.tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows({c: r.get(c) for c in COLUMNS} for r in rows)
    os.replace(tmp, out / "results.csv")
    conflict_diagram(rows, out / "conflict.png")
    summary(rows, out / "summary.md", time.time() - t0, workers)
    n_err = sum(r["status"] != "ok" for r in rows)
    print(f"sweep: {len(rows)} runs ({n_err} errors) -> {out / 'results.parquet'}, results.csv, conflict.png, summary.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
