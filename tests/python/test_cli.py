"""The CLI's errors are ones a user can act on: exit code 1 and a message naming the file, the line,
the column or the option."""
import json
import resource
import signal
import subprocess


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
