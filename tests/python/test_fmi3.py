"""The FMI 3.0 FMUs that `loli pack` writes beside the FMI 2.0 ones: schema-valid, the same
results (co-simulation to 1e-12, Model Exchange with CVode to the solver's tolerance), adjoint
derivatives equal to the transposed directional ones, saved states, time events, variable
dependencies and refusals, through fmpy's FMI 3.0 client and the Rust fmi-sim."""
import ctypes
import re
import shutil
import subprocess
import zipfile

from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.validation import validate_fmu

from conftest import unzipped
from test_model_exchange import FMI_SIM


class Log3:
    """An FMI 3.0 logger (fmpy's fmi3LogMessageCallback) that keeps every message."""

    def __init__(self):
        self.messages = []

    def __call__(self, env, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def text(self):
        return "\n".join(m for _, _, m in self.messages)


_KEEP = []


def vrs(md):
    return {v.name: v.valueReference for v in md.modelVariables}


def slave3(path, log=None, me=False):
    md = read_model_description(path)
    cls = FMU3Model if me else FMU3Slave
    iface = md.modelExchange if me else md.coSimulation
    fmu = cls(guid=md.guid, unzipDirectory=unzipped(path), modelIdentifier=iface.modelIdentifier, instanceName="fmi3")
    fmu.instantiate(loggingOn=log is not None, logMessage=log)
    _KEEP.append((fmu, log))
    return fmu, vrs(md), md


def dampers_inputs(t):
    v = 0.3 * np.sin(2 * np.pi * 3 * t)
    a = 0.3 * 2 * np.pi * 3 * np.cos(2 * np.pi * 3 * t)
    return np.array(list(zip(t, v, a)), dtype=[("time", float), ("v", float), ("a", float)])


def test_the_fmi3_fmus_validate_and_carry_what_fmi3_defines(fmus, fmus3):
    for name, path in {**fmus, **{k + "3": v for k, v in fmus3.items()}}.items():
        assert validate_fmu(path) == [], name
    for name, path in fmus3.items():
        md = read_model_description(path, validate=True)  # the FMI 3.0 schema
        assert md.fmiVersion == "3.0" and md.modelExchange and md.coSimulation, name
        assert md.guid == read_model_description(fmus[name]).guid, "one instantiation token, the FMI 2.0 GUID"
        time = [v for v in md.modelVariables if v.causality == "independent"]
        assert [(v.name, v.valueReference) for v in time] == [("time", 0)]
        # one value reference per variable (FMI 3.0), the FMI 2.0 variables in their order
        md2 = read_model_description(fmus[name])
        assert [v.name for v in md.modelVariables[1:]] == [v.name for v in md2.modelVariables]
        assert len({v.valueReference for v in md.modelVariables}) == len(md.modelVariables)
        kinds = {v.name: v.type for v in md.modelVariables}
        assert kinds["damper"] == "Enumeration" and kinds["parameterFile"] == "String" and kinds["damper_fingerprint"] == "Int32"
        units = {v.name: (v.declaredType.unit if v.declaredType else v.unit) for v in md.modelVariables}
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            assert f"binaries/x86_64-linux/{name}.so" in names and "documentation/index.html" in names
            assert "documentation/licenses/license.txt" in names, "FMI 3.0's licence entry point"
            assert not any(n.startswith("binaries/linux64") for n in names)
            card = z.read("documentation/index.html").decode()
            assert "FMI 3.0 (value references" in card and "co-simulation and Model Exchange" in card and "x86_64-linux" in card
            if name == "damper":
                terminals = z.read("terminalsAndIcons/terminalsAndIcons.xml").decode()
                # the FMI 3.0 schema of terminals and icons, as fmpy ships it
                from lxml import etree
                import fmpy
                xsd = etree.XMLSchema(file=str(Path(fmpy.__file__).parent / "schema" / "fmi3" / "fmi3TerminalsAndIcons.xsd"))
                assert xsd.validate(etree.fromstring(terminals.encode())), xsd.error_log
                members = re.findall(r'variableName="([^"]+)"', terminals)
                assert members == ["v", "a", "l", "F"] and all(m in kinds for m in members)
                assert units["F"] == "N" and units["v"] == "m/s"
        # declared ranges are those of FMI 2.0
        ranges2 = {v.name: (v.min, v.max) for v in md2.modelVariables}
        for v in md.modelVariables[1:]:
            assert (v.min, v.max) == ranges2[v.name], v.name


def test_co_simulation_equals_fmi2_on_the_default_road_and_the_damper(fmus, fmus3):
    kw = dict(stop_time=2.0, output_interval=1e-3, fmi_type="CoSimulation")
    r2, r3 = simulate_fmu(fmus["quarter_car"], **kw), simulate_fmu(fmus3["quarter_car"], **kw)
    for n in ["z1", "z2", "l_ddot", "F_d", "E_damper", "W_road", "wellposedness_margin"]:
        scale = max(1.0, np.max(np.abs(r2[n])))
        assert np.max(np.abs(r3[n] - r2[n])) <= 1e-12 * scale, n
    assert np.ptp(r3["z2"]) > 1e-3, "the car moved"
    sig = dampers_inputs(np.linspace(0, 1, 201))
    d2 = simulate_fmu(fmus["damper"], input=sig, stop_time=1.0, output_interval=5e-3, output=["F", "dF_da", "energy"])
    d3 = simulate_fmu(fmus3["damper"], input=sig, stop_time=1.0, output_interval=5e-3, output=["F", "dF_da", "energy"])
    for n in ["F", "dF_da", "energy"]:
        assert np.max(np.abs(d3[n] - d2[n])) <= 1e-12 * max(1.0, np.max(np.abs(d2[n]))), n
    assert np.ptp(d3["F"]) > 100.0


def test_model_exchange_with_cvode_matches_co_simulation_to_the_solver_tolerance(fmus, fmus3):
    kw = dict(stop_time=1.0, output_interval=1e-3, relative_tolerance=1e-8)
    cs = simulate_fmu(fmus3["quarter_car"], fmi_type="CoSimulation", **kw)
    me3 = simulate_fmu(fmus3["quarter_car"], fmi_type="ModelExchange", solver="CVode", **kw)
    me2 = simulate_fmu(fmus["quarter_car"], fmi_type="ModelExchange", solver="CVode", **kw)
    for n in ["z2", "l", "E_damper"]:
        assert np.max(np.abs(me3[n] - me2[n])) <= 1e-9 * np.ptp(me2[n]), n
        assert np.max(np.abs(me3[n] - cs[n])) <= 1e-4 * np.ptp(cs[n]), n
    # the damper's Model Exchange (its state: the dissipated energy) under the same inputs
    sig = dampers_inputs(np.linspace(0, 1, 201))
    kw = dict(input=sig, stop_time=1.0, output_interval=5e-3, output=["F", "energy"], fmi_type="ModelExchange",
              solver="CVode", relative_tolerance=1e-8)
    d2, d3 = simulate_fmu(fmus["damper"], **kw), simulate_fmu(fmus3["damper"], **kw)
    for n in ["F", "energy"]:
        assert np.max(np.abs(d3[n] - d2[n])) <= 1e-9 * np.ptp(d2[n]), n
    assert d3["energy"][-1] > 0.0, "a damper dissipates"


def test_adjoint_derivatives_are_the_transposed_directional_ones(fmus3):
    fmu, vr, md = slave3(fmus3["damper"])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setFloat64([vr["v"], vr["a"]], [0.21, -3.5])
    fmu.doStep(0.0, 1e-3)
    unknowns = [vr["F"], vr["power"]]
    knowns = [vr["v"], vr["a"], vr["energy"]]
    # the Jacobian column by column (directional) and row by row (adjoint)
    cols = np.array([fmu.getDirectionalDerivative(unknowns, knowns, list(e)) for e in np.eye(3)]).T
    # (fmpy sizes the adjoint's sensitivity by the unknowns unless told; FMI 3.0 gives it one
    # entry per known, and the FMU checks that)
    rows = np.array([fmu.getAdjointDerivative(unknowns, knowns, list(e), nSensitivity=3) for e in np.eye(2)])
    assert np.allclose(rows, cols, rtol=1e-12, atol=0.0), (rows, cols)
    # a random seed: sᵀ(J w) = (Jᵀ s)ᵀ w
    rng = np.random.default_rng(3)
    s, w = rng.normal(size=2), rng.normal(size=3)
    jw = np.array(fmu.getDirectionalDerivative(unknowns, knowns, list(w)))
    jts = np.array(fmu.getAdjointDerivative(unknowns, knowns, list(s), nSensitivity=3))
    assert s @ jw == pytest.approx(jts @ w, rel=1e-12)
    # and they are the exact partials the FMU outputs
    dF_dv, dF_da = fmu.getFloat64([vr["dF_dv"], vr["dF_da"]])
    assert cols[0, 0] == pytest.approx(dF_dv, rel=1e-12) and cols[0, 1] == pytest.approx(dF_da, rel=1e-12)
    fmu.terminate()
    fmu.freeInstance()


def test_a_saved_and_serialized_state_continues_bit_identically(fmus3):
    fmu, vr, _ = slave3(fmus3["quarter_car"])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    out = [vr["z2"], vr["F_d"], vr["E_damper"]]
    t, h = 0.0, 1e-3
    for _ in range(300):
        fmu.doStep(t, h)
        t += h
    blob = fmu.serializeFMUState(fmu.getFMUState())
    ref = []
    for _ in range(200):
        fmu.doStep(t + len(ref) * h, h)
        ref.append(fmu.getFloat64(out))
    fmu.setFMUState(fmu.deserializeFMUState(blob))
    assert fmu.getFloat64([0])[0] == pytest.approx(t, abs=1e-12), "the independent variable time is restored"
    again = []
    for _ in range(200):
        fmu.doStep(t + len(again) * h, h)
        again.append(fmu.getFloat64(out))
    assert np.array_equal(np.array(ref), np.array(again))
    fmu.terminate()
    fmu.freeInstance()


def test_update_discrete_states_announces_the_bump_roads_time_events(fmus3):
    fmu, vr, _ = slave3(fmus3["quarter_car"], me=True)
    fmu.enterInitializationMode()
    fmu.setInt64([vr["road"]], [3])  # bump
    fmu.setFloat64([vr["bump_start"], vr["bump_length"], vr["vehicle_speed"]], [0.2, 0.5, 5.0])
    fmu.exitInitializationMode()
    need, terminate, _, _, defined, next_time = fmu.updateDiscreteStates()
    assert not need and not terminate
    assert defined and next_time == pytest.approx(0.2, abs=1e-12), "the bump begins at bump_start"
    fmu.enterContinuousTimeMode()
    fmu.setTime(0.2)
    fmu.enterEventMode()
    _, _, _, _, defined, next_time = fmu.updateDiscreteStates()
    assert defined and next_time == pytest.approx(0.2 + 0.5 / 5.0, abs=1e-12), "and ends a length later"
    fmu.terminate()
    fmu.freeInstance()


def _dependencies(fmu, dependent, n):
    arrays = [(ctypes.c_size_t * n)(), (ctypes.c_uint32 * n)(), (ctypes.c_size_t * n)(), (ctypes.c_int * n)()]
    fmu.fmi3GetVariableDependencies(fmu.component, dependent, *arrays, n)
    assert list(arrays[3]) == [5] * n, "fmi3Dependent"
    return [list(a) for a in arrays]


def test_variable_dependencies_are_the_model_structure(fmus3):
    for name, path in fmus3.items():
        fmu, vr, md = slave3(path)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        listed = [(u.variable.valueReference, sorted(d.valueReference for d in u.dependencies))
                  for u in md.outputs + md.derivatives]
        assert listed, name
        for dependent, deps in listed:
            # fmpy 0.3.32's getNumberOfVariableDependencies passes byref(c_size_t), the type:
            # the C function is called directly
            n = ctypes.c_size_t()
            fmu.fmi3GetNumberOfVariableDependencies(fmu.component, dependent, ctypes.byref(n))
            n = n.value
            got = [] if n == 0 else _dependencies(fmu, dependent, n)
            assert n == len(deps), (name, dependent)
            assert got == [] or (sorted(got[1]) == deps and got[0] == got[2] == [0] * n), (name, dependent, got)
        fmu.terminate()
        fmu.freeInstance()


def test_refusals_name_the_variable_in_fmi3_terms(fmus3, tmp_path):
    from fmpy.fmi1 import FMICallException
    log = Log3()
    fmu, vr, _ = slave3(fmus3["quarter_car"], log)
    with pytest.raises(FMICallException):
        fmu.setFloat64([0], [1.0])
    assert "time (value reference 0) is the independent variable" in log.text()
    fmu.freeInstance()
    log = Log3()
    fmu, vr, _ = slave3(fmus3["quarter_car"], log)
    with pytest.raises(FMICallException):
        fmu.setFloat64([vr["road"]], [1.0])
    assert f"value reference {vr['road']} is road (Enumeration (Int64)), not a Float64 variable" in log.text(), log.text()
    fmu.freeInstance()
    log = Log3()
    fmu, vr, _ = slave3(fmus3["quarter_car"], log)
    with pytest.raises(FMICallException):
        fmu.setFloat64([vr["m1"]], [-3.0])
    assert "fmi3SetFloat64: m1 = -3.0 is beyond its minimum" in log.text(), log.text()
    fmu.freeInstance()
    # an ill-posed car is refused at initialization, with the numbers, through the FMI 3.0 logger
    log = Log3()
    fmu, vr, _ = slave3(fmus3["quarter_car"], log)
    fmu.enterInitializationMode()
    fmu.setFloat64([vr["m1"]], [0.5])
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    text = log.text()
    assert "fmi3ExitInitializationMode" in text and "ill-posed" in text and "m1 = 0.5 kg" in text, text
    fmu.freeInstance()


def test_the_parameter_file_is_swapped_through_the_fmi3_string(fmus3, tmp_path, default_params):
    import copy
    import json
    d = copy.deepcopy(default_params)
    for lm in d["local_models"]:
        lm["weights"] = [2 * w for w in lm["weights"]]
    (tmp_path / "twice.json").write_text(json.dumps(d))
    forces = []
    for pf in ["", str(tmp_path / "twice.json")]:
        fmu, vr, _ = slave3(fmus3["damper"])
        fmu.setString([vr["parameterFile"]], [pf])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.setFloat64([vr["v"], vr["a"]], [0.2, 1.0])
        forces.append(fmu.getFloat64([vr["F"]])[0])
        assert fmu.getString([vr["parameterFile"]]) == [pf]
        fmu.terminate()
        fmu.freeInstance()
    assert forces[1] == pytest.approx(2 * forces[0], rel=1e-9)


@pytest.mark.skipif(FMI_SIM is None, reason="needs the Rust fmi-sim (`cargo install --locked fmi-sim`, scripts/setup.sh does it)")
@pytest.mark.parametrize("interface", ["co-simulation", "model-exchange"])
def test_the_rust_fmi_sim_runs_the_fmi3_quarter_car(fmus3, tmp_path, interface):
    # fmi-sim 0.7 (its fmi-schema 0.8, the newest in the registry) parses FMI 3.0 strictly and
    # lacks standard attributes: BaseUnit's K and A (it expects k and a) and a Float64
    # variable's own unit, displayUnit, quantity and nominal. It gets a copy of the FMU whose
    # model description drops those attributes; the binary and the rest are the packed FMU's.
    src = tmp_path / "src"
    with zipfile.ZipFile(fmus3["quarter_car"]) as z:
        z.extractall(src)
    md = (src / "modelDescription.xml").read_text()
    md = re.sub(r' (K|A)="[^"]*"', "", md)
    md = re.sub(r'<(Float64|Int32|Enumeration) [^>]*>',
                lambda m: re.sub(r' (unit|displayUnit|quantity|nominal|unbounded|relativeQuantity)="[^"]*"', "", m.group(0)), md)
    (src / "modelDescription.xml").write_text(md)
    copy = tmp_path / "qc3.fmu"
    with zipfile.ZipFile(copy, "w", zipfile.ZIP_DEFLATED) as z:
        for p in src.rglob("*"):
            if p.is_file():
                z.write(p, p.relative_to(src).as_posix())
    out = tmp_path / "out.csv"
    r = subprocess.run([FMI_SIM, "--model", str(copy), "-o", str(out), interface, "--step", "1e-4", "-f", "1", "-n", "0"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    data = np.genfromtxt(out, delimiter=",", names=True)
    ref = simulate_fmu(fmus3["quarter_car"], fmi_type="CoSimulation", stop_time=1.0, output_interval=1e-3, output=["z2"])
    z2 = np.interp(ref["time"], data["time"], data["z2"])
    tol = 1e-6 if interface == "co-simulation" else 2e-2
    assert np.max(np.abs(z2 - ref["z2"])) <= tol * np.ptp(ref["z2"]), interface


def test_several_packed_dampers_validate_and_are_chosen_by_the_int64_enumeration(tmp_path, default_params):
    import copy
    import json
    from conftest import pack
    d = copy.deepcopy(default_params)
    for lm in d["local_models"]:
        lm["weights"] = [1.5 * w for w in lm["weights"]]
    (tmp_path / "soft.json").write_text(json.dumps(default_params))
    (tmp_path / "hard.json").write_text(json.dumps(d))
    out = tmp_path / "fmu"
    from conftest import LOLI
    subprocess.run([str(LOLI), "pack", "--params", f"{tmp_path / 'soft.json'},{tmp_path / 'hard.json'}", "--out", str(out)],
                   check=True, capture_output=True)
    fmu3 = str(out / "quarter_car-fmi3.fmu")
    assert validate_fmu(fmu3) == [] and validate_fmu(str(out / "damper-fmi3.fmu")) == []
    md = read_model_description(fmu3)
    items = [i.name for i in next(t for t in md.typeDefinitions if t.name == "DamperChoice").items]
    assert items == ["soft", "hard"]
    forces = {}
    for choice in [1, 2]:
        fmu, vr, _ = slave3(fmu3)
        fmu.setInt64([vr["damper"]], [choice])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for k in range(50):
            fmu.doStep(k * 1e-3, 1e-3)
        forces[choice] = fmu.getFloat64([vr["F_d"]])[0]
        assert fmu.getInt64([vr["damper"]]) == [choice]
        fmu.terminate()
        fmu.freeInstance()
    assert forces[1] != forces[2]
    fmu, vr, _ = slave3(fmu3, Log3())
    from fmpy.fmi1 import FMICallException
    with pytest.raises(FMICallException):
        fmu.setInt64([vr["damper"]], [2**40])
    fmu.freeInstance()
