"""The architecture, as the build sees it: the FMU runtime and the model crate link no plotting or
CLI crate, the math crates need no bindgen (so no libclang), and the FMU binary exports the FMI
functions and nothing else."""
import shutil
import subprocess
import zipfile

import pytest

from conftest import ROOT

CLI_OR_PLOTTING = {"plotters", "clap", "csv", "indicatif", "rayon", "zip", "anyhow", "rand"}


def crates(package, edges="normal", depth=None):
    cmd = ["cargo", "tree", "--offline", "-p", package, "-e", edges, "--prefix", "none", "--format", "{p}"]
    if depth is not None:
        cmd += ["--depth", str(depth)]
    out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    return {line.split()[0] for line in out.splitlines() if line.strip()}


@pytest.mark.skipif(shutil.which("cargo") is None, reason="needs cargo")
def test_runtime_and_model_link_no_cli_or_plotting_crate():
    runtime, model = crates("loli-fmu"), crates("loli-model")
    assert "loli-model" in runtime and "fmi-sys" in runtime
    assert not (runtime & CLI_OR_PLOTTING), runtime & CLI_OR_PLOTTING
    assert not (model & CLI_OR_PLOTTING), model & CLI_OR_PLOTTING
    # pulp compiles the quarter car's per-solve loops for the machine's widest vectors, chosen at
    # run time; plain IEEE operations, so the FMU's bits do not depend on the machine (the
    # model crate's own test compares them with the baseline build's)
    assert crates("loli-model", depth=1) == {"loli-model", "nalgebra", "pulp", "serde", "serde_json", "thiserror"}


@pytest.mark.skipif(shutil.which("cargo") is None, reason="needs cargo")
def test_math_crates_need_no_bindgen():
    for package in ["loli-model", "lolimot"]:
        deps = crates(package, "normal,build")
        assert "fmi-sys" not in deps and "bindgen" not in deps and "clang-sys" not in deps, (package, deps)
