"""The binaries where the users are: linux64 and aarch64-linux against glibc 2.17 (aarch64 run
under QEMU user mode), win64 run under Wine with the standard resource URI, macOS x86_64, arm64
and universal dylibs inspected, and from every binary only the FMI functions exported."""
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
AARCH64 = ROOT / "target" / "aarch64-unknown-linux-gnu" / "release" / "libloli_fmu.so"
# (cargo target, FMI 2.0 folder, FMI 3.0 folder, architectures) of the macOS builds
DARWIN = [("universal-apple-darwin", "darwin64", None, {"x86_64", "arm64"}),
          ("x86_64-apple-darwin", None, "x86_64-darwin", {"x86_64"}),
          ("aarch64-apple-darwin", "aarch64-darwin", "aarch64-darwin", {"arm64"})]


def members(fmu):
    with zipfile.ZipFile(fmu) as z:
        return z.namelist()


def extract(fmu, member, dest):
    with zipfile.ZipFile(fmu) as z:
        return Path(z.extract(member, dest))


def test_every_platform_built_here_is_packed(fmus, fmus3):
    for name, fmu in fmus.items():
        names, names3 = members(fmu), members(fmus3[name])
        assert f"binaries/linux64/{name}.so" in names and f"binaries/x86_64-linux/{name}.so" in names3
        if WIN64.exists():
            assert f"binaries/win64/{name}.dll" in names, "a fresh win64 build is packed by default"
            assert f"binaries/x86_64-windows/{name}.dll" in names3
        if AARCH64.exists():
            # FMI 2.0.4 names no ARM folder and refers to FMI 3.0's tuples
            assert f"binaries/aarch64-linux/{name}.so" in names and f"binaries/aarch64-linux/{name}.so" in names3
        for triple, f2, f3, _ in DARWIN:
            if (ROOT / "target" / triple / "release" / "libloli_fmu.dylib").exists():
                assert f2 is None or f"binaries/{f2}/{name}.dylib" in names, (triple, f2)
                assert f3 is None or f"binaries/{f3}/{name}.dylib" in names3, (triple, f3)
        # no FMI 2.0 folder name in the FMI 3.0 FMU, and the other way round
        assert not any(n.startswith(("binaries/linux64/", "binaries/win64/", "binaries/darwin64/")) for n in names3)
        assert not any(n.startswith(("binaries/x86_64-", )) for n in names)


@pytest.mark.skipif(shutil.which("objdump") is None, reason="needs objdump (binutils)")
@pytest.mark.parametrize("folder", ["linux64", "aarch64-linux"])
def test_linux_binaries_need_at_most_glibc_2_17(fmus, tmp_path, folder):
    build = PORTABLE if folder == "linux64" else AARCH64
    if not build.exists():
        pytest.skip(f"no glibc 2.17 build at {build}: scripts/build-platforms.sh could not install cargo-zigbuild/ziglang")
    for name, fmu in fmus.items():
        so = extract(fmu, f"binaries/{folder}/{name}.so", tmp_path / name)
        out = subprocess.run(["objdump", "-T", str(so)], check=True, capture_output=True, text=True).stdout
        versions = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_([0-9.]+)", out)}
        assert versions, "the binary links glibc"
        assert max(versions) <= (2, 17), f"{name}: needs GLIBC_{'.'.join(map(str, max(versions)))}"


def exported(binary: Path):
    if binary.suffix == ".so":
        # (nm reads ELF of any architecture)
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
            if member.endswith(".dylib"):
                continue  # Mach-O: test_macos_dylibs_...
            symbols = exported(extract(fmu, member, tmp_path / name))
            assert len([s for s in symbols if s.startswith("fmi2")]) == FMI2_FUNCTIONS, (member, symbols)
            assert len([s for s in symbols if s.startswith("fmi3")]) == FMI3_FUNCTIONS, (member, symbols)
            assert len(symbols) == FMI2_FUNCTIONS + FMI3_FUNCTIONS, (member, [s for s in symbols if not s.startswith(("fmi2", "fmi3"))])
            assert {"fmi2DoStep", "fmi2GetDerivatives", "fmi2Instantiate", "fmi3DoStep", "fmi3GetAdjointDerivative",
                    "fmi3InstantiateModelExchange"} <= set(symbols)
            seen += 1
    assert seen >= 2


