"""The binaries where the users are: linux64 against glibc 2.17, win64 run under Wine with the
standard resource URI, and from every binary only the FMI functions exported."""
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from conftest import ROOT

# The 44 functions of the FMI 2.0 API (25 common, 9 co-simulation, 10 Model Exchange) and the 75
# of fmi3Functions.h (FMI 3.0 requires every one exported, even for capabilities not declared).
FMI2_FUNCTIONS = 44
FMI3_FUNCTIONS = 75
PORTABLE = ROOT / "target" / "x86_64-unknown-linux-gnu" / "release" / "libloli_fmu.so"
WIN64 = ROOT / "target" / "x86_64-pc-windows-gnu" / "release" / "loli_fmu.dll"


def members(fmu):
    with zipfile.ZipFile(fmu) as z:
        return z.namelist()


def extract(fmu, member, dest):
    with zipfile.ZipFile(fmu) as z:
        return Path(z.extract(member, dest))


def test_every_platform_built_here_is_packed(fmus):
    for name, fmu in fmus.items():
        names = members(fmu)
        assert f"binaries/linux64/{name}.so" in names
        if WIN64.exists():
            assert f"binaries/win64/{name}.dll" in names, "a fresh win64 build is packed by default"


@pytest.mark.skipif(shutil.which("objdump") is None, reason="needs objdump (binutils)")
def test_linux64_needs_at_most_glibc_2_17(fmus, tmp_path):
    if not PORTABLE.exists():
        pytest.skip(f"no glibc 2.17 build at {PORTABLE}: scripts/build-platforms.sh could not install cargo-zigbuild/ziglang")
    for name, fmu in fmus.items():
        so = extract(fmu, f"binaries/linux64/{name}.so", tmp_path / name)
        out = subprocess.run(["objdump", "-T", str(so)], check=True, capture_output=True, text=True).stdout
        versions = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_([0-9.]+)", out)}
        assert versions, "the binary links glibc"
        assert max(versions) <= (2, 17), f"{name}: needs GLIBC_{'.'.join(map(str, max(versions)))}"


def exported(binary: Path):
    if binary.suffix == ".so":
        out = subprocess.run(["nm", "-D", "--defined-only", str(binary)], check=True, capture_output=True, text=True).stdout
        return [line.split()[-1] for line in out.splitlines() if line.strip()]
    out = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(binary)], check=True, capture_output=True, text=True).stdout
    table = out.split("[Ordinal/Name Pointer] Table", 1)[1].split("\n\n", 1)[0]
    return re.findall(r"\]\s+(\S+)", table)


@pytest.mark.skipif(shutil.which("nm") is None, reason="needs nm (binutils)")
def test_every_binary_exports_the_fmi_functions_only(fmus, tmp_path):
    seen = 0
    for name, fmu in fmus.items():
        for member in members(fmu):
            if not member.startswith("binaries/"):
                continue
            if member.endswith(".dll") and shutil.which("x86_64-w64-mingw32-objdump") is None:
                continue
            symbols = exported(extract(fmu, member, tmp_path / name))
            assert len([s for s in symbols if s.startswith("fmi2")]) == FMI2_FUNCTIONS, (member, symbols)
            assert len([s for s in symbols if s.startswith("fmi3")]) == FMI3_FUNCTIONS, (member, symbols)
            assert len(symbols) == FMI2_FUNCTIONS + FMI3_FUNCTIONS, (member, [s for s in symbols if not s.startswith(("fmi2", "fmi3"))])
            assert {"fmi2DoStep", "fmi2GetDerivatives", "fmi2Instantiate", "fmi3DoStep", "fmi3GetAdjointDerivative",
                    "fmi3InstantiateModelExchange"} <= set(symbols)
            seen += 1
    assert seen >= 2


def wine_master(tmp_path):
    """The small C master of tests/wine, built by mingw, with Wine-8's missing DLL beside it."""
    exe = tmp_path / "master.exe"
    subprocess.run(["x86_64-w64-mingw32-gcc", "-O2", "-o", str(exe), str(ROOT / "tests/wine/master.c")], check=True)
    subprocess.run(["x86_64-w64-mingw32-gcc", "-shared", "-O2", "-o", str(tmp_path / "bcryptprimitives.dll"),
                    str(ROOT / "tests/wine/bcryptprimitives.c"), "-ladvapi32"], check=True)
    return exe


def z_path(p: Path) -> str:
    """Wine's drive Z: is the Linux root."""
    return "Z:" + str(p).replace("/", "\\")


@pytest.mark.parametrize("model, outputs", [("quarter_car", ["z2", "F_d", "l_ddot"]), ("damper", ["F", "dF_da"])])
def test_win64_under_wine_with_the_standard_uri_matches_linux64(fmus, tmp_path, model, outputs):
    if shutil.which("wine") is None or shutil.which("x86_64-w64-mingw32-gcc") is None:
        pytest.skip("needs Wine and mingw-w64 (scripts/setup.sh installs them where the registries allow)")
    if f"binaries/win64/{model}.dll" not in members(fmus[model]):
        pytest.skip("no win64 binary in the FMU: the x86_64-pc-windows-gnu target could not be installed here")
    exe = wine_master(tmp_path)
    unzipped = tmp_path / "fmu"
    with zipfile.ZipFile(fmus[model]) as z:
        z.extractall(unzipped)
    md = read_model_description(fmus[model])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    uri = "file:///" + z_path(unzipped / "resources").replace("\\", "/")
    assert uri.startswith("file:///Z:/")
    stop, h = 1.0, 1e-3
    env = {"WINEDEBUG": "-all", "WINEPREFIX": str(tmp_path / "wineprefix"), "PATH": "/usr/bin:/bin"}
    r = subprocess.run(["wine", str(exe), z_path(unzipped / f"binaries/win64/{model}.dll"), md.guid, uri, str(stop), str(h)]
                       + [str(vr[o]) for o in outputs], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "damper model from Z:" in r.stderr, "the packed damper was found through the file:///Z:/ URI"
    win = np.loadtxt(r.stdout.splitlines(), delimiter=",")
    lin = simulate_fmu(fmus[model], stop_time=stop, output_interval=h, step_size=h, fmi_type="CoSimulation", output=outputs)
    assert win.shape[0] == len(lin)
    assert np.allclose(win[:, 0], lin["time"], rtol=0, atol=1e-12)
    for k, o in enumerate(outputs):
        scale = max(np.max(np.abs(lin[o])), 1.0)
        # Two compilers and two C libraries (exp, sin): the same numbers to rounding.
        assert np.max(np.abs(win[:, k + 1] - lin[o])) <= 1e-9 * scale, o
