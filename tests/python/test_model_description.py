"""The model description a tool's GUI shows: checkers clean, Enumerations, units and display
units, physical ranges, dates, dependencies that hold when each input is perturbed, and the
damper chosen without strings."""
import ctypes
import datetime
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from conftest import DEFAULT_PARAMS, LogCapture, initialized, pack, refused_set, simulate_logged, slave, unzipped

ROOT = Path(__file__).resolve().parents[2]


def linear_ut_damper(path, c=1500.0, md=-5.0, cu=800.0, ct=-4.0):
    """F = c v + md a + cu u + ct (T - 20): one local model that uses every FMU input but l."""
    boxes = [("v", "m/s", -2.0, 2.0, c), ("a", "m/s2", -300.0, 300.0, md), ("u", "V", 0.0, 1.0, cu), ("T", "degC", 20.0, 80.0, ct)]
    offset = sum(k * lo for _, _, lo, _, k in boxes) - ct * 20.0
    d = {
        "format": "loli-damper", "version": 1,
        "inputs": [dict({"name": n, "unit": u, "lo": lo, "hi": hi}, **({"fmu_input": n} if n in ("u", "T") else {})) for n, u, lo, hi, _ in boxes],
        "output": {"name": "F", "unit": "N"}, "k_sigma": 1 / 3,
        "local_models": [{"centre": [0.5] * 4, "sigma": [1 / 3] * 4, "weights": [offset] + [k * (hi - lo) for _, _, lo, hi, k in boxes]}],
        "provenance": {"note": "linear damper with control and temperature"},
    }
    path.write_text(json.dumps(d))
    return path


def test_fmpy_and_fmutool_find_nothing_to_complain_about(fmus):
    for name, fmu in fmus.items():
        assert validate_fmu(fmu) == [], name
        if shutil.which(str(ROOT / ".venv/bin/fmutool")) or (ROOT / ".venv/bin/fmutool").exists():
            r = subprocess.run([str(ROOT / ".venv/bin/fmutool"), "-input", fmu, "-check"], capture_output=True, text=True)
            text = r.stdout + r.stderr
            assert "No semantic error" in text and "compliant with FMI-2.0" in text, text
            assert "ERROR" not in text, text


def test_choices_are_enumerations_with_named_items(fmus):
    md = read_model_description(fmus["quarter_car"])
    var = {v.name: v for v in md.modelVariables}
    items = lambda n: [i.name for i in var[n].declaredType.items]
    assert var["road"].type == "Enumeration" and items("road") == ["external", "harmonic", "iso8608", "bump"]
    assert items("road_class") == list("ABCDEFGH")
    assert items("integrator") == ["adaptive", "rk4"]
    assert var["damper"].type == "Enumeration" and items("damper") == ["damper"]


def test_every_real_has_a_unit_and_the_gui_gets_display_units(fmus):
    for name, fmu in fmus.items():
        md = read_model_description(fmu)
        for v in md.modelVariables:
            if v.type == "Real":
                unit = v.unit or (v.declaredType.unit if v.declaredType else None)
                assert unit, f"{name}: {v.name} has no unit"
        display = {d.name for u in md.unitDefinitions for d in u.displayUnits}
        assert "mm" in display, name
    md = read_model_description(fmus["quarter_car"])
    var = {v.name: v for v in md.modelVariables}
    assert var["vehicle_speed"].declaredType.displayUnit == "km/h"
    assert var["k1"].declaredType.displayUnit == "kN/m"
    assert var["z2"].declaredType.displayUnit == "mm"


def test_physical_parameters_have_ranges_and_masses_a_positive_minimum(fmus):
    var = {v.name: v for v in read_model_description(fmus["quarter_car"]).modelVariables}
    for n in ["m1", "m2", "k1", "k2"]:
        assert float(var[n].min) > 0, n
    for n in ["road_frequency", "road_amplitude", "vehicle_speed", "bump_length", "internal_step"]:
        assert var[n].min is not None and var[n].max is not None, n
        assert float(var[n].min) <= float(var[n].start) <= float(var[n].max), n