@pytest.fixture(scope="module")
def wine_prefix(tmp_path_factory):
    """One Wine prefix for the module's Wine tests, removed after them: each prefix is 700 MB
    of DLLs wineboot copies, and a prefix per test filled a CI machine's disk. The tests stay
    on one xdist worker (the `wine` group), so the prefix is made once."""
    prefix = tmp_path_factory.mktemp("wineprefix")
    yield prefix
    if shutil.which("wineserver"):
        subprocess.run(["wineserver", "-k"], env={"WINEPREFIX": str(prefix), "PATH": "/usr/bin:/bin"},
                       capture_output=True, timeout=60)
    shutil.rmtree(prefix, ignore_errors=True)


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


@pytest.mark.xdist_group(name="wine")
@pytest.mark.parametrize("model, outputs", [("quarter_car", ["z2", "F_d", "l_ddot"]), ("damper", ["F", "dF_da"])])
def test_win64_under_wine_with_the_standard_uri_matches_linux64(fmus, tmp_path, wine_prefix, model, outputs):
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
    env = {"WINEDEBUG": "-all", "WINEPREFIX": str(wine_prefix), "PATH": "/usr/bin:/bin"}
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


LLVM_OBJDUMP, LLVM_NM, LLVM_LIPO = (shutil.which(t + "-14") or shutil.which(t) for t in ["llvm-objdump", "llvm-nm", "llvm-lipo"])


@pytest.mark.skipif(None in (LLVM_OBJDUMP, LLVM_NM, LLVM_LIPO), reason="needs llvm-objdump, llvm-nm and llvm-lipo (apt: llvm-14)")
@pytest.mark.parametrize("triple, fmi2, fmi3, archs", DARWIN)
def test_macos_dylibs_export_the_fmi_functions_only_and_need_libsystem_only(fmus, fmus3, tmp_path, triple, fmi2, fmi3, archs):
    if not (ROOT / "target" / triple / "release" / "libloli_fmu.dylib").exists():
        pytest.skip(f"no {triple} build: scripts/build-platforms.sh needs lld-14 and llvm-14 for it")
    checked = 0
    for name in fmus:
        for fmu, folder in [(fmus[name], fmi2), (fmus3[name], fmi3)]:
            if folder is None:
                continue
            lib = extract(fmu, f"binaries/{folder}/{name}.dylib", tmp_path / folder / name)
            assert set(subprocess.run([LLVM_LIPO, "-archs", str(lib)], check=True, capture_output=True, text=True).stdout.split()) == archs
            for arch in archs:
                def tool(*args):
                    return subprocess.run([*args, f"--arch={arch}", str(lib)], check=True, capture_output=True, text=True).stdout
                trie = [line.split()[-1] for line in tool(LLVM_OBJDUMP, "--macho", "--exports-trie").splitlines()
                        if line.startswith("0x")]
                assert len(trie) == FMI2_FUNCTIONS + FMI3_FUNCTIONS, (folder, arch, [t for t in trie if not t.startswith("_fmi")])
                assert all(t.startswith(("_fmi2", "_fmi3")) for t in trie)
                used = [line.split()[0] for line in tool(LLVM_OBJDUMP, "--macho", "--dylibs-used").splitlines()[1:]]
                assert used == ["@rpath/libloli_fmu.dylib", "/usr/lib/libSystem.B.dylib"], used
                undefined = [line for line in tool(LLVM_NM, "-m", "-u").splitlines() if line.strip()]
                assert undefined and all(line.endswith("(from libSystem)") for line in undefined), \
                    [u for u in undefined if not u.endswith("(from libSystem)")][:5]
            checked += 1
    assert checked >= 2


