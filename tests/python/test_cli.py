"""The CLI's errors are ones a user can act on: exit code 1 and a message naming the file, the line,
the column or the option."""
import json
import re
import resource
import signal
import subprocess

import pytest


def run(loli, *args):
    return subprocess.run([loli, *args], capture_output=True, text=True)


def test_missing_file_and_column_and_bad_option(loli, tmp_path):
    r = run(loli, "train", "--data", str(tmp_path / "nope.csv"), "-o", str(tmp_path / "p.json"))
    assert r.returncode == 1 and "nope.csv" in r.stderr and "cannot read" in r.stderr
    csv = tmp_path / "rig.csv"
    assert run(loli, "rig", "--excitation", "random", "--duration", "2", "-o", str(csv)).returncode == 0
    r = run(loli, "train", "--data", str(csv), "--force", "F", "-o", str(tmp_path / "p.json"))
    assert r.returncode == 1 and "no column 'F' for the force" in r.stderr and "--force" in r.stderr
    r = run(loli, "train", "--data", str(csv), "--inputs", "v,Y:lowpass(2ms)", "-o", str(tmp_path / "p.json"))
    assert r.returncode == 1 and "needs a column 'Y'" in r.stderr
    r = run(loli, "train", "--data", str(csv), "--models", "0", "-o", str(tmp_path / "p.json"))
    assert r.returncode == 1 and "max_models must be at least 1" in r.stderr
    r = run(loli, "rig", "--effects", "magic", "-o", str(tmp_path / "x.csv"))
    assert r.returncode == 1 and "unknown effect 'magic'" in r.stderr
    assert not (tmp_path / "p.json").exists(), "nothing written on error"


def test_a_torn_write_leaves_the_old_file_whole(loli, tmp_path):
    """A file-size limit makes the write fail after 64 KiB of a ~1 MB CSV: a writer that wrote in
    place would leave a torn file. The old contents must survive, with no temporary file left."""
    out = tmp_path / "x.csv"
    out.write_text("old contents")

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of death by signal
        resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))

    r = subprocess.run([loli, "rig", "--excitation", "random", "--duration", "20", "-o", str(out)],
                       capture_output=True, text=True, preexec_fn=limit)
    assert r.returncode == 1 and "x.csv" in r.stderr and "cannot write" in r.stderr, r.stderr
    assert out.read_text() == "old contents"
    assert [p.name for p in tmp_path.iterdir()] == ["x.csv"], "no temporary file left"
    # Without the limit the same command replaces the file whole.
    assert run(loli, "rig", "--excitation", "random", "--duration", "20", "-o", str(out)).returncode == 0
    assert out.read_text().startswith("time_s,length_m,force_N") and len(out.read_text().splitlines()) == 20_002


def test_nothing_is_written_when_the_input_is_bad(loli, tmp_path):
    csv = tmp_path / "rig.csv"
    assert run(loli, "rig", "--excitation", "random", "--duration", "3", "-o", str(csv)).returncode == 0
    out = tmp_path / "p.json"
    out.write_text("old contents")
    r = run(loli, "train", "--data", str(csv), "--inputs", "v,Y", "-o", str(out))
    assert r.returncode == 1 and out.read_text() == "old contents"


def test_train_summary_json_has_the_contract(loli, tmp_path):
    csv = tmp_path / "rig.csv"
    run(loli, "rig", "--excitation", "random", "--duration", "5", "-o", str(csv))
    r = run(loli, "train", "--data", str(csv), "--inputs", "v,a", "--models", "5", "-o", str(tmp_path / "p.json"),
            "--json", str(tmp_path / "s.json"))
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["inputs"] == ["v", "a"] and s["models"] == 5 and s["nrmse_validation"] is None
    assert 0 < s["nrmse_train"] < 0.2 and s["seconds"] > 0


