"""`loli sweep`: the example study through quarter_car.fmu on Dask (rows, figures, conflict
diagram, ranking), resumed after a partial run, a failing run as a row, a quasi-random design,
an existing Dask cluster, and a bad study file."""
import re
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from conftest import LOLI, ROOT

pa = pytest.importorskip("pyarrow.parquet", reason="needs pyarrow (requirements.txt)")
pytest.importorskip("dask.distributed", reason="needs dask[distributed] (requirements.txt)")


def write_study(path: Path, study: dict):
    """A study as TOML (the few shapes the example uses)."""
    def val(v):
        if isinstance(v, str):
            return '"' + v + '"'
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        return repr(v)
    lines = [f"{k} = {val(v)}" for k, v in study.items() if k != "design"]
    if "design" in study:
        lines += ["[design]"] + [f"{k} = {val(v)}" for k, v in study["design"].items()]
    path.write_text("\n".join(lines) + "\n")


def example(tmp_path: Path, duration: float) -> Path:
    """The shipped example study, its files by absolute path; runs of `duration` seconds (the
    built-in ISO road's 200 sines cost about 30 ms per simulated second, so the example's 10 s
    runs take 50 s on two cores: the test runs the same 96 points for 2 s each, counted from 0.5 s)."""
    study = tomllib.loads((ROOT / "examples/sweep.toml").read_text())
    study["dampers"] = [str((ROOT / "examples" / d).resolve()) for d in study["dampers"]]
    study.pop("fmu")
    study["duration"] = duration
    study["metrics_start"] = 0.5
    path = tmp_path / "study.toml"
    write_study(path, study)
    return path


def sweep(study: Path, out: Path, fmu: str, *extra):
    return subprocess.run([str(LOLI), "sweep", str(study), "--out", str(out), "--fmu", fmu, *extra],
                          capture_output=True, text=True, timeout=900)


