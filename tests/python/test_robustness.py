"""A hostile user or a careless master: each case ends in a correct result or a clear error, never a
hang or a quiet wrong number. Cases that could hang or crash run in a subprocess with a timeout."""
import ctypes
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from conftest import LogCapture, initialized, refused_set, simulate_logged, slave, step, unzipped
from loli_ref import linear_damper_file

HERE = Path(__file__).resolve().parent

# Runs one quarter-car scenario in a fresh process and prints what happened, as JSON.
WORKER = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
from conftest import LogCapture, slave
fmu_path, spec = sys.argv[2], json.loads(sys.argv[3])
from conftest import step
log = LogCapture()
fmu, vr = slave(fmu_path, log)
out = {"statuses": [], "values": {}}
try:
    fmu.setupExperiment(startTime=spec.get("start", 0.0))
    for name, v in spec.get("ints", {}).items():
        fmu.setInteger([vr[name]], [v])
    for name, v in spec.get("reals", {}).items():
        fmu.setReal([vr[name]], [v])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    t = spec.get("start", 0.0)
    for h in spec["steps"]:
        s = step(fmu, t, h)
        out["statuses"].append(s)
        if s != 0:
            break
        t += h
    # after a discarded step the outputs are those of the state kept
    if not out["statuses"] or out["statuses"][-1] in (0, 2):
        out["values"] = dict(zip(["z1", "z2", "F_d"], fmu.getReal([vr["z1"], vr["z2"], vr["F_d"]])))
except Exception as e:
    out["exception"] = str(e)
