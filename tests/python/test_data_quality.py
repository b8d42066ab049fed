"""The data-quality screen through the CLI: each fault injected into a rig record is flagged
where it was put and left out of fitting; a clean record gives an empty list. On three rig
families, so that the screen's rules (ratios to what the record shows) are not the default rig's."""
import csv
import json
import subprocess

import numpy as np
import pytest

from conftest import LOLI


# (name, `loli rig` options, sampling rate): the default rig; a soft top mount with a linear valve
# and twice the noise; a stiff mount sampled at 2 kHz with ten times less length noise
FAMILIES = [
    ("default", [], 1000.0),
    ("soft", ["--k-series", "3e5", "--valve-linear", "3000", "--noise-length", "20e-6", "--noise-force", "10"], 1000.0),
    ("stiff-2kHz", ["--k-series", "3e6", "--fs", "2000", "--noise-length", "1e-6", "--noise-force", "2"], 2000.0),
]


def rig(tmp_path, seed=2, duration=20.0, family=()):
    out = tmp_path / "rig.csv"
    subprocess.run([str(LOLI), "rig", "--excitation", "random", "--duration", str(duration), "--seed", str(seed), "-o", str(out),
                    *family], check=True, capture_output=True)
    with open(out) as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def write(path, header, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return path


def train(path, tmp_path, *extra):
    j = tmp_path / "train.json"
    r = subprocess.run([str(LOLI), "train", "--data", str(path), "--inputs", "v,a", "--models", "8", "-o", str(tmp_path / "d.json"),
                        "--json", str(j), *extra], capture_output=True, text=True)
    return r, (json.loads(j.read_text()) if r.returncode == 0 else None)


@pytest.mark.parametrize("family", FAMILIES, ids=[f[0] for f in FAMILIES])
def test_a_clean_rig_record_gives_an_empty_list(tmp_path, family):
    header, rows = rig(tmp_path, family=family[1])
    r, j = train(write(tmp_path / "clean.csv", header, rows), tmp_path)
    assert r.returncode == 0, r.stderr
    assert j["data_quality"] == [] and j["data_quality_excluded"] == 0
    assert "data quality" not in r.stderr


def inject_clip(header, rows, fs=1000.0):
    k = header.index("force_N")
    top = 0.6 * max(float(x[k]) for x in rows)
    for x in rows:
        x[k] = repr(min(float(x[k]), top))


def inject_stuck(header, rows, fs=1000.0):
    k = header.index("length_m")
    a, b = int(9.0 * fs), int(9.4 * fs)
    for x in rows[a:b]:
        x[k] = rows[a][k]


def inject_gap(header, rows, fs=1000.0):
    k = header.index("time_s")
    for x in rows[int(12.0 * fs):]:
        x[k] = repr(float(x[k]) + 0.25)


def inject_duplicate(header, rows, fs=1000.0):
    rows.insert(int(12.0 * fs), list(rows[int(12.0 * fs)]))


def inject_backward(header, rows, fs=1000.0):
    k = header.index("time_s")
    i = int(12.0 * fs)
    rows[i][k], rows[i + 1][k] = rows[i + 1][k], rows[i][k]


def inject_spike(header, rows, fs=1000.0):
    k = header.index("force_N")
    i = int(15.0 * fs)
    rows[i][k] = repr(float(rows[i][k]) + 3000.0)


def inject_jump(header, rows, fs=1000.0):
    # the length sensor's zero jumps by 3 mm at 11 s and back at 11.8 s
    k = header.index("length_m")
    for x in rows[int(11.0 * fs):int(11.8 * fs)]:
        x[k] = repr(float(x[k]) + 0.003)


def inject_nan(header, rows, fs=1000.0):
    rows[int(7.0 * fs)][header.index("force_N")] = "NaN"
    rows[int(7.0 * fs) + 1][header.index("length_m")] = ""


@pytest.mark.parametrize("kind, column, inject, t_near", [
    ("clipped", "force_N", inject_clip, None),
    ("stuck", "length_m", inject_stuck, 9.0),
    ("gap", "time_s", inject_gap, 12.0),
    ("duplicate_time", "time_s", inject_duplicate, 12.0),
    ("non_monotonic_time", "time_s", inject_backward, 12.0),
    ("outlier", "force_N", inject_spike, 15.0),
    ("gap", "force_N", inject_nan, 7.0),
    ("jump", "length_m", inject_jump, 11.0),
])
@pytest.mark.parametrize("family", FAMILIES, ids=[f[0] for f in FAMILIES])
def test_each_fault_is_flagged_and_left_out(tmp_path, kind, column, inject, t_near, family):
    header, rows = rig(tmp_path, family=family[1])
    inject(header, rows, family[2])
    path = write(tmp_path / "faulty.csv", header, rows)
    r, j = train(path, tmp_path)
    assert r.returncode == 0, r.stderr
    hits = [f for f in j["data_quality"] if f["kind"] == kind and f["column"] == column]
    assert hits, j["data_quality"]
    if t_near is not None:
        assert any(abs(f["t_start"] - t_near) < 0.05 for f in hits), hits
    assert 0 < j["data_quality_excluded"] < 0.5 * len(rows)
    assert "left out" in r.stderr and kind in r.stderr
    # --keep-all reports the same flags and leaves nothing out
    r2, j2 = train(path, tmp_path, "--keep-all")
    assert r2.returncode == 0, r2.stderr
    assert j2["data_quality"] == j["data_quality"] and j2["data_quality_excluded"] == 0


def test_the_screen_helps_a_fit_on_a_record_with_a_stuck_sensor(tmp_path):
    header, rows = rig(tmp_path)
    # the last 15 %: the displacement sensor is stuck while the force goes on, as on a faulty MR record
    k = header.index("length_m")
    start = int(0.85 * len(rows))
    for x in rows[start:]:
        x[k] = rows[start][k]
    path = write(tmp_path / "stuck.csv", header, rows)
    _, screened = train(path, tmp_path)
    _, kept = train(path, tmp_path, "--keep-all")
    assert any(f["kind"] == "stuck" for f in screened["data_quality"])
    assert screened["nrmse_train"] < 0.8 * kept["nrmse_train"], (screened["nrmse_train"], kept["nrmse_train"])


def test_too_little_data_left_is_an_error_that_names_the_flags(tmp_path):
    header, rows = rig(tmp_path, duration=4.0)
    k = header.index("length_m")
    for x in rows[300:]:
        x[k] = rows[300][k]
    r, _ = train(write(tmp_path / "bad.csv", header, rows), tmp_path)
    assert r.returncode != 0
    assert "too few to fit" in r.stderr and "stuck in length_m" in r.stderr and "--keep-all" in r.stderr, r.stderr


def test_the_loop_reports_the_screen(tmp_path):
    header, rows = rig(tmp_path, seed=3, duration=20.0)
    inject_spike(header, rows)
    path = write(tmp_path / "spike.csv", header, rows)
    j = tmp_path / "loop.json"
    r = subprocess.run([str(LOLI), "loop", "--data", str(path), "--models", "8", "--json", str(j), "--report", str(tmp_path / "rep")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = json.loads(j.read_text())
    assert [f["kind"] for f in out["data_quality"]] == ["outlier"] and out["data_quality_excluded"] > 0
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "## Data quality" in md and "| outlier | force_N |" in md


def test_eval_reports_the_nrmse_per_clean_segment(tmp_path):
    header, rows = rig(tmp_path)
    clean = write(tmp_path / "clean.csv", header, [list(r) for r in rows])
    r, _ = train(clean, tmp_path)
    assert r.returncode == 0, r.stderr
    inject_spike(header, rows)
    k = header.index("length_m")
    for x in rows[9000:9400]:
        x[k] = rows[9000][k]
    faulty = write(tmp_path / "faulty.csv", header, rows)
    j = tmp_path / "eval.json"
    e = subprocess.run([str(LOLI), "eval", "--params", str(tmp_path / "d.json"), "--data", str(faulty), "--json", str(j)],
                       capture_output=True, text=True)
    assert e.returncode == 0, e.stderr
    out = json.loads(j.read_text())
    assert {f["kind"] for f in out["data_quality"]} == {"outlier", "stuck"}
    segs = out["segments"]
    assert len(segs) == 3, segs  # the stuck stretch and the spike cut the record in three
    assert sum(s["samples"] for s in segs) < out["samples"]
    # the faults make the overall figure worse than any clean stretch
    assert out["nrmse"] > out["nrmse_clean"] and all(s["nrmse"] < out["nrmse"] for s in segs)
    assert segs[0]["t_end"] < 9.0 < segs[1]["t_start"] and segs[1]["t_end"] < 15.0 < segs[2]["t_start"]
