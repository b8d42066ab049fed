"""Fixtures: the FMUs under test are packed from this repository's own release build."""
import atexit
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LOLI = ROOT / "target" / "release" / "loli"
DEFAULT_PARAMS = ROOT / "resources" / "damper.json"


@pytest.fixture(autouse=True)
def _in_the_repo():
    """Every test starts in the repository: a master that changes the working directory to
    load a binary and is interrupted there (fmpy's loader) leaves a worker in a folder that a
    later clean-up removes, and every later test on that worker then fails on getcwd."""
    os.chdir(ROOT)
    yield


def pack(params: Path, out: Path) -> dict:
    """Packs damper.fmu and quarter_car.fmu with `params` as the default parameter file."""
    if not LOLI.exists():
        raise RuntimeError(f"{LOLI} is missing: run `cargo build --release` first")
    subprocess.run([str(LOLI), "pack", "--params", str(params), "--out", str(out)], check=True, capture_output=True)
    return {"damper": str(out / "damper.fmu"), "quarter_car": str(out / "quarter_car.fmu")}


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return pack(DEFAULT_PARAMS, tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def fmus3(fmus):
    """The FMI 3.0 FMUs that the same `loli pack` wrote beside the FMI 2.0 ones."""
    return {k: v.replace(".fmu", "-fmi3.fmu") for k, v in fmus.items()}


@pytest.fixture(scope="session")
def default_params():
    return json.loads(DEFAULT_PARAMS.read_text())


@pytest.fixture(scope="session")
def loli():
    return str(LOLI)


_KEEP = []


class LogCapture:
    """An fmpy logger that keeps every message."""

    def __init__(self):
        self.messages = []

    def __call__(self, component, instanceName, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def text(self):
        return "\n".join(m for _, _, m in self.messages)


_UNZIPPED = {}
_UNZIP_ROOT = []


def unzipped(fmu_path):
    """The FMU unpacked once per process (by path, size and time), removed at exit: fmpy's
    `extract` leaves an 18 MB folder in the temp dir at every call, which filled the disk."""
    from fmpy import extract

    st = os.stat(fmu_path)
    key = (os.path.abspath(fmu_path), st.st_size, st.st_mtime_ns)
    if key not in _UNZIPPED:
        if not _UNZIP_ROOT:
            _UNZIP_ROOT.append(tempfile.mkdtemp(prefix="loli-fmus-"))
            atexit.register(shutil.rmtree, _UNZIP_ROOT[0], True)
        _UNZIPPED[key] = extract(fmu_path, unzipdir=tempfile.mkdtemp(dir=_UNZIP_ROOT[0]))
    return _UNZIPPED[key]


def slave(fmu_path, capture=None, name="instance"):
    """An instantiated fmpy FMU2Slave, with an optional capturing logger."""
    from fmpy import calloc, free, read_model_description
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    md = read_model_description(fmu_path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped(fmu_path), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    callbacks = None
    if capture is not None:
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(capture)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(callbacks)
        except Exception:
            pass
        # fmpy's native logger proxy keeps the last registered logger in a global: the
        # callback must outlive every later FMU call of the process, so it is never freed.
        _KEEP.append(callbacks)
    fmu.instantiate(callbacks=callbacks, loggingOn=capture is not None)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vrs


def initialized(fmu_path, capture=None, start=0.0):
    """An fmpy FMU2Slave set up at `start`, through initialization, ready to step."""
    fmu, vrs = slave(fmu_path, capture)
    fmu.setupExperiment(startTime=start)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, vrs


def step(fmu, t, h):
    """fmi2DoStep's status (fmpy raises on anything worse than a warning)."""
    from fmpy.fmi1 import FMICallException

    try:
        fmu.doStep(t, h)
        return 0
    except FMICallException as e:
        return e.status


def simulate_logged(fmu_path, log, **kwargs):
    """simulate_fmu with a capturing logger that stays valid (see `slave`)."""
    from fmpy import simulate_fmu

    fmu, _ = slave(fmu_path, log)
    _KEEP.append(fmu)
    return simulate_fmu(fmu_path, fmu_instance=fmu, **kwargs)


def refused_set(fmu_path, name, value):
    """Sets `name` to `value` on a fresh instance, which must refuse it; returns the log."""
    from fmpy.fmi1 import FMICallException

    log = LogCapture()
    fmu, vr = slave(fmu_path, log)
    try:
        try:
            if isinstance(value, int):
                fmu.setInteger([vr[name]], [value])
            else:
                fmu.setReal([vr[name]], [value])
        except FMICallException:
            return log.text()
        raise AssertionError(f"{name} = {value} was accepted")
    finally:
        fmu.freeInstance()


# Module fixtures that run a whole identification loop: the tests that share one are kept on
# one xdist worker (`--dist loadgroup`), so the loop runs once; every other test goes to
# whichever worker is free, so the slowest file no longer sets the wall time.
SHARED_LOOPS = ("mr_loop", "semiactive_params", "thermal_params", "rig_csv")


def pytest_collection_modifyitems(config, items):
    for item in items:
        shared = [f for f in SHARED_LOOPS if f in getattr(item, "fixturenames", ())]
        if shared:
            item.add_marker(pytest.mark.xdist_group(name=shared[0]))