def test_eval_gives_the_force_the_damper_fmu_gives(loli, fmus, tmp_path):
    """`loli eval` streams the features as the FMU does: its predicted force equals damper.fmu's
    through fmpy on the same inputs, and its NRMSE is that of those forces."""
    import numpy as np
    from fmpy import simulate_fmu

    csv = tmp_path / "rig.csv"
    assert run(loli, "rig", "--excitation", "random", "--duration", "3", "--seed", "9", "-o", str(csv)).returncode == 0
    out = tmp_path / "pred.csv"
    from conftest import DEFAULT_PARAMS

    r = run(loli, "eval", "--params", str(DEFAULT_PARAMS), "--data", str(csv), "--csv", str(out),
            "--json", str(tmp_path / "e.json"), "--plot", str(tmp_path / "plots"))
    assert r.returncode == 0, r.stderr
    e = json.loads((tmp_path / "e.json").read_text())
    d = np.genfromtxt(out, delimiter=",", names=True)
    assert e["samples"] == len(d) == 3001 and e["inputs"] == ["v", "a"]
    sig = np.array(list(zip(d["time_s"], d["v_m_per_s"], d["a_m_per_s2"])), dtype=[("time", float), ("v", float), ("a", float)])
    res = simulate_fmu(fmus["damper"], input=sig, stop_time=d["time_s"][-1], output_interval=1e-3, output=["F"])
    # fmpy records the outputs after each step, computed from the inputs set at its start: its
    # row k + 1 holds F at the inputs of sample k.
    assert res["F"][0] == pytest.approx(d["force_model_N"][0], rel=1e-12)
    np.testing.assert_allclose(res["F"][1:], d["force_model_N"][:-1], rtol=1e-12, atol=1e-9)
    F = d["force_N"]
    want = np.sqrt(np.mean((F - d["force_model_N"]) ** 2) / np.var(F))
    assert e["nrmse"] == pytest.approx(want, rel=1e-9) and e["nrmse"] < 0.2
    assert (tmp_path / "plots" / "force_time.png").stat().st_size > 1000
    assert (tmp_path / "plots" / "force_velocity.png").stat().st_size > 1000


def test_a_constant_force_is_refused_at_once_by_train_and_loop(loli, tmp_path):
    """Every fit's error is 0/0 on a force that never changes: the window scan used to spin with
    --json. Both subcommands must end quickly with an error naming the column."""
    csv = tmp_path / "rig.csv"
    assert run(loli, "rig", "--excitation", "random", "--duration", "5", "-o", str(csv)).returncode == 0
    lines = csv.read_text().splitlines()
    const = tmp_path / "const.csv"
    const.write_text("\n".join([lines[0]] + [",".join(l.split(",")[:2] + ["100"]) for l in lines[1:]]) + "\n")
    for args in (["train", "--data", str(const), "-o", str(tmp_path / "p.json"), "--json", str(tmp_path / "s.json")],
                 ["loop", "--data", str(const), "--json", str(tmp_path / "l.json"), "--report", str(tmp_path / "rep")]):
        r = subprocess.run([loli, *args], capture_output=True, text=True, timeout=60)
        assert r.returncode == 1 and "force column 'force_N' reads 100 N at every sample" in r.stderr, r.stderr
    assert not (tmp_path / "p.json").exists() and not (tmp_path / "l.json").exists()