def test_the_description_is_dated_versioned_and_authored(fmus):
    for fmu in fmus.values():
        md = read_model_description(fmu)
        when = datetime.datetime.strptime(md.generationDateAndTime, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=datetime.timezone.utc)
        assert abs((datetime.datetime.now(datetime.timezone.utc) - when).total_seconds()) < 86400, "packed today"
        assert md.version and md.author


def declared(md):
    """{unknown name: set of known names} for Outputs and Derivatives."""
    names = [v.name for v in md.modelVariables]
    dep = {}
    for u in list(md.outputs) + list(md.derivatives):
        dep[u.variable.name] = {d.name for d in u.dependencies}
    return dep, names


def test_quarter_car_outputs_depend_on_exactly_the_declared_inputs(fmus, tmp_path):
    """Each input perturbed in turn at a moving point: whatever changes must be declared, and
    what the equations say must change does."""
    fmu_paths = pack(linear_ut_damper(tmp_path / "ut.json"), tmp_path / "fmu")
    md = read_model_description(fmu_paths["quarter_car"])
    dep, _ = declared(md)
    outputs = [u.variable.name for u in md.outputs if u.variable.type == "Real"]
    fmu, vr = slave(fmu_paths["quarter_car"])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setInteger([vr["road"]], [0])
    fmu.exitInitializationMode()
    t, h = 0.0, 1e-3
    for k in range(200):
        fmu.setReal([vr["z0"], vr["u"], vr["T"]], [0.01 * np.sin(20 * t), 0.5, 40.0])
        fmu.doStep(t, h)
        t += h
    base_in = dict(zip(["z0", "u", "T"], fmu.getReal([vr["z0"], vr["u"], vr["T"]])))
    base = dict(zip(outputs, fmu.getReal([vr[o] for o in outputs])))
    changed = {}
    for inp, dx in [("z0", 1e-3), ("u", 0.1), ("T", 5.0)]:
        fmu.setReal([vr[inp]], [base_in[inp] + dx])
        now = dict(zip(outputs, fmu.getReal([vr[o] for o in outputs])))
        fmu.setReal([vr[inp]], [base_in[inp]])
        changed[inp] = {o for o in outputs if now[o] != base[o]}
        for o in changed[inp]:
            assert inp in dep[o], f"{o} changes with {inp} but does not declare it"
    fmu.terminate()
    fmu.freeInstance()
    for o in ["z1_ddot", "z2_ddot", "l_ddot", "F_d"]:
        assert {"z0", "u", "T"} <= {i for i in changed if o in changed[i]}, o
    assert "F_tyre" in changed["z0"] and "z0_road" in changed["z0"]
    assert not any(o in changed[i] for i in changed for o in ["z1", "z2", "z1_dot", "z2_dot", "l", "l_dot", "E_damper"])


def test_derivatives_depend_on_exactly_the_declared_states_and_inputs(fmus, tmp_path):
    from fmpy.fmi2 import FMU2Model
    fmu_paths = pack(linear_ut_damper(tmp_path / "ut.json"), tmp_path / "fmu")
    md = read_model_description(fmu_paths["quarter_car"])
    dep, _ = declared(md)
    ders = [d.variable.name for d in md.derivatives]
    states = [md.modelVariables[[v.name for v in md.modelVariables].index(d.variable.name)] for d in md.derivatives]
    state_names = ["z1", "z2", "z1_dot", "z2_dot", "W_road", "E_damper"]
    m = FMU2Model(guid=md.guid, unzipDirectory=unzipped(fmu_paths["quarter_car"]), modelIdentifier="quarter_car", instanceName="d")
    m.instantiate()
    m.setupExperiment(startTime=0.0)
    m.enterInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    m.setInteger([vr["road"]], [0])
    m.exitInitializationMode()
    m.newDiscreteStates()
    m.enterContinuousTimeMode()
    x0 = [0.002, 0.004, 0.1, -0.2, 1.0, 2.0]
    n = len(x0)
    m.setReal([vr["z0"], vr["u"], vr["T"]], [0.005, 0.5, 40.0])

    def derivs(x):
        m.setContinuousStates((ctypes.c_double * n)(*x), n)
        buf = (ctypes.c_double * n)()
        m.getDerivatives(buf, n)
        return list(buf)

    base = derivs(x0)
    for i, s in enumerate(state_names):
        x = list(x0)
        x[i] += 1e-3
        now = derivs(x)
        for j, d in enumerate(ders):
            if now[j] != base[j]:
                assert s in dep[d], f"der {d} changes with state {s} but does not declare it"
    derivs(x0)
    for inp, dx in [("z0", 1e-3), ("u", 0.1), ("T", 5.0)]:
        old = m.getReal([vr[inp]])[0]
        m.setReal([vr[inp]], [old + dx])
        now = derivs(x0)
        m.setReal([vr[inp]], [old])
        hits = {d for j, d in enumerate(ders) if now[j] != base[j]}
        assert hits, inp
        for d in hits:
            assert inp in dep[d], f"{d} changes with {inp} but does not declare it"
    m.terminate()
    m.freeInstance()


