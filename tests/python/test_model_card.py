"""What travels inside each FMU for a person: the model card rendered by headless Chromium,
model.png, and the licences of the crates linked into the binary."""
import html
import json
import re
import shutil
import struct
import subprocess
import zipfile

import pytest
from fmpy import read_model_description

from conftest import DEFAULT_PARAMS, LogCapture, initialized

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync"]


def unzip(fmu, dest):
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
        return z.namelist()


@pytest.mark.parametrize("model", ["damper", "quarter_car"])
def test_each_fmu_carries_its_card_picture_and_licences(fmus, tmp_path, model):
    names = unzip(fmus[model], tmp_path)
    assert {"documentation/index.html", "model.png", "documentation/licenses/index.tsv"} <= set(names)
    png = (tmp_path / "model.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", png[16:24])
    assert width == 480 and height > 100
    index = (tmp_path / "documentation/licenses/index.tsv").read_text().splitlines()
    rows = {line.split("\t")[0]: line.split("\t") for line in index[1:]}
    # what the runtime links (cargo tree of loli-fmu), each with its licence text
    for crate in ["nalgebra", "serde_json", "fmi-sys", "thiserror", "rust-std"]:
        assert crate in rows, crate
    assert "plotters" not in rows and "clap" not in rows, "only what the FMU binary links"
    for crate, row in rows.items():
        for f in row[3].split():
            assert (tmp_path / "documentation/licenses" / f).stat().st_size > 0, f
    assert rows["nalgebra"][3], "nalgebra's licence text travels with the binary"


@pytest.mark.skipif(CHROMIUM is None, reason="needs Chromium (scripts/setup.sh installs Debian's chromium)")
def test_the_card_renders_in_chromium_and_says_what_the_model_is(fmus, tmp_path):
    unzip(fmus["quarter_car"], tmp_path)
    page = (tmp_path / "documentation/index.html").as_uri()
    shot = tmp_path / "card.png"
    profile = ["--user-data-dir=" + str(tmp_path / "profile")]
    subprocess.run([CHROMIUM, *FLAGS, *profile, "--window-size=1200,1600", f"--screenshot={shot}", page],
                   check=True, capture_output=True, timeout=120)
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000, "a real page was drawn"
    dom = subprocess.run([CHROMIUM, *FLAGS, *profile, "--dump-dom", page], check=True, capture_output=True, text=True,
                         timeout=120).stdout
    text = html.unescape(re.sub(r"<[^>]+>", " ", dom))
    text = re.sub(r"\s+", " ", text)
    params = json.loads(DEFAULT_PARAMS.read_text())
    md = read_model_description(fmus["quarter_car"])
    assert "quarter_car" in text and "Model Exchange" in text
    assert f"local models {len(params['local_models'])}" in text
    assert f"NRMSE training {params['provenance']['nrmse_train']:.4f}" in text
    assert f"NRMSE validation {params['provenance']['nrmse_validation']:.4f}" in text
    assert f"training data {params['provenance']['data']}" in text
    for i in params["inputs"]:
        assert f"[{i['lo']:.4f}, {i['hi']:.4f}]" in text, i["name"]
    item = [v for v in md.modelVariables if v.name == "damper"][0].declaredType.items[0]
    assert "fingerprint " + item.description.rsplit("fingerprint ", 1)[1] in text
    for v in md.modelVariables:
        assert f" {v.name} " in text, v.name
    assert "Effects beyond F(v, a): none." in text
    assert "nalgebra" in text
    # The card's bound is the one the FMU proves at initialization.
    log = LogCapture()
    fmu, _ = initialized(fmus["quarter_car"], log)
    fmu.freeInstance()
    logged = re.search(r"1 \+ mu\*dF/da >= ([0-9.]+)", log.text()).group(1)
    assert f"1 + μ·∂F/∂a ≥ {logged}" in text, (logged, text[:400])