def test_a_length_scale_that_overflows_and_an_alpha_beyond_one_are_refused(loli, tmp_path):
    """--length-scale 1e308 gave `eval` an NRMSE of NaN with rc 0 while `train` failed late;
    --alpha 2 let the loop accept two effects on an effect-free record."""
    csv = tmp_path / "rig.csv"
    assert run(loli, "rig", "--excitation", "random", "--duration", "5", "-o", str(csv)).returncode == 0
    assert run(loli, "train", "--data", str(csv), "-o", str(tmp_path / "p.json")).returncode == 0
    for args in (["train", "--data", str(csv), "-o", str(tmp_path / "q.json")],
                 ["eval", "--params", str(tmp_path / "p.json"), "--data", str(csv)],
                 ["loop", "--data", str(csv), "--json", str(tmp_path / "l.json"), "--report", str(tmp_path / "rep")]):
        r = subprocess.run([loli, *args, "--length-scale", "1e308"], capture_output=True, text=True, timeout=60)
        assert r.returncode == 1 and "velocity and acceleration overflow" in r.stderr and "--length-scale" in r.stderr, (args, r.stderr)
    r = subprocess.run([loli, "loop", "--data", str(csv), "--alpha", "2", "--json", str(tmp_path / "l.json"), "--report",
                        str(tmp_path / "rep")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "--alpha 2 must be a significance level in (0, 1)" in r.stderr, r.stderr
    assert not (tmp_path / "q.json").exists() and not (tmp_path / "l.json").exists()


def test_a_huge_spike_prints_short_figures(loli, tmp_path):
    """A 1e100 length spike printed a 101-digit NRMSE in the window-scan line."""
    csv = tmp_path / "rig.csv"
    assert run(loli, "rig", "--excitation", "random", "--duration", "5", "-o", str(csv)).returncode == 0
    lines = csv.read_text().splitlines()
    cells = lines[301].split(",")
    cells[1] = "1e100"
    lines[301] = ",".join(cells)
    spiked = tmp_path / "spike.csv"
    spiked.write_text("\n".join(lines) + "\n")
    r = subprocess.run([loli, "train", "--data", str(spiked), "-o", str(tmp_path / "p.json")], capture_output=True, text=True, timeout=120)
    text = r.stdout + r.stderr
    assert "window" in text, text
    assert not re.search(r"\d[\d.]{20,}", text), text


def test_a_clock_coarser_than_the_sampling_is_accepted_and_said_once(loli, tmp_path):
    """A 1 kHz record stamped by a 2 ms clock was refused even with --fs 1000, with a 32 KB wall
    of duplicate-stamp flags."""
    csv = tmp_path / "rig.csv"
    assert run(loli, "rig", "--excitation", "random", "--duration", "5", "-o", str(csv)).returncode == 0
    lines = csv.read_text().splitlines()
    coarse = [lines[0]] + [f"{(k // 2) * 0.002:.3f}," + row.split(",", 1)[1] for k, row in enumerate(lines[1:])]
    stamped = tmp_path / "coarse.csv"
    stamped.write_text("\n".join(coarse) + "\n")
    fine = run(loli, "train", "--data", str(csv), "-o", str(tmp_path / "fine.json"))
    assert fine.returncode == 0, fine.stderr
    for extra, says in [(["--fs", "1000"], "(--fs)"), ([], "give --fs")]:
        out = tmp_path / f"coarse{len(extra)}.json"
        r = run(loli, "train", "--data", str(stamped), "-o", str(out), *extra)
        assert r.returncode == 0, r.stderr[-2000:]
        text = r.stdout + r.stderr
        assert len(text) < 3000 and "duplicate_time" not in text, text[-2000:]
        notes = [ln for ln in text.splitlines() if "coarser than the sampling" in ln]
        assert len(notes) == 1 and "2500 of 5001 stamps repeat" in notes[0] and says in notes[0], notes
        # the stamps' resolution changes nothing: the same model as from the resolved clock
        assert json.loads(out.read_text())["local_models"] == json.loads((tmp_path / "fine.json").read_text())["local_models"]


def test_the_loop_says_what_its_model_still_misses_and_why_it_stopped(loli, tmp_path):
    """An end-stop damper with the loop held at no effect (--max-effects 0): the report names the
    cap as the reason it stopped, and finds F(v, a)'s error gathered at the ends of the stroke."""
    csv = tmp_path / "rig.csv"
    assert run(loli, "rig", "--excitation", "random", "--duration", "20", "--effects", "endstop", "-o", str(csv)).returncode == 0
    r = run(loli, "loop", "--data", str(csv), "--max-effects", "0", "--final-models-max", "0",
            "--json", str(tmp_path / "l.json"), "--report", str(tmp_path / "rep"))
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "l.json").read_text())
    assert rep["effects"] == [] and rep["stop"]["reason"] == "max_effects", rep["stop"]
    assert f"stop: {rep['stop']['text']}" in r.stderr and "what the final model still misses: " in r.stderr, r.stderr
    m = rep["misses"]["final"]
    ends = next(x for x in m["regions"] if x["name"].startswith("ends of the stroke"))
    assert m["regions"][m["most"]] == ends and ends["concentration"] > 3.0, m["regions"]
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "## What the final model still misses" in md and "cap of 0 effects" in md
    assert "an end stop or a gas spring" in md and "\\|v\\|" in md, "the table's pipes are escaped"
    assert "![what the model still misses](misses.png)" in md and (tmp_path / "rep" / "misses.png").stat().st_size > 5000
    assert rep["plots"]["misses"] == str(tmp_path / "rep" / "misses.png")
    # loli eval says the same of the parameter file on the record
    r = run(loli, "eval", "--params", rep["params"], "--data", str(csv), "--json", str(tmp_path / "e.json"))
    assert r.returncode == 0 and "what it misses:" in r.stdout and "an end stop or a gas spring" in r.stdout, r.stdout
    e = json.loads((tmp_path / "e.json").read_text())["misses"]
    assert e["regions"][e["most"]]["name"].startswith("ends of the stroke"), e["regions"]
    # and loli train of its validation record
    r = run(loli, "train", "--data", str(csv), "--validate", str(csv), "--inputs", "v,a", "--models", "8",
            "-o", str(tmp_path / "d.json"), "--json", str(tmp_path / "t.json"))
    assert r.returncode == 0 and "what it misses on the validation record:" in r.stdout, r.stdout
    t = json.loads((tmp_path / "t.json").read_text())["validation_misses"]
    assert t["regions"][t["most"]]["name"].startswith("ends of the stroke"), t["regions"]
    r = run(loli, "loop", "--data", str(csv), "--max-effects", "x", "--json", str(tmp_path / "l.json"), "--report", str(tmp_path / "rep"))
    assert r.returncode != 0 and "--max-effects" in r.stderr


