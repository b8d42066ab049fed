"""The CLI's errors are ones a user can act on: exit code 1 and a message naming the file, the line,
the column or the option."""
import json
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
    assert not (tmp_path / "p.json").exists(), "nothing half-written"


def test_train_summary_json_has_the_contract(loli, tmp_path):
    csv = tmp_path / "rig.csv"
    run(loli, "rig", "--excitation", "random", "--duration", "5", "-o", str(csv))
    r = run(loli, "train", "--data", str(csv), "--inputs", "v,a", "--models", "5", "-o", str(tmp_path / "p.json"),
            "--json", str(tmp_path / "s.json"))
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["inputs"] == ["v", "a"] and s["models"] == 5 and s["nrmse_validation"] is None
    assert 0 < s["nrmse_train"] < 0.2 and s["seconds"] > 0