def test_aarch64_linux_runs_under_qemu_as_x86_64_does(fmus3, tmp_path):
    qemu, sysroot = shutil.which("qemu-aarch64"), Path("/usr/aarch64-linux-gnu")
    if not AARCH64.exists():
        pytest.skip("no aarch64-linux build: scripts/build-platforms.sh could not build it")
    if qemu is None or not (sysroot / "lib" / "ld-linux-aarch64.so.1").exists():
        pytest.skip("needs qemu-user and libc6-arm64-cross (scripts/setup.sh test installs them where apt allows)")
    import sys
    master = ROOT / "tests" / "qemu" / "master3.c"
    exe = {"aarch64": tmp_path / "master3-aarch64", "x86_64": tmp_path / "master3-x86_64"}
    for arch, out in exe.items():
        # the master cross-compiled by zig cc, for aarch64 against the same glibc 2.17 baseline
        subprocess.run([sys.executable, "-m", "ziglang", "cc", "-target", f"{arch}-linux-gnu.2.17", "-O2", "-o", str(out),
                        str(master), "-ldl"], check=True, capture_output=True)
    src = tmp_path / "fmu"
    with zipfile.ZipFile(fmus3["quarter_car"]) as z:
        z.extractall(src)
    md = read_model_description(fmus3["quarter_car"])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = ["z2", "F_d", "l_ddot", "E_damper"]
    args = [md.instantiationToken, str(src / "resources") + "/", "1.0", "0.001"] + [str(vr[o]) for o in outputs]
    runs = {}
    for arch, folder, prefix in [("aarch64", "aarch64-linux", [qemu, "-L", str(sysroot)]), ("x86_64", "x86_64-linux", [])]:
        r = subprocess.run(prefix + [str(exe[arch]), str(src / "binaries" / folder / "quarter_car.so")] + args,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, (arch, r.stderr[-2000:])
        assert "FMI version 3.0" in r.stderr and "damper model from" in r.stderr, r.stderr[-2000:]
        runs[arch] = np.loadtxt(r.stdout.splitlines(), delimiter=",")
    a, x = runs["aarch64"], runs["x86_64"]
    assert a.shape == x.shape == (1001, 1 + len(outputs))
    assert np.ptp(x[:, 1]) > 1e-3, "the car moved"
    for k, o in enumerate(outputs):
        scale = max(np.max(np.abs(x[:, k + 1])), 1.0)
        assert np.max(np.abs(a[:, k + 1] - x[:, k + 1])) <= 1e-12 * scale, o
    # and the x86_64 master agrees with fmpy on the same FMU
    ref = simulate_fmu(fmus3["quarter_car"], stop_time=1.0, output_interval=1e-3, fmi_type="CoSimulation", output=outputs)
    assert np.max(np.abs(ref["z2"] - x[:, 1])) <= 1e-12 * max(1.0, np.max(np.abs(x[:, 1])))


@pytest.mark.xdist_group(name="wine")
def test_win64_fmi3_under_wine_matches_linux64(fmus3, tmp_path, wine_prefix):
    """The FMI 3.0 API of the win64 DLL, driven by the same C master as the QEMU test (built by
    mingw), with the native Windows resource path FMI 3.0 passes."""
    if shutil.which("wine") is None or shutil.which("x86_64-w64-mingw32-gcc") is None:
        pytest.skip("needs Wine and mingw-w64 (scripts/setup.sh installs them where the registries allow)")
    if "binaries/x86_64-windows/quarter_car.dll" not in members(fmus3["quarter_car"]):
        pytest.skip("no win64 binary in the FMU: the x86_64-pc-windows-gnu target could not be installed here")
    exe = tmp_path / "master3.exe"
    subprocess.run(["x86_64-w64-mingw32-gcc", "-O2", "-o", str(exe), str(ROOT / "tests/qemu/master3.c")], check=True)
    subprocess.run(["x86_64-w64-mingw32-gcc", "-shared", "-O2", "-o", str(tmp_path / "bcryptprimitives.dll"),
                    str(ROOT / "tests/wine/bcryptprimitives.c"), "-ladvapi32"], check=True)
    src = tmp_path / "fmu"
    with zipfile.ZipFile(fmus3["quarter_car"]) as z:
        z.extractall(src)
    md = read_model_description(fmus3["quarter_car"])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = ["z2", "F_d"]
    env = {"WINEDEBUG": "-all", "WINEPREFIX": str(wine_prefix), "PATH": "/usr/bin:/bin"}
    r = subprocess.run(["wine", str(exe), z_path(src / "binaries/x86_64-windows/quarter_car.dll"), md.instantiationToken,
                        z_path(src / "resources") + "\\", "1.0", "0.001"] + [str(vr[o]) for o in outputs],
                       capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "FMI version 3.0" in r.stderr and "damper model from Z:" in r.stderr, r.stderr[-2000:]
    win = np.loadtxt(r.stdout.splitlines(), delimiter=",")
    lin = simulate_fmu(fmus3["quarter_car"], stop_time=1.0, output_interval=1e-3, fmi_type="CoSimulation", output=outputs)
    assert win.shape[0] == len(lin)
    for k, o in enumerate(outputs):
        scale = max(np.max(np.abs(lin[o])), 1.0)
        # two compilers and two C libraries (exp, sin): the same numbers to rounding
        assert np.max(np.abs(win[:, k + 1] - lin[o])) <= 1e-9 * scale, o