def test_damper_outputs_depend_on_exactly_the_declared_inputs(tmp_path):
    fmu_paths = pack(linear_ut_damper(tmp_path / "ut.json"), tmp_path / "fmu")
    md = read_model_description(fmu_paths["damper"])
    dep, _ = declared(md)
    outs = ["F", "dF_dv", "dF_da", "energy"]
    fmu, vr = initialized(fmu_paths["damper"])
    fmu.setReal([vr["v"], vr["a"], vr["u"], vr["T"]], [0.2, 3.0, 0.4, 30.0])
    fmu.doStep(0.0, 0.01)
    base = fmu.getReal([vr[o] for o in outs])
    for inp in ["v", "a", "l", "u", "T"]:
        old = fmu.getReal([vr[inp]])[0]
        fmu.setReal([vr[inp]], [old + 0.1])
        now = fmu.getReal([vr[o] for o in outs])
        fmu.setReal([vr[inp]], [old])
        for o, b, x in zip(outs, base, now):
            if b != x:
                assert inp in dep[o], f"{o} changes with {inp}"
        if inp in ("v", "u", "T"):
            assert now[0] != base[0], f"F must change with {inp}"
        if inp == "l":
            assert now == base, "this damper has no input l"
    fmu.freeInstance()


def test_the_damper_enumeration_chooses_a_packed_file_and_parameter_file_wins(tmp_path):
    lin = tmp_path / "stiff.json"
    from loli_ref import linear_damper_file
    linear_damper_file(lin, 2000.0, 0.0)
    out = tmp_path / "fmu"
    subprocess.run([str(ROOT / "target/release/loli"), "pack", "--params", f"{DEFAULT_PARAMS},{lin}", "--out", str(out)],
                   check=True, capture_output=True)
    fmu = str(out / "damper.fmu")
    md = read_model_description(fmu)
    var = {v.name: v for v in md.modelVariables}
    items = var["damper"].declaredType.items
    assert [i.name for i in items] == ["damper", "stiff"] and [i.value for i in items] == ["1", "2"]
    fp = {i.name: int(i.description.rsplit("fingerprint ", 1)[1]) for i in items}
    assert fp["damper"] != fp["stiff"]
    sig = np.array([(0.0, 0.1, 0.0), (1.0, 0.1, 0.0)], dtype=[("time", float), ("v", float), ("a", float)])
    results = {}
    for sv in [{}, {"damper": 2}, {"damper": 2, "parameterFile": str(DEFAULT_PARAMS)}]:
        log = LogCapture()
        r = simulate_logged(fmu, log, input=sig, stop_time=0.1, start_values=sv, output=["F", "damper_fingerprint"],
                            debug_logging=True)
        results[json.dumps(sv)] = (r["F"][-1], int(r["damper_fingerprint"][-1]), log.text())
    F1, fp1, log1 = results["{}"]
    F2, fp2, log2 = results['{"damper": 2}']
    F3, fp3, _ = results[json.dumps({"damper": 2, "parameterFile": str(DEFAULT_PARAMS)})]
    assert fp1 == fp["damper"] and fp2 == fp["stiff"] and fp3 == fp["damper"], "parameterFile wins"
    assert F2 == pytest.approx(200.0, rel=1e-12) and F1 != F2 and F3 == F1
    assert f"damper = 2, fingerprint {fp2}" in log2 and "damper2.json" in log2, log2
    # a value with no packed file is refused, naming it
    text = refused_set(fmu, "damper", 3)
    assert "parameter damper = 3: names no packed damper" in text, text