def test_the_example_study_runs_ranks_and_resumes(fmus, tmp_path):
    study = example(tmp_path, duration=2.0)
    out = tmp_path / "out"
    r = sweep(study, out, fmus["quarter_car"])
    assert r.returncode == 0, r.stderr[-3000:]
    assert "runs/s" in r.stderr and "s left" in r.stderr, "a progress bar with the rate and the time left"
    rows = pa.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 3 * 4 * 4 * 2 and all(x["status"] == "ok" for x in rows), [x["message"] for x in rows if x["status"] != "ok"]
    assert (out / "results.csv").read_text().count("\n") == len(rows) + 1
    guid = read_model_description(fmus["quarter_car"]).guid
    assert {x["fmu_guid"] for x in rows} == {guid}
    # one fingerprint per damper file, as the FMU reports it
    prints = {}
    for x in rows:
        prints.setdefault(x["damper_name"], set()).add(x["damper_fingerprint"])
    assert len(prints) == 3 and all(len(v) == 1 for v in prints.values()) and len({next(iter(v)) for v in prints.values()}) == 3
    # physics: the road velocity is white with a PSD ∝ speed and 4× per class, so a linear car's
    # RMS figures grow as √speed (30 → 130 km/h: 2.1×) and 2× per class (A → D: 8×); the
    # nonlinear dampers and 1.5 s windows blur that, but never below half of it
    fig = {(x["damper_name"], x["vehicle"], x["road_class"], x["speed_kmh"]): x for x in rows}
    for d in prints:
        for veh in ["loaded", "empty"]:
            for cls in "ABCD":
                assert fig[d, veh, cls, 130.0]["comfort_wk_rms"] > 1.05 * fig[d, veh, cls, 30.0]["comfort_wk_rms"], (d, veh, cls)
            for v in [30.0, 60.0, 90.0, 130.0]:
                for f in ["comfort_wk_rms", "tyre_load_dyn_rms", "travel_rms"]:
                    assert fig[d, veh, "D", v][f] > 4.0 * fig[d, veh, "A", v][f], (d, veh, v, f)
    speeds = [30.0, 60.0, 90.0, 130.0]
    mean_c = [np.mean([x["comfort_wk_rms"] for x in rows if x["speed_kmh"] == v]) for v in speeds]
    assert np.all(np.diff(mean_c) > 0), mean_c
    # the softer valve rides best, the harder holds the road best (the ranking says which is which)
    summary = (out / "summary.md").read_text()
    table = dict(re.findall(r"\| \d \| (\w+) \| ([0-9.]+) \|", summary))
    assert set(table) == {"soft", "damper", "hard"}
    assert float(table["soft"]) == pytest.approx(1.0, abs=0.02), summary
    assert (out / "conflict.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # run again: nothing to do; drop two batches: only their runs are computed again
    parts = sorted((out / "parts").glob("batch-*.parquet"))
    r2 = sweep(study, out, fmus["quarter_car"])
    assert r2.returncode == 0 and f"{len(rows)} of {len(rows)} runs already done" in r2.stderr, r2.stderr[-2000:]
    lost = sum(pa.read_table(p).num_rows for p in parts[:2])
    for p in parts[:2]:
        p.unlink()
    r3 = sweep(study, out, fmus["quarter_car"])
    assert r3.returncode == 0 and f"{len(rows) - lost} of {len(rows)} runs already done" in r3.stderr, r3.stderr[-2000:]
    assert f"; {lost} to go" in r3.stderr and 0 < lost < len(rows)
    again = pa.read_table(out / "results.parquet").to_pylist()
    key = lambda x: x["run_id"]  # noqa: E731
    assert [(x["run_id"], x["comfort_wk_rms"]) for x in sorted(again, key=key)] == \
        [(x["run_id"], x["comfort_wk_rms"]) for x in sorted(rows, key=key)], "the runs computed again give the same figures"


def test_a_failing_run_is_a_row_and_a_quasi_random_design_covers_its_ranges(fmus, tmp_path):
    study = {"dampers": [str(ROOT / "resources/damper.json")], "roads": [{"class": "C", "seeds": [1, 2]}],
             "speeds_kmh": [40, 120], "vehicles": [{"name": "x"}], "duration": 1.0, "metrics_start": 0.5,
             "design": {"kind": "lhs", "n": 5, "seed": 3, "ranges": {"speed_kmh": [40, 120], "m1": [0.5, 60.0]}}}
    path = tmp_path / "lhs.toml"
    write_study(path, study)
    out = tmp_path / "out"
    r = sweep(path, out, fmus["quarter_car"])
    assert r.returncode == 0, r.stderr[-3000:]
    rows = pa.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 5 * 2
    speeds = sorted({x["speed_kmh"] for x in rows})
    assert len(speeds) == 5 and 40 <= speeds[0] and speeds[-1] <= 120
    # a Latin hypercube puts one point in each fifth of each range
    assert sorted(int((s - 40) / 16) for s in speeds) == [0, 1, 2, 3, 4]
    # wheels too light for this damper are refused by the car: error rows with its message
    bad = [x for x in rows if x["status"] == "error"]
    good = [x for x in rows if x["status"] == "ok"]
    assert bad and good, [(x["m1"], x["status"]) for x in rows]
    assert all(x["m1"] < 17.0 for x in bad) and all(x["m1"] > 15.0 for x in good)
    assert all("ill-posed" in x["message"] and np.isnan(x["comfort_wk_rms"]) for x in bad), bad[0]["message"]
    assert "Runs that failed (status = error)" in (out / "summary.md").read_text()


def test_an_existing_dask_cluster_runs_the_same_study(fmus, tmp_path):
    from dask.distributed import LocalCluster
    study = {"dampers": [str(ROOT / "resources/damper.json")], "roads": ["B"], "speeds_kmh": [50, 100], "duration": 1.0,
             "metrics_start": 0.2}
    path = tmp_path / "s.json"
    import json
    path.write_text(json.dumps(study))
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        r = sweep(path, tmp_path / "remote", fmus["quarter_car"], "--scheduler", cluster.scheduler_address)
    assert r.returncode == 0, r.stderr[-3000:]
    local = sweep(path, tmp_path / "local", fmus["quarter_car"])
    a = pa.read_table(tmp_path / "remote/results.parquet").to_pylist()
    b = pa.read_table(tmp_path / "local/results.parquet").to_pylist()
    assert sorted((x["run_id"], x["comfort_wk_rms"]) for x in a) == sorted((x["run_id"], x["comfort_wk_rms"]) for x in b)
    assert local.returncode == 0 and "1 Dask workers" in (tmp_path / "remote/summary.md").read_text()


def test_a_bad_study_file_is_named_with_what_is_expected(fmus, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('dampers = ["nope.json"]\nroads = ["C"]\n')
    r = sweep(path, tmp_path / "o", fmus["quarter_car"])
    assert r.returncode != 0 and f"{path}: the study names no 'speeds_kmh'" in r.stderr, r.stderr
    path.write_text('dampers = ["nope.json"]\nroads = ["C"]\nspeeds_kmh = [50]\n')
    r = sweep(path, tmp_path / "o", fmus["quarter_car"])
    assert r.returncode != 0 and "nope.json does not exist" in r.stderr, r.stderr
    path.write_text('dampers = ["a.json"]\nroads = ["C"]\nspeeds_kmh = [50]\nduration = 1.0\nmetrics_start = 2.0\n')
    (tmp_path / "a.json").write_text((ROOT / "resources/damper.json").read_text())
    r = sweep(path, tmp_path / "o", fmus["quarter_car"])
    assert r.returncode != 0 and "metrics_start = 2.0 s must lie in [0, duration = 1.0 s)" in r.stderr, r.stderr
    path.write_text('dampers = [\n')
    r = sweep(path, tmp_path / "o", fmus["quarter_car"])
    assert r.returncode != 0 and "not a valid TOML study file" in r.stderr, r.stderr


def test_ctrl_c_stops_with_what_is_done_kept_and_the_next_run_finishes(fmus, tmp_path):
    import os
    import signal
    import time
    study = example(tmp_path, duration=2.0)
    out = tmp_path / "out"
    p = subprocess.Popen([str(LOLI), "sweep", str(study), "--out", str(out), "--fmu", fmus["quarter_car"]],
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 300
    while not list((out / "parts").glob("batch-*.parquet")) and time.time() < deadline and p.poll() is None:
        time.sleep(0.2)
    os.killpg(p.pid, signal.SIGINT)  # Ctrl-C: the whole foreground group
    err = p.communicate(timeout=300)[1]
    assert p.returncode != 0 and "stopped;" in err and "run the same command again" in err, err[-2000:]
    kept = sum(pa.read_table(q).num_rows for q in (out / "parts").glob("batch-*.parquet"))
    assert 0 < kept < 96 and not (out / "results.parquet").exists()
    r = sweep(study, out, fmus["quarter_car"])
    assert r.returncode == 0 and f"{kept} of 96 runs already done" in r.stderr, r.stderr[-2000:]
    assert pa.read_table(out / "results.parquet").num_rows == 96


def test_the_designs_expand_as_stated(tmp_path):
    import importlib.util
    spec = importlib.util.spec_from_file_location("sweep_engine", ROOT / "scripts/sweep.py")
    eng = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(eng)
    d = str(ROOT / "resources/damper.json")
    base = {"dampers": [d, d], "roads": [{"class": "A", "seeds": [1, 2]}, "C"], "speeds_kmh": [30, 60, 90],
            "vehicles": [{"name": "a", "m2": 300.0}, {"name": "b", "m2": 250.0}], "duration": 3.0, "metrics_start": 1.0}
    full = eng.expand(base, tmp_path)
    assert len(full) == 2 * 3 * 3 * 2 and len({r["run_id"] for r in full}) == 18, "one id per distinct point (the damper twice)"
    sob = eng.expand({**base, "design": {"kind": "sobol", "n": 8, "seed": 1, "ranges": {"speed_kmh": [30, 130], "k2": [1e4, 3e4]}}},
                     tmp_path)
    pts = {(r["speed_kmh"], r["k2"]) for r in sob}
    assert len(pts) == 8 and all(30 <= s <= 130 and 1e4 <= k <= 3e4 for s, k in pts)
    # a scrambled Sobol sequence of 8 puts one point in each eighth of each range
    assert sorted(int((s - 30) / 12.5) for s, _ in pts) == list(range(8))
    with pytest.raises(eng.StudyError, match="design kind 'grid' is not full, lhs or sobol"):
        eng.expand({**base, "design": {"kind": "grid"}}, tmp_path)
    with pytest.raises(eng.StudyError, match="road class 'Z'"):
        eng.expand({**base, "roads": ["Z"]}, tmp_path)


def test_a_real_dask_cluster_survives_a_lost_worker(fmus, tmp_path):
    """`dask scheduler` and two `dask worker` processes, as on a cluster: the table equals the
    local default's; a worker killed in the middle of a sweep loses nothing and duplicates
    nothing; each worker process made one FMU instance for all its runs."""
    import os
    import json
    import signal
    import sys
    import time
    dask_cli = Path(sys.executable).parent / "dask"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    # The scheduler picks its own port and writes its address once it listens: no port taken
    # meanwhile by another process, and no connection before it is up.
    info, log = tmp_path / "scheduler.json", tmp_path / "scheduler.log"
    log_file = log.open("w")
    procs = [subprocess.Popen([str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(info)],
                              stdout=subprocess.DEVNULL, stderr=log_file, env=env, start_new_session=True)]
    try:
        deadline, address = time.time() + 120, None
        while address is None and time.time() < deadline and procs[0].poll() is None:
            try:
                address = json.loads(info.read_text())["address"]
            except (FileNotFoundError, json.JSONDecodeError, KeyError):
                time.sleep(0.1)  # not up yet, or its file half written
        assert address, f"the dask scheduler did not start: {log.read_text()[-2000:]}"
        workers = [subprocess.Popen([str(dask_cli), "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True)
                   for _ in range(2)]
        procs += workers
        study = example(tmp_path, duration=2.0)
        from dask.distributed import Client
        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=60)
        # the whole study on the cluster, with one worker killed once the first batches are in
        out = tmp_path / "cluster"
        p = subprocess.Popen([str(LOLI), "sweep", str(study), "--out", str(out), "--fmu", fmus["quarter_car"],
                              "--scheduler", address], stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 300
        while len(list((out / "parts").glob("batch-*.parquet"))) < 2 and time.time() < deadline and p.poll() is None:
            time.sleep(0.2)
        os.killpg(workers[0].pid, signal.SIGKILL)
        err = p.communicate(timeout=600)[1]
        assert p.returncode == 0, err[-3000:]
        rows = pa.read_table(out / "results.parquet").to_pylist()
        parts = [x for q in (out / "parts").glob("batch-*.parquet") for x in pa.read_table(q).to_pylist()]
        assert len(rows) == 96 and len({x["run_id"] for x in rows}) == 96
        assert len(parts) == 96, "every run once in the parts too: a lost worker's batch is computed again, not twice"
        assert all(x["status"] == "ok" for x in rows)
        assert len({x["worker_pid"] for x in rows}) >= 2
        by_pid = {}
        for x in rows:
            by_pid.setdefault(x["worker_pid"], set()).add(x["fmu_instances"])
        assert all(v == {1} for v in by_pid.values()), by_pid
    finally:
        for q in procs:
            try:
                os.killpg(q.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        log_file.close()
    local = tmp_path / "local"
    r = sweep(study, local, fmus["quarter_car"])
    assert r.returncode == 0, r.stderr[-2000:]
    key = lambda x: x["run_id"]  # noqa: E731
    a = [(x["run_id"], x["comfort_wk_rms"], x["tyre_load_dyn_rms"]) for x in sorted(rows, key=key)]
    b = [(x["run_id"], x["comfort_wk_rms"], x["tyre_load_dyn_rms"])
         for x in sorted(pa.read_table(local / "results.parquet").to_pylist(), key=key)]
    assert a == b, "the same table as the local default"


def test_scaled_dampers_order_the_figures_and_an_ill_posed_one_is_error_rows(fmus, tmp_path):
    import json
    from test_robustness import narrow_damper
    d = json.loads((ROOT / "resources/damper.json").read_text())
    files = []
    for name, k in [("x1", 1.0), ("x2", 2.0)]:
        e = json.loads(json.dumps(d))
        for lm in e["local_models"]:
            lm["weights"] = [k * w for w in lm["weights"]]
        (tmp_path / f"{name}.json").write_text(json.dumps(e))
        files.append(str(tmp_path / f"{name}.json"))
    files.append(str(narrow_damper(tmp_path / "narrow.json")))
    study = {"dampers": files, "roads": ["C"], "speeds_kmh": [50, 100], "vehicles": [{"name": "std"}], "duration": 2.0,
             "metrics_start": 0.5}
    path = tmp_path / "s.toml"
    write_study(path, study)
    r = sweep(path, tmp_path / "out", fmus["quarter_car"])
    assert r.returncode == 0, r.stderr[-2000:]
    rows = pa.read_table(tmp_path / "out/results.parquet").to_pylist()
    fig = {(x["damper_name"], x["speed_kmh"]): x for x in rows}
    for v in [50.0, 100.0]:
        a, b = fig["x1", v], fig["x2", v]
        # twice the damping force passes more of the road to the body: a harsher ride at every speed
        # (the travel need not fall: this damper's force depends on the acceleration too, and
        # doubling that changes the effective masses)
        assert b["comfort_wk_rms"] > 1.2 * a["comfort_wk_rms"], (v, a["comfort_wk_rms"], b["comfort_wk_rms"])
        bad = fig["narrow", v]
        assert bad["status"] == "error" and "ill-posed for m1 = 40 kg, m2 = 300 kg" in bad["message"], bad["message"]
        assert np.isnan(bad["comfort_wk_rms"])
