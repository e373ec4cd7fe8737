"""The closed loop as an SSP (`cargo xtask ssp` writes target/fmu/parcel_lift.ssp: the controller
and the plant FMU, their connections, the default episode's parameters and the 1/240 s
communication step) in the Open Simulation Platform's libcosim (`CosimExecution.from_ssp_file`),
against `parcel-lift run` on the default episode: the same success, the final parcel position
within 2 mm (measured 1.22 mm in fmpy and 1.21 mm in libcosim since the carry starts with the
regrasp's probe, both placed 0.25 mm from the place against the run's 1.45 mm; within 1 mm
before it).

libcosim's master is a fixed-step Jacobi scheme on an integer-nanosecond clock: both FMUs step
over [t, t + h] on the values exchanged at t, so the plant holds over each step the torques the
controller computed one step earlier (`parcel-lift run` applies them at once), and h = 1/240 s
arrives as a whole number of nanoseconds (4 166 666 ns: libcosim truncates the SSD's
baseStepSize; the plant still takes 4 physics steps of 1/960 s; the controller's clock
gains 8e-8 s per second). Both are measured here, not tuned away.

Run by `cargo xtask test`; paths from PARCEL_LIFT_SSP, PARCEL_LIFT_FMU and PARCEL_LIFT_BIN, else
target/….
"""

import csv
import json
import math
import os
import re
import subprocess
import zipfile
from pathlib import Path

import pytest
from libcosimpy.CosimEnums import CosimExecutionState
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver

ROOT = Path(__file__).resolve().parents[2]
SSP = os.environ.get("PARCEL_LIFT_SSP", str(ROOT / "target/fmu/parcel_lift.ssp"))
FMU = os.environ.get("PARCEL_LIFT_FMU", str(ROOT / "target/fmu/parcel_lift_controller.fmu"))
BIN = os.environ.get("PARCEL_LIFT_BIN", str(ROOT / "target/release/parcel-lift"))
PHASE_DONE = 6
POSITION = [f"parcel.position[{k}]" for k in (1, 2, 3)]


def reference_episode(tmp_path):
    """`parcel-lift run` on the default episode (through the controller FMU): its summary, the
    parcel position at every sample, and the scenario's co-simulation parameters."""
    assert Path(BIN).is_file(), f"no {BIN}: `cargo build --release` (cargo xtask test does)"
    assert Path(SSP).is_file(), f"no {SSP}: `cargo xtask ssp`"
    out = tmp_path / "run"
    run = subprocess.run([BIN, "run", "--controller", "fmu", "--fmu", FMU, "--json", "--out", str(out)], check=True, capture_output=True, text=True)
    with open(out / "timeseries.csv") as f:
        positions = [[float(r[n]) for n in POSITION] for r in csv.DictReader(f)]
    cosim = tmp_path / "cosim.json"
    subprocess.run([BIN, "scene", "--out", str(tmp_path / "scene.xml"), "--cosim-json", str(cosim)], check=True, capture_output=True)
    return json.loads(run.stdout), positions, json.loads(cosim.read_text())


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return reference_episode(tmp_path_factory.mktemp("run"))


def ssd_text(ssp=SSP):
    with zipfile.ZipFile(ssp) as z:
        return z.read("SystemStructure.ssd").decode()


def outcome(final, phase, failure, parameters):
    """Success as `parcel-lift run` judges it: no failure, the last phase reached, the parcel within
    the place tolerance."""
    place = [parameters[f"trajectory.place[{k}]"] for k in (1, 2, 3)]
    error = math.dist(final, place)
    return failure == 0 and phase == PHASE_DONE and error <= parameters["failure.place_tolerance"], error


def run_in_libcosim(steps):
    """The SSP in libcosim, `steps` communication steps: the plant's parcel position after each,
    and the controller's phase and failure code at the end."""
    execution = CosimExecution.from_ssp_file(SSP)
    observer = CosimObserver.create_last_value()
    assert execution.add_observer(observer=observer)
    plant, controller = (execution.slave_index_from_instance_name(n) for n in ("plant", "controller"))
    ref = lambda slave, name: next(v.reference for v in execution.slave_variables(slave) if v.name.decode() == name)
    position = [ref(plant, n) for n in POSITION]
    codes = [ref(controller, "phase"), ref(controller, "failure_code")]
    positions = []
    for k in range(steps):
        assert execution.step(), f"libcosim step {k} failed: {execution.status()}"
        positions.append(observer.last_real_values(plant, position))
    status = execution.status()
    phase, failure = observer.last_integer_values(controller, codes)
    return positions, phase, failure, status


def test_the_ssd_holds_the_default_episodes_step_and_stop_time(reference):
    _, _, cosim = reference
    text = ssd_text()
    step = float(re.search(r'baseStepSize="([^"]+)"', text).group(1))
    stop = float(re.search(r'stopTime="([^"]+)"', text).group(1))
    assert step == cosim["control_step"] == 1 / 240
    assert stop == cosim["steps"] * cosim["control_step"]
    # Every input is connected: 37 sensors into the controller, 14 torques into the plant.
    assert text.count("<ssd:Connection ") == 51
    assert 'startElement="controller" startConnector="arm2.tau[7]" endElement="plant" endConnector="arm2.tau[7]"' in text
    assert 'startElement="plant" startConnector="parcel.quat[4]" endElement="controller" endConnector="parcel.quat[4]"' in text


def test_libcosim_runs_the_ssp_and_reproduces_the_run(reference):
    summary, expected, cosim = reference
    steps = cosim["steps"]
    assert len(expected) == steps + 1, "the reference episode ran to the end"
    positions, phase, failure, status = run_in_libcosim(steps)
    assert CosimExecutionState(status.state) != CosimExecutionState.ERROR
    # libcosim's clock: a whole number of nanoseconds per step, 1/240 s truncated (from_ssp_file
    # reads baseStepSize as a double and casts it down: 4 166 666 ns).
    step_ns, rest = divmod(status.current_time, steps)
    assert rest == 0 and abs(step_ns - 1e9 / 240) < 1, status.current_time
    success, error = outcome(positions[-1], phase, failure, cosim["parameters"])
    final_gap = math.dist(positions[-1], expected[-1])
    worst = max(math.dist(p, e) for p, e in zip(positions, expected[1:]))
    print(
        f"libcosim SSP: {steps} steps of {step_ns} ns, success {success} (run: {summary['success']}), final error {error * 1e3:.3f} mm "
        f"(run: {summary['final_position_error_m'] * 1e3:.3f} mm), final position {final_gap * 1e3:.3f} mm from the run's, "
        f"largest gap along the path {worst * 1e3:.3f} mm"
    )
    assert summary["success"] and success == summary["success"]
    assert final_gap <= 2e-3


def test_a_bad_ssp_path_is_a_clear_error(tmp_path):
    from libcosimpy._internal import get_last_error_message

    missing = tmp_path / "no_such_system.ssp"
    with pytest.raises(AssertionError, match="Unable to create execution"):
        CosimExecution.from_ssp_file(str(missing))
    message = get_last_error_message()
    print("libcosim:", message)
    assert "no_such_system.ssp" in message