out["log"] = log.text()
print(json.dumps(out))
"""


def scenario(fmu_path, spec, timeout=60):
    r = subprocess.run([sys.executable, "-c", WORKER, str(HERE), fmu_path, json.dumps(spec)], capture_output=True,
                       text=True, timeout=timeout)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


# --- doStep never runs away -------------------------------------------------------------------

def test_a_tiny_fixed_step_is_refused_within_the_work_budget(fmus):
    out = scenario(fmus["quarter_car"], {"ints": {"integrator": 1}, "reals": {"internal_step": 1e-9}, "steps": [0.01]})
    # discarded, as the README says, with the state kept where the step began (the car at rest)
    assert out["statuses"] == [2], out
    assert "max_stages" in out["log"] and "stage evaluations" in out["log"], out["log"]
    assert out["values"]["z1"] == 0.0 and out["values"]["z2"] == 0.0, out


def test_a_step_below_the_declared_minimum_is_refused_when_set(fmus):
    text = refused_set(fmus["quarter_car"], "internal_step", 1e-300)
    assert "internal_step = 1e-300 is beyond its minimum 1e-9" in text, text


def test_a_huge_communication_step_is_discarded_within_the_work_budget(fmus):
    out = scenario(fmus["quarter_car"], {"ints": {"max_stages": 100000}, "steps": [0.1, 1e6]})
    assert out["statuses"] == [0, 2] and "max_stages = 100000" in out["log"], out
    # the message names where the step began, and the state stays there
    assert "doStep from t = 0.1 s over 1000000 s" in out["log"], out["log"]
    assert abs(out["values"]["z1"]) < 0.02 and out["values"]["z1"] != 0.0, out


@pytest.mark.parametrize("hz", [2.0, 5.0, 11.0])
def test_the_loosest_declared_tolerances_still_control_the_adaptive_integrator(fmus, hz):
    """With atol = 1e300 the adaptive path ran away (max|z1| = 1.2e32 m) with every status OK.
    The declared ranges now end at rtol = 0.1 and atol = 1e-3, where the error control still
    controls: the response at those limits stays the response (within a factor of two of a
    tight run's), at fine and coarse communication steps."""
    ref = simulate_fmu(fmus["quarter_car"], start_values={"road_frequency": hz}, stop_time=3.0, output_interval=1e-3,
                       output=["z1", "z2"])
    for step in [1e-3, 0.05]:
        loose = simulate_fmu(fmus["quarter_car"], start_values={"road_frequency": hz, "rtol": 0.1, "atol": 1e-3},
                             stop_time=3.0, output_interval=step, output=["z1", "z2"])
        for name in ["z1", "z2"]:
            peak, got = np.abs(ref[name]).max(), np.abs(loose[name]).max()
            assert np.all(np.isfinite(loose[name])) and 0.5 * peak <= got <= 2.0 * peak, (hz, step, name, got, peak)


def test_a_fixed_step_beyond_the_stability_limit_is_refused_with_the_limit(fmus):
    out = scenario(fmus["quarter_car"], {"ints": {"integrator": 1}, "reals": {"internal_step": 0.05}, "steps": [0.05] * 5})
    assert "exception" in out and "stability limit" in out["log"], out
    limit = float(out["log"].split("stability limit ")[1].split(" s")[0])
    assert 1e-3 < limit < 0.05


def test_a_coarse_first_step_is_harmless_in_the_adaptive_mode(fmus):
    out = scenario(fmus["quarter_car"], {"reals": {"internal_step": 0.05}, "steps": [0.05] * 40})
    assert set(out["statuses"]) == {0}, out
    assert abs(out["values"]["z1"]) < 0.02 and abs(out["values"]["z2"]) < 0.02, out


# --- well-posedness is proven ----------------------------------------------------------------

def narrow_damper(path):
    """Three local models; one has a = width 0.002 of the box, centred between the lines of any
    41-point grid: its blend derivative makes 1 + mu*dF/da negative in a thin band."""
    d = {
        "format": "loli-damper", "version": 1,
        "inputs": [{"name": "v", "unit": "m/s", "lo": -1.0, "hi": 1.0}, {"name": "a", "unit": "m/s2", "lo": -50.0, "hi": 50.0}],
        "output": {"name": "F", "unit": "N"}, "k_sigma": 1 / 3,
        "local_models": [
            {"centre": [0.25, 0.5], "sigma": [0.5 / 3, 1 / 3], "weights": [100.0, 800.0, -2.0]},
            {"centre": [0.7625, 0.3125], "sigma": [0.5 / 3, 0.002], "weights": [-50.0, 300.0, -4.0]},
            {"centre": [0.75, 0.8], "sigma": [0.5 / 3, 0.4 / 3], "weights": [30.0, 500.0, -5.0]},
        ],
    }
    path.write_text(json.dumps(d))
    return path


def test_a_narrow_local_model_is_refused_with_the_point(fmus, tmp_path):
    p = narrow_damper(tmp_path / "narrow.json")
    log = LogCapture()
    with pytest.raises(FMICallException):
        simulate_logged(fmus["quarter_car"], log, stop_time=0.1, start_values={"parameterFile": str(p)})
    text = log.text()
    assert "ill-posed for m1 = 40 kg, m2 = 300 kg" in text and "v = " in text and "a = " in text, text
    margin = float(text.split("falls to ")[1].split(" at")[0])
    assert margin < 0


def test_the_log_states_the_certified_bound(fmus):
    log = LogCapture()
    res = simulate_logged(fmus["quarter_car"], log, stop_time=0.2, output=["wellposedness_margin"])
    text = log.text()
    assert "well-posedness proven" in text, text
    bound = float(text.split(">= ")[1].split(" ")[0])
    assert 0.02 < bound <= res["wellposedness_margin"].min() + 1e-12


# --- saved states, start time, parameters ----------------------------------------------------

def test_an_infinite_energy_is_refused_and_the_state_still_round_trips(fmus):
    log = LogCapture()
    fmu, vr = initialized(fmus["damper"], log)
    fmu.setReal([vr["v"], vr["a"]], [1e200, 0.0])
    assert step(fmu, 0.0, 0.01) == 3
    assert "non-finite" in log.text()
    fmu.reset()
    fmu.setupExperiment(startTime=0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal([vr["v"]], [0.3])
    fmu.doStep(0.0, 0.01)
    blob = fmu.serializeFMUstate(fmu.getFMUstate())
    saved = json.loads(bytes(blob).decode().rstrip())
    assert np.isfinite(saved["model"]["dyn"]["features"]["energy"])
    fmu.setFMUstate(fmu.deSerializeFMUstate(blob))
    assert np.isfinite(fmu.getReal([vr["energy"]])[0])
    fmu.freeInstance()


def test_start_time_survives_a_later_parameter_file(fmus, tmp_path):
    # F = 50 + 100 N/s * time: at t = 5 s the force is 550 N whatever the order of set-up calls.
    d = json.loads(linear_damper_file(tmp_path / "lin.json", 0.0, 0.0).read_text())
    d["inputs"][1] = {"name": "time", "unit": "s", "lo": 0.0, "hi": 10.0}
    d["local_models"][0]["weights"] = [50.0, 0.0, 1000.0]
    p = tmp_path / "time.json"
    p.write_text(json.dumps(d))
    fmu, vr = slave(fmus["damper"])
    fmu.setupExperiment(startTime=5.0)
    fmu.setString([vr["parameterFile"]], [str(p)])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    assert fmu.getReal([vr["F"]])[0] == pytest.approx(550.0, rel=1e-12)
    fmu.freeInstance()


@pytest.mark.parametrize("edit, expect", [
    (lambda d: d["local_models"][0].__setitem__("sigma", [1e-200, 1 / 3]), "sigma[0] = 1e-200"),
    (lambda d: d["inputs"][0].update(lo=-1e308, hi=1e308), "too wide to scale"),
    (lambda d: d.__setitem__("version", 2 ** 32 + 1), "version 4294967297 is not supported"),
    (lambda d: d.__setitem__("version", "1"), "field 'version' is \"1\", expected the integer 1"),
])
def test_unusable_parameter_files_are_refused_at_load_naming_the_field(fmus, tmp_path, edit, expect):
    d = json.loads(linear_damper_file(tmp_path / "lin.json", 1500.0, -5.0).read_text())
    edit(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    log = LogCapture()
    with pytest.raises(FMICallException):
        simulate_logged(fmus["damper"], log, stop_time=0.1, start_values={"parameterFile": str(p)})
    assert expect in log.text(), log.text()


def test_a_byte_order_mark_is_accepted(fmus, tmp_path):
    p = linear_damper_file(tmp_path / "lin.json", 1500.0, -5.0)
    bom = tmp_path / "bom.json"
    bom.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())
    sig = np.array([(0.0, 0.2, 0.0), (1.0, 0.2, 0.0)], dtype=[("time", float), ("v", float), ("a", float)])
    res = simulate_fmu(fmus["damper"], input=sig, stop_time=0.1, start_values={"parameterFile": str(bom)}, output=["F"])
    assert res["F"][-1] == pytest.approx(300.0, rel=1e-12)


@pytest.mark.parametrize("name, value, message", [
    ("road_class", 0, "road_class = 0 is beyond its minimum 1"),  # the Enumeration's items: 1 (A) … 8 (H)
    ("road", 4, "road = 4 is beyond its maximum 3"),
    ("bump_length", 0.0, "bump_length = 0.0 is beyond its minimum 0.001"),
    ("m1", 0.0, "m1 = 0.0 is beyond its minimum 0.01"),
    ("k2", -5.0, "k2 = -5.0 is beyond its minimum 1.0"),
])
def test_a_value_outside_the_declared_range_is_refused_when_set(fmus, name, value, message):
    text = refused_set(fmus["quarter_car"], name, value)
    assert message in text, text


def test_a_repeated_communication_point_is_refused_late_in_a_run(fmus):
    log = LogCapture()
    fmu, vr = initialized(fmus["quarter_car"], log, start=1000.0)
    assert step(fmu, 1000.0, 1e-6) == 0
    assert step(fmu, 1000.0, 1e-6) == 3, "the same point again"
    assert "currentCommunicationPoint = 1000" in log.text()
    fmu.freeInstance()


def test_a_nan_parameter_is_named(fmus):
    log = LogCapture()
    fmu, vr = slave(fmus["quarter_car"], log)
    with pytest.raises(FMICallException):
        fmu.setReal([vr["m1"]], [float("nan")])
    assert "parameter m1 = NaN" in log.text(), log.text()
    fmu.freeInstance()


def test_a_far_box_warning_prints_a_short_number(fmus):
    log = LogCapture()
    fmu, vr = initialized(fmus["damper"], log)
    fmu.setReal([vr["v"]], [1e200])
    fmu.getReal([vr["F"]])
    w = [m for m in log.text().splitlines() if "outside the training box" in m]
    assert w and "1e200" in w[0] and len(w[0]) < 300, w
    fmu.freeInstance()


def test_non_utf8_names_are_told_apart_from_null(fmus):
    md = read_model_description(fmus["damper"])
    d = unzipped(fmus["damper"])
    lib = ctypes.CDLL(str(Path(d) / "binaries" / "linux64" / "damper.so"))
    messages = []
    LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)

    @LOGGER
    def logger(env, name, status, category, message):
        messages.append(message.decode(errors="replace"))

    class Callbacks(ctypes.Structure):
        _fields_ = [("logger", LOGGER), ("allocateMemory", ctypes.c_void_p), ("freeMemory", ctypes.c_void_p),
                    ("stepFinished", ctypes.c_void_p), ("componentEnvironment", ctypes.c_void_p)]

    cb = Callbacks(logger, None, None, None, None)
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                    ctypes.POINTER(Callbacks), ctypes.c_int, ctypes.c_int]
    uri = (Path(d) / "resources").as_uri().encode()
    assert lib.fmi2Instantiate(b"\xff\xfe", 1, md.guid.encode(), uri, ctypes.byref(cb), 0, 0) is None
    assert lib.fmi2Instantiate(b"ok", 1, md.guid.encode(), b"file:///\xff", ctypes.byref(cb), 0, 0) is None
    assert "instanceName is not valid UTF-8" in messages[0], messages
    assert "fmuResourceLocation is not valid UTF-8" in messages[1], messages