def test_a_flagged_spike_steers_neither_the_window_scan_nor_the_loop(loli, tmp_path):
    """A 0.1 m length spike, flagged as an outlier, entered the scan's fits for windows of 20 ms
    and up (it picked 14 ms, against 40 ms without the spike); one 1e308 cell gave the loop an
    effect on a record that has none."""
    csv = tmp_path / "rig.csv"
    assert run(loli, "rig", "--excitation", "random", "--duration", "5", "-o", str(csv)).returncode == 0
    lines = csv.read_text().splitlines()

    def with_cell(value, name):
        rows = list(lines)
        cells = rows[301].split(",")
        cells[1] = value
        rows[301] = ",".join(cells)
        p = tmp_path / name
        p.write_text("\n".join(rows) + "\n")
        return p

    def window(data):
        r = run(loli, "train", "--data", str(data), "-o", str(tmp_path / "p.json"), "--json", str(tmp_path / "s.json"))
        assert r.returncode == 0, r.stderr
        return json.loads((tmp_path / "s.json").read_text())["window_ms"]

    assert window(with_cell("0.1", "spike.csv")) == window(csv)
    for data in [csv, with_cell("1e308", "huge.csv")]:
        r = run(loli, "loop", "--data", str(data), "--json", str(tmp_path / "l.json"), "--report", str(tmp_path / "rep"))
        assert r.returncode == 0, r.stderr
        assert json.loads((tmp_path / "l.json").read_text())["effects"] == [], data


def test_a_test_part_beyond_the_training_stroke_is_named_with_its_share_of_the_error(loli, tmp_path):
    # an end stop under random excitation: the training part (the first 70 %) never reaches the
    # stop, the test part does; the loop cannot find the effect, and says where its test error is
    rec = tmp_path / "rig.csv"
    subprocess.run([loli, "rig", "--excitation", "random", "--duration", "40", "--seed", "5", "--effects", "endstop", "-o", str(rec)],
                   check=True, capture_output=True)
    out = subprocess.run([loli, "loop", "--data", str(rec), "--json", str(tmp_path / "loop.json"), "--report", str(tmp_path / "rep")],
                         check=True, capture_output=True, text=True)
    rep = json.loads((tmp_path / "loop.json").read_text())
    c = rep["test_coverage"]
    # the stroke, read back from the record: the training part's range and the test part's
    t, l = [], []
    for row in rec.read_text().splitlines()[1:]:
        f = row.split(",")
        t.append(float(f[0]))
        l.append(float(f[1]))
    cut = next(k for k, tk in enumerate(t) if tk >= 0.7 * t[-1])
    lr = next(r for r in c["signals"] if r["signal"] == "l")
    assert lr["train"][1] == pytest.approx(max(l[:cut]), abs=1e-9) and lr["test"][1] == pytest.approx(max(l[cut:]), abs=1e-9), lr
    lo, hi = min(l[:cut]), max(l[:cut])
    beyond = sum(1 for x in l[cut:] if x > hi or x < lo)
    assert abs(lr["test_samples_outside"] - beyond) <= 2, (lr, beyond)
    assert c["test_samples_outside"] >= lr["test_samples_outside"] > 0
    # those few samples carry most of the error, and the figures add up to the test NRMSE
    assert c["test_samples_outside"] < 0.1 * c["test_samples"] and c["error_share_outside"] > 0.5, c
    assert c["nrmse_test"] == pytest.approx(rep["final"]["nrmse_test"], rel=1e-9)
    assert c["nrmse_test_inside"] == pytest.approx(c["nrmse_test"] * (1 - c["error_share_outside"]) ** 0.5, rel=1e-9)
    assert "lie beyond the training part's range" in out.stderr and "the fit cannot learn" in out.stderr, out.stderr[-2000:]
    assert "## The test part against the training part" in (tmp_path / "rep" / "report.md").read_text()
    # `loli train` states the same for its validation record: the record itself covers itself
    subprocess.run([loli, "train", "--data", str(rec), "--validate", str(rec), "--inputs", "v,a", "--models", "8",
                    "-o", str(tmp_path / "d.json"), "--json", str(tmp_path / "train.json")], check=True, capture_output=True)
    tj = json.loads((tmp_path / "train.json").read_text())
    vc = tj["validation_coverage"]
    assert vc["test_samples_outside"] == 0 and vc["test_samples"] > 0, vc
    assert vc["nrmse_test"] == pytest.approx(tj["nrmse_validation"], rel=1e-9), (vc, tj["nrmse_validation"])
