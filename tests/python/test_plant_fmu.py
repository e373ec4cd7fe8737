"""The MuJoCo plant FMU (`cargo xtask fmu` writes target/fmu/parcel_lift_plant.fmu) in fmpy:
`fmpy validate` is clean, its outputs are the controller FMU's inputs by name, it runs from a
copy on a process that has no MuJoCo on its library path (the bundled libmujoco.so.3.17.0 is
found through the library's `$ORIGIN` RUNPATH), and a NaN torque or a missing resource is an
error with a message through the FMI logger, not a crash.

Run by `cargo xtask test`; the FMUs' paths come from PARCEL_LIFT_PLANT_FMU and PARCEL_LIFT_FMU,
else target/fmu/….
"""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

ROOT = Path(__file__).resolve().parents[2]
PLANT = os.environ.get("PARCEL_LIFT_PLANT_FMU", str(ROOT / "target/fmu/parcel_lift_plant.fmu"))
CONTROLLER = os.environ.get("PARCEL_LIFT_FMU", str(ROOT / "target/fmu/parcel_lift_controller.fmu"))
TAU = [f"arm{a}.tau[{j}]" for a in (1, 2) for j in range(1, 8)]


@pytest.fixture(scope="module")
def plant():
    assert Path(PLANT).is_file(), f"no {PLANT}: `cargo xtask fmu`"
    return PLANT


def test_fmpy_validate_is_clean(plant):
    assert validate_fmu(plant) == []


def test_the_outputs_are_the_controllers_inputs_and_the_inputs_its_torques(plant):
    p = read_model_description(plant)
    c = read_model_description(CONTROLLER)
    by_causality = lambda md, causality: sorted(v.name for v in md.modelVariables if v.causality == causality)
    assert by_causality(p, "output") == by_causality(c, "input")
    assert by_causality(p, "input") == sorted(TAU)
    assert len(by_causality(p, "output")) == 37
    params = set(by_causality(p, "parameter"))
    assert {"parcel_mass", "parcel_size[1]", "parcel_com_offset[3]", "parcel_yaw", "mu", "torsional_friction", "timestep"} <= params
    assert len(params) == 34


def test_the_fmu_bundles_mujoco_and_finds_it_through_origin(plant):
    with zipfile.ZipFile(plant) as z:
        names = set(z.namelist())
    assert {"binaries/linux64/parcel_lift_plant.so", "binaries/linux64/libmujoco.so.3.17.0", "resources/parcel_lift_scene.xml"} <= names
    d = extract(plant)
    try:
        dynamic = subprocess.run(["readelf", "-d", os.path.join(d, "binaries/linux64/parcel_lift_plant.so")], check=True, capture_output=True, text=True).stdout
    finally:
        shutil.rmtree(d, ignore_errors=True)
    runpath = [line for line in dynamic.splitlines() if "RUNPATH" in line or "RPATH" in line]
    assert len(runpath) == 1 and "[$ORIGIN]" in runpath[0], runpath
    assert "libmujoco.so.3.17.0" in dynamic


RUN_FROM_COPY = r"""
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
vr = {v.name: v.valueReference for v in md.modelVariables}
fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]), modelIdentifier="parcel_lift_plant", instanceName="plant")
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.exitInitializationMode()
for k in range(120):
    fmu.doStep(currentCommunicationPoint=k / 240, communicationStepSize=1 / 240)
z, q2 = fmu.getReal([vr["parcel.position[3]"], vr["arm1.q[2]"]])
maps = open("/proc/self/maps").read()
print("loaded", *sorted({line.split()[-1] for line in maps.splitlines() if "libmujoco" in line}))
print("z", z, "q2", q2)
fmu.terminate()
fmu.freeInstance()
"""


def test_a_copy_runs_where_no_mujoco_is_on_the_library_path(plant, tmp_path):
    copy = tmp_path / "elsewhere" / "plant.fmu"
    copy.parent.mkdir()
    shutil.copy(plant, copy)
    env = {k: v for k, v in os.environ.items() if k not in ("LD_LIBRARY_PATH", "MUJOCO_DYNAMIC_LINK_DIR")}
    out = subprocess.run([sys.executable, "-c", RUN_FROM_COPY, str(copy)], env=env, capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    loaded = next(line for line in out.stdout.splitlines() if line.startswith("loaded")).split()[1:]
    # The one libmujoco in the process is the FMU's own copy (fmpy extracts it to a temp dir).
    assert len(loaded) == 1 and loaded[0].endswith("binaries/linux64/libmujoco.so.3.17.0") and ".deps" not in loaded[0], loaded
    values = dict(zip(*[iter(next(line for line in out.stdout.splitlines() if line.startswith("z")).split())] * 2))
    # Zero torques for 0.5 s: the parcel rests on the floor, the arms sag under gravity.
    assert abs(float(values["z"]) - 0.1) < 1e-3
    assert abs(float(values["q2"])) > 1e-3


def slave(unzipdir, messages):
    """An FMU2Slave of the plant unzipped at `unzipdir`, instantiated with a logger that appends
    each message to `messages` (raises if fmi2Instantiate returns NULL)."""
    from ctypes import byref

    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy

    md = read_model_description(PLANT)
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, n, status, cat, msg: messages.append(msg.decode()))
    # fmpy's C proxy formats the variadic message ("%s" and the text) before the callback.
    addLoggerProxy(byref(callbacks))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="plant")
    fmu._keep = callbacks  # the logger must outlive the instance
    fmu.instantiate(callbacks=callbacks)
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def test_a_nan_torque_is_an_fmi2error_with_the_message(plant, tmp_path):
    messages = []
    fmu, vr = slave(extract(plant, unzipdir=str(tmp_path / "fmu")), messages)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    h = 1 / 240
    fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=h)
    fmu.setReal([vr["arm1.tau[4]"]], [float("nan")])
    with pytest.raises(FMICallException):
        fmu.doStep(currentCommunicationPoint=h, communicationStepSize=h)
    assert any("fmi2DoStep: input arm1.tau[4] = NaN is not finite" in m for m in messages), messages
    fmu.freeInstance()


def test_a_missing_scene_resource_is_a_clear_instantiation_error(plant, tmp_path):
    d = extract(plant, unzipdir=str(tmp_path / "fmu"))
    os.remove(os.path.join(d, "resources", "parcel_lift_scene.xml"))
    messages = []
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave(d, messages)
    assert any("fmi2Instantiate: cannot read" in m and "parcel_lift_scene.xml" in m for m in messages), messages