# --- the CLI ---------------------------------------------------------------------------------

def run(loli, *args):
    return subprocess.run([loli, *args], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def rig_csv(loli, tmp_path_factory):
    p = tmp_path_factory.mktemp("rig") / "rig.csv"
    assert run(loli, "rig", "--excitation", "random", "--duration", "5", "-o", str(p)).returncode == 0
    return p


def test_the_cli_refuses_what_it_cannot_stand_behind(loli, rig_csv, tmp_path):
    out = str(tmp_path / "p.json")
    cases = [
        (["train", "--data", str(rig_csv), "--inputs", "a", "-o", out], "must include the velocity 'v'"),
        (["train", "--data", str(rig_csv), "--termination", "validation", "-o", out], "needs a validation record"),
        (["train", "--data", str(rig_csv), "-o", str(rig_csv)], "it would be overwritten"),
        (["rig", "--fs", "1e9", "-o", str(tmp_path / "x.csv")], "samples; at most"),
        (["rig", "--excitation", "random", "--duration", "1e12", "-o", str(tmp_path / "x.csv")], "samples; at most"),
        (["rig", "--v-rms", "nan", "-o", str(tmp_path / "x.csv")], "--v-rms NaN must be a finite number"),
        (["train", "--data", str(rig_csv), "--k-sigma", "inf", "-o", out], "--k-sigma inf must be a finite number"),
    ]
    for args, expect in cases:
        r = run(loli, *args)
        assert r.returncode == 1 and expect in r.stderr, (args, r.stderr)
    assert not Path(out).exists() and not (tmp_path / "x.csv").exists()
    assert rig_csv.read_text().startswith("time_s,length_m,force_N")


def test_a_motionless_record_is_refused(loli, tmp_path):
    t = np.arange(2000) / 1000.0
    p = tmp_path / "still.csv"
    np.savetxt(p, np.column_stack([t, np.full_like(t, 0.05), np.sin(t)]), delimiter=",", header="time_s,length_m,force_N",
               comments="")
    r = run(loli, "train", "--data", str(p), "-o", str(tmp_path / "p.json"))
    assert r.returncode == 1 and "did not move" in r.stderr, r.stderr


# --- a bounded fuzz of the quarter car -------------------------------------------------------

FUZZ = r"""
import json, sys, math, random
sys.path.insert(0, sys.argv[1])
from conftest import LogCapture, slave, step
rng = random.Random(int(sys.argv[3]))
fmu_path = sys.argv[2]
report = []
for case in range(int(sys.argv[4])):
    log = LogCapture()
    fmu, vr = slave(fmu_path, log, name=f"fuzz{case}")
    spec = {
        "m1": 10 ** rng.uniform(-1, 3), "m2": 10 ** rng.uniform(0, 3.5), "internal_step": 10 ** rng.uniform(-12, 0),
        "road_frequency": rng.choice([0.0, 2.0, 10 ** rng.uniform(-2, 3)]), "road_amplitude": rng.choice([0.0, 0.005, 10 ** rng.uniform(-6, 0)]),
        "integrator": rng.choice([0, 1]), "road": rng.choice([0, 1, 2, 3]), "max_stages": rng.choice([7, 1000, 200000]),
        "rtol": 10 ** rng.uniform(-12, -2),
    }
    steps = [10 ** rng.uniform(-7, 2) for _ in range(rng.randint(1, 6))]
    outcome = {"spec": spec, "steps": steps, "statuses": []}
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.setInteger([vr["integrator"], vr["road"], vr["max_stages"]], [spec["integrator"], spec["road"], spec["max_stages"]])
        fmu.setReal([vr[k] for k in ["m1", "m2", "internal_step", "road_frequency", "road_amplitude", "rtol"]],
                    [spec[k] for k in ["m1", "m2", "internal_step", "road_frequency", "road_amplitude", "rtol"]])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t = 0.0
        for h in steps:
            s = step(fmu, t, h)
            outcome["statuses"].append(s)
            if s != 0:
                break
            t += h
            vals = fmu.getReal([vr["z1"], vr["z2"], vr["F_d"], vr["wellposedness_margin"]])
            if not all(math.isfinite(v) for v in vals):
                outcome["nonfinite_ok"] = vals
            if vals[3] <= 0:
                outcome["bad_margin"] = vals[3]
    except Exception as e:
        outcome["exception"] = str(e)
    outcome["logged"] = bool(log.messages)
    fmu.freeInstance()
    report.append(outcome)
print(json.dumps(report))
"""


def test_a_bounded_fuzz_ends_every_case_in_a_result_or_a_logged_error(fmus):
    r = subprocess.run([sys.executable, "-c", FUZZ, str(HERE), fmus["quarter_car"], "7", "120"], capture_output=True,
                       text=True, timeout=110)
    assert r.returncode == 0, r.stderr[-2000:]
    report = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(report) == 120
    for c in report:
        assert "nonfinite_ok" not in c and "bad_margin" not in c, c
        failed = "exception" in c or any(s != 0 for s in c["statuses"])
        assert not failed or c["logged"], f"a failure without a message: {c}"
    ok = sum(1 for c in report if "exception" not in c and all(s == 0 for s in c["statuses"]))
    assert 10 < ok < 120, ok  # both paths are exercised


# --- a bounded fuzz of Model Exchange sequences, declared ranges and saved states ------------

FUZZ_ME = r"""
import ctypes, json, math, random, sys
sys.path.insert(0, sys.argv[1])
from conftest import LogCapture, _KEEP, slave, unzipped
from fmpy import calloc, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Model, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)
rng = random.Random(int(sys.argv[3]))
fmu_path = sys.argv[2]
md = read_model_description(fmu_path)
unzip = unzipped(fmu_path)
var = {v.name: v for v in md.modelVariables}
nx = md.numberOfContinuousStates
tunable = [v for v in md.modelVariables if v.type == "Real" and v.causality == "parameter" and v.variability != "constant"]

def model(log, name):
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    _KEEP.append(cb)
    m = FMU2Model(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.modelExchange.modelIdentifier, instanceName=name)
    m.instantiate(callbacks=cb, loggingOn=True)
    return m

def value_for(v):
    # inside, at, or beyond the declared range, or not a number
    lo = float(v.min) if v.min is not None else -1e6
    hi = float(v.max) if v.max is not None else 1e6
    r = rng.random()
    if r < 0.75:
        return lo + (hi - lo) * rng.random() ** 3, "inside"
    if r < 0.9:
        return rng.choice([lo, hi]), "inside"
    beyond = [x for x, b in [(lo - abs(lo) - 1.0, v.min), (hi + abs(hi) + 1.0, v.max)] if b is not None]
    if r < 0.96 and beyond:
        return rng.choice(beyond), "beyond"
    return rng.choice([math.nan, math.inf, -math.inf]), "beyond"

report = []
for case in range(int(sys.argv[4])):
    log = LogCapture()
    m = model(log, f"me{case}")
    out = {"calls": [], "silent": [], "nonfinite": [], "accepted_beyond": []}
    def call(name, f, *a):
        n = len(log.messages)
        try:
            r = f(*a)
            out["calls"].append((name, 0))
            return r
        except FMICallException as e:
            out["calls"].append((name, e.status))
            if len(log.messages) == n:
                out["silent"].append(name)
            return None
    call("setupExperiment", m.setupExperiment, None, 0.0)
    for v in rng.sample(tunable, min(len(tunable), rng.randint(0, 4))):
        x, where = value_for(v)
        n = len(out["calls"])
        call("setReal " + v.name, m.setReal, [v.valueReference], [x])
        if where == "beyond" and out["calls"][n][1] == 0:
            out["accepted_beyond"].append((v.name, x))
    call("enterInitializationMode", m.enterInitializationMode)
    call("exitInitializationMode", m.exitInitializationMode)
    call("newDiscreteStates", m.newDiscreteStates)
    call("enterContinuousTimeMode", m.enterContinuousTimeMode)
    t, saved = 0.0, None
    buf = (ctypes.c_double * nx)()
    for _ in range(rng.randint(3, 25)):
        op = rng.choice(["time", "states", "deriv", "deriv", "step", "event", "get_state", "set_state", "to_cs"])
        if op == "time":
            # a refused call ends the sequence (the instance is in Error): bad ones are rarer
            t = rng.choice([t + 10 ** rng.uniform(-6, 0)] * 6 + [t - 0.5, math.nan, 1.7e9])
            call("setTime", m.setTime, t)
        elif op == "states":
            bad = rng.random() < 0.2
            x = [rng.choice([0.0, rng.gauss(0, 0.01), rng.gauss(0, 1.0)] + ([1e300, math.nan] if bad else [])) for _ in range(nx)]
            call("setContinuousStates", m.setContinuousStates, (ctypes.c_double * nx)(*x), nx)
        elif op == "deriv":
            if call("getDerivatives", m.getDerivatives, buf, nx) is not None or out["calls"][-1][1] == 0:
                if out["calls"][-1][1] == 0 and not all(math.isfinite(d) for d in buf):
                    out["nonfinite"].append(list(buf))
        elif op == "step":
            call("completedIntegratorStep", m.completedIntegratorStep)
        elif op == "event":
            call("enterEventMode", m.enterEventMode)
            call("newDiscreteStates", m.newDiscreteStates)
            call("enterContinuousTimeMode", m.enterContinuousTimeMode)
        elif op == "get_state":
            saved = call("getFMUstate", m.getFMUstate)
        elif op == "set_state" and saved is not None:
            call("setFMUstate", m.setFMUstate, saved)
        elif op == "to_cs" and saved is not None:
            # a Model Exchange state is no co-simulation state: refused, naming both
            blob = call("serializeFMUstate", m.serializeFMUstate, saved)
            if blob is not None:
                cs_log = LogCapture()
                s, _ = slave(fmu_path, cs_log, name=f"cs{case}")
                try:
                    st = s.deSerializeFMUstate(blob)
                    s.setFMUstate(st)
                    out["cross_accepted"] = True
                except FMICallException:
                    out["cross_refused_with"] = cs_log.text()[-300:]
                s.freeInstance()
    m.freeInstance()
    out["ok"] = all(s == 0 for _, s in out["calls"])
    report.append(out)
print(json.dumps(report))
"""


@pytest.mark.parametrize("which", ["quarter_car", "damper"])
def test_a_model_exchange_fuzz_ends_every_call_in_a_result_or_a_logged_error(fmus, which):
    """Random Model Exchange call sequences (times forward, backward, NaN and on a Unix clock;
    states small, huge and NaN; events; saved states restored and carried to co-simulation),
    after parameters inside, at and beyond their declared ranges. Each call returns OK with
    finite derivatives, or fails with a message; nothing beyond a declared range is taken; a
    Model Exchange state never enters a co-simulation instance; no case hangs or crashes."""
    r = subprocess.run([sys.executable, "-c", FUZZ_ME, str(HERE), fmus[which], "11", "60"], capture_output=True,
                       text=True, timeout=110)
    assert r.returncode == 0, r.stderr[-2000:]
    report = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(report) == 60
    for c in report:
        assert not c["silent"], f"a failure without a message: {c}"
        assert not c["nonfinite"], f"non-finite derivatives returned OK: {c}"
        assert not c["accepted_beyond"], f"a value beyond its declared range taken: {c}"
        assert "cross_accepted" not in c, c
        if "cross_refused_with" in c:
            assert "Model Exchange" in c["cross_refused_with"] and "co-simulation" in c["cross_refused_with"], c
    ok = sum(1 for c in report if c["ok"])
    assert 5 < ok < 60, ok  # both paths are exercised
    assert any("cross_refused_with" in c for c in report)


# --- a bounded fuzz of malformed rig records through the CLI ---------------------------------

def corrupt(rng, lines):
    """One random corruption of a CSV record's lines (the header is line 0)."""
    rows = list(lines)
    k = rng.randrange(1, len(rows))
    kind = rng.choice(["cell", "cells", "short", "long", "truncate", "header", "bom_crlf", "swap", "blank", "repeat", "huge"])
    if kind in ("cell", "cells", "huge"):
        for _ in range(1 if kind != "cells" else rng.randint(2, 200)):
            k = rng.randrange(1, len(rows))
            cells = rows[k].split(",")
            cells[rng.randrange(len(cells))] = rng.choice(
                ["", "nan", "inf", "-inf", "abc", "1e308", "-1e308", "1,5", '"7"', "0x10", "１"] if kind != "huge" else ["1e308", "-9e307", "1e-320"])
            rows[k] = ",".join(cells)
    elif kind == "short":
        rows[k] = rows[k].rsplit(",", 1)[0]
    elif kind == "long":
        rows[k] += ",1,2"
    elif kind == "truncate":
        text = "\n".join(rows)
        return text[: rng.randrange(len(rows[0]), len(text))], kind
    elif kind == "header":
        rows[0] = rng.choice(["time_s,length_m,length_m", "time_s;length_m;force_N", "", "time_s,length_m", "t,l,f"])
    elif kind == "bom_crlf":
        return "\ufeff" + "\r\n".join(rows) + "\r\n", kind
    elif kind == "swap":
        for _ in range(rng.randint(1, 50)):
            a, b = rng.randrange(1, len(rows)), rng.randrange(1, len(rows))
            rows[a], rows[b] = rows[b], rows[a]
    elif kind == "blank":
        rows.insert(k, "")
    elif kind == "repeat":
        rows[k:k] = [rows[k]] * rng.randint(1, 300)
    return "\n".join(rows) + "\n", kind


def test_malformed_rig_records_end_in_a_model_or_an_error_that_names_the_file(loli, tmp_path):
    """Corrupted copies of a rig record (cells, rows, header, encoding, order, truncation):
    `loli train` ends within its time limit in a model with finite weights, or in rc 1 with a
    short message that names the file; never a panic, a hang or a half-written output."""
    import random
    base = tmp_path / "rig.csv"
    assert run(loli, "rig", "--excitation", "random", "--duration", "4", "-o", str(base)).returncode == 0
    lines = base.read_text().splitlines()
    rng = random.Random(5)
    outcomes = []
    for case in range(24):
        text, kind = corrupt(rng, lines)
        data = tmp_path / f"bad{case}.csv"
        data.write_text(text, encoding="utf-8")
        out = tmp_path / f"p{case}.json"
        r = subprocess.run([loli, "train", "--data", str(data), "-o", str(out)], capture_output=True, text=True, timeout=60)
        outcomes.append((kind, r.returncode))
        assert r.returncode in (0, 1), (kind, r.returncode, r.stderr[-1500:])
        assert len(r.stdout) + len(r.stderr) < 20_000, (kind, len(r.stderr))
        if r.returncode == 1:
            assert f"bad{case}.csv" in r.stderr and "panicked" not in r.stderr, (kind, r.stderr[-1500:])
            assert not out.exists(), kind
        else:
            p = json.loads(out.read_text())
            assert p["local_models"] and all(np.isfinite(w) for lm in p["local_models"] for w in lm["weights"]), kind
        assert not list(tmp_path.glob(f"p{case}.json.*")), "no temporary file left"
    codes = {c for _, c in outcomes}
    assert codes == {0, 1}, outcomes  # both paths are exercised
