"""The packaged FMU through fmpy: validation, and a 1 s co-simulation with constant inputs.

Run by `cargo xtask test` (which builds the FMU first); the FMU's path comes from
PARCEL_LIFT_FMU, else target/fmu/parcel_lift_controller.fmu.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

ROOT = Path(__file__).resolve().parents[2]
FMU = os.environ.get("PARCEL_LIFT_FMU", str(ROOT / "target/fmu/parcel_lift_controller.fmu"))


def test_fmpy_finds_no_problems():
    assert validate_fmu(FMU) == []
    fmpy_cli = Path(sys.executable).parent / "fmpy"
    out = subprocess.run([str(fmpy_cli), "validate", FMU], capture_output=True, text=True, check=True)
    assert "No problems found" in out.stdout, out.stdout + out.stderr


def test_model_description():
    md = read_model_description(FMU)
    assert md.fmiVersion == "2.0"
    assert md.coSimulation.modelIdentifier == "parcel_lift_controller"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    causality = [v.causality for v in md.modelVariables]
    assert (causality.count("input"), causality.count("output"), causality.count("parameter")) == (37, 89, 143)
    names = [v.name for v in md.modelVariables]
    assert len(set(names)) == len(names)
    assert len({v.valueReference for v in md.modelVariables}) == len(names)
    kfi = next(v for v in md.modelVariables if v.name == "hybrid.kfi")
    assert kfi.causality == "parameter" and kfi.unit == "1/s" and float(kfi.start) > 0


def constant_inputs(md, overrides, stop_time):
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    values = {v.name: float(v.start) for v in inputs}
    values.update(overrides)
    dtype = [("time", np.float64)] + [(v.name, np.float64) for v in inputs]
    rows = [tuple([t] + [values[v.name] for v in inputs]) for t in (0.0, stop_time)]
    return np.array(rows, dtype=dtype)


def test_one_second_with_constant_inputs_gives_finite_torques():
    md = read_model_description(FMU)
    pose = [0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0]
    overrides = {f"arm{a}.q[{j + 1}]": q for a in (1, 2) for j, q in enumerate(pose)}
    signals = constant_inputs(md, overrides, 1.0)
    outputs = [f"arm{a}.tau[{j}]" for a in (1, 2) for j in range(1, 8)] + ["phase", "failure_code", "force_internal"]
    result = simulate_fmu(
        FMU,
        stop_time=1.0,
        output_interval=1.0 / 240.0,
        input=signals,
        output=outputs,
        start_values={"hybrid.kfi": 30.0},
    )
    assert len(result) >= 240
    tau = np.array([[row[name] for name in outputs[:14]] for row in result])
    assert np.all(np.isfinite(tau))
    # The arms are driven after every step (the outputs at t = 0 precede the first step):
    # at the first step A2 holds the arm's weight against gravity.
    assert np.all(np.max(np.abs(tau[1:]), axis=1) > 1.0)
    assert abs(tau[1, 1]) > 10.0
    assert np.all(result["phase"] == 0)  # pre-grasp (the schedule's first 2 s)
    assert np.all(result["failure_code"] == 0)


def test_state_serialization_and_errors_through_ctypes():
    """fmpy's FMU2Slave (ctypes): a saved, serialized and restored state replays exactly, and a
    step at the wrong communication point is refused with a message through the C logger."""
    import shutil
    from ctypes import byref

    from fmpy import extract
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy

    md = read_model_description(FMU)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    messages = []

    def collect(env, name, status, category, message):
        messages.append((name.decode(), status, category.decode(), message.decode()))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(collect)
    # fmpy's C proxy formats the variadic message ("%s" and the text) before calling `collect`.
    addLoggerProxy(byref(callbacks))
    unzipdir = extract(FMU)
    try:
        fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="ctypes",
        )
        fmu.instantiate(callbacks=callbacks, loggingOn=True)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        h = 1.0 / 240.0
        pose = [0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0]
        names = [f"arm{a}.q[{j + 1}]" for a in (1, 2) for j in range(7)]

        def run(k0, k1):
            rows = []
            for k in range(k0, k1):
                t = k * h
                values = [q + 0.05 * np.sin(2 * t + i) for i, q in enumerate(pose * 2)]
                fmu.setReal([vr[n] for n in names], values)
                fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
                rows.append(fmu.getReal(outputs))
            return np.array(rows)

        run(0, 240)
        state = fmu.getFMUstate()
        first = run(240, 720)
        fmu.setFMUstate(state)
        again = run(240, 720)
        assert np.array_equal(first.view(np.uint64), again.view(np.uint64))
        blob = fmu.serializeFMUstate(state)
        copy = fmu.deSerializeFMUstate(blob)
        fmu.setFMUstate(copy)
        third = run(240, 720)
        assert np.array_equal(first.view(np.uint64), third.view(np.uint64))
        fmu.freeFMUstate(state)
        fmu.freeFMUstate(copy)

        assert messages == []
        with pytest.raises(FMICallException) as error:
            fmu.doStep(currentCommunicationPoint=0.123, communicationStepSize=h)
        assert error.value.status == 3  # fmi2Error
        assert len(messages) == 1, messages
        name, status, category, text = messages[0]
        assert (name, status, category) == ("ctypes", 3, "logStatusError")
        assert text.startswith("fmi2DoStep: currentCommunicationPoint = 0.123 does not match"), text
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)


def test_fmpy_simulate_cli_with_an_input_csv(tmp_path):
    """`fmpy simulate` (the command line) runs the FMU standalone for 1 s from an input CSV."""
    md = read_model_description(FMU)
    pose = [0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0]
    overrides = {f"arm{a}.q[{j + 1}]": q for a in (1, 2) for j, q in enumerate(pose)}
    signals = constant_inputs(md, overrides, 1.0)
    csv_in = tmp_path / "inputs.csv"
    header = ",".join(f'"{n}"' for n in signals.dtype.names)
    np.savetxt(csv_in, signals.view((np.float64, len(signals.dtype.names))), delimiter=",", header=header, comments="")
    csv_out = tmp_path / "outputs.csv"
    outputs = [f"arm{a}.tau[{j}]" for a in (1, 2) for j in range(1, 8)] + ["mass_estimate"]
    fmpy_cli = Path(sys.executable).parent / "fmpy"
    subprocess.run(
        [str(fmpy_cli), "simulate", FMU, "--stop-time", "1.0", "--output-interval", str(1.0 / 240.0),
         "--input-file", str(csv_in), "--output-file", str(csv_out), "--output-variables", *outputs],
        capture_output=True, text=True, check=True,
    )
    table = np.genfromtxt(csv_out, delimiter=",", names=True, deletechars="")
    assert len(table) >= 240
    assert abs(table["time"][-1] - 1.0) < 1e-9
    tau = np.array([table[n] for n in outputs[:14]])
    assert np.all(np.isfinite(tau))
    assert np.max(np.abs(tau[:, -1])) > 1.0  # the arms are driven at the end


def _slave(name, messages):
    """An instantiated FMU2Slave whose logger appends (status, text) to `messages`."""
    from ctypes import byref

    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy

    md = read_model_description(FMU)
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, n, status, cat, msg: messages.append((status, msg.decode())))
    addLoggerProxy(byref(callbacks))
    unzipdir = extract(FMU)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate(callbacks=callbacks)
    fmu._keep = callbacks  # the logger must outlive the instance
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vr, unzipdir



@pytest.mark.parametrize(
    "case, needle",
    [
        ("step_before_initialization", "fmi2DoStep"),
        ("nan_input", "arm1.q[3]"),
        ("zero_step", "communicationStepSize"),
        ("negative_squeeze_mass", "squeeze_mass_kg"),
        ("mu_zero", "force_closure.mu"),
    ],
)
def test_each_bad_input_is_an_error_with_a_message_through_fmpy(case, needle):
    import shutil

    from fmpy.fmi1 import FMICallException

    messages = []
    fmu, vr, unzipdir = _slave(case, messages)
    h = 1.0 / 240.0
    try:
        with pytest.raises(FMICallException) as error:
            if case == "step_before_initialization":
                fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=h)
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            if case == "negative_squeeze_mass":
                fmu.setReal([vr["squeeze_mass_kg"]], [-1.0])
            if case == "mu_zero":
                fmu.setReal([vr["force_closure.mu"]], [0.0])
            fmu.exitInitializationMode()
            if case == "nan_input":
                fmu.setReal([vr["arm1.q[3]"]], [float("nan")])
            fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.0 if case == "zero_step" else h)
        assert error.value.status == 3  # fmi2Error
        assert any(status == 3 and needle in text for status, text in messages), messages
        fmu.freeInstance()
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
