"""The FMI 3.0 Co-Simulation FMU (target/fmu/parcel_lift_controller_fmi3.fmu, the same library
and port table as the FMI 2.0 one, vector ports as FMI 3.0 arrays) through fmpy: it validates,
simulates, and fed the plant inputs recorded by `parcel-lift run` (which steps the FMI 2.0 FMU)
it reproduces that run's every output bit for bit.

Run by `cargo xtask test`, which builds both FMUs and the release CLI first; their paths come
from PARCEL_LIFT_FMU3 and PARCEL_LIFT_BIN, else target/fmu/… and target/release/parcel-lift.
"""

import csv
import json
import math
import os
import re
import subprocess
import zipfile
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

ROOT = Path(__file__).resolve().parents[2]
FMU3 = os.environ.get("PARCEL_LIFT_FMU3", str(ROOT / "target/fmu/parcel_lift_controller_fmi3.fmu"))
BIN = os.environ.get("PARCEL_LIFT_BIN", str(ROOT / "target/release/parcel-lift"))


def test_the_fmi3_fmu_validates():
    assert Path(FMU3).is_file(), f"no {FMU3}: `cargo xtask fmu`"
    assert validate_fmu(FMU3) == []
    md = read_model_description(FMU3)
    assert md.fmiVersion == "3.0"
    # fmpy spells the FMI 3.0 attributes canGetAndSetFMUState, canSerializeFMUState as in 2.0.
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.instantiationToken.startswith("{")
    tau = next(v for v in md.modelVariables if v.name == "arm1.tau")
    assert tau.type == "Float64" and tau.shape == (7,)
    with zipfile.ZipFile(FMU3) as z:
        assert "binaries/x86_64-linux/parcel_lift_controller.so" in z.namelist()


def test_fmpy_simulates_the_fmi3_fmu():
    result = simulate_fmu(FMU3, stop_time=1.0, start_values={"trajectory.duration": 3.0}, output=["arm1.tau", "phase"])
    assert len(result) == 241, len(result)
    assert result["arm1.tau"].shape == (241, 7)
    # Gravity compensation holds the arms from the first step on.
    assert np.abs(result["arm1.tau"][-1]).max() > 1.0
    assert np.isfinite(result["arm1.tau"]).all()


def recorded_run(tmp_path):
    """The default episode's time series and the FMU parameters it ran with."""
    out, cosim = tmp_path / "run", tmp_path / "cosim.json"
    subprocess.run([BIN, "run", "--out", str(out)], check=True, capture_output=True)
    subprocess.run([BIN, "scene", "--out", str(tmp_path / "scene.xml"), "--cosim-json", str(cosim)], check=True, capture_output=True)
    with open(out / "timeseries.csv") as f:
        rows = list(csv.DictReader(f))
    return rows, json.loads(cosim.read_text())["parameters"]


def set_parameters(fmu, md, parameters):
    """FMI 2.0-style scalar parameters (`hybrid.kp[4]`) set as the FMI 3.0 arrays they belong to."""
    arrays = {}
    for name, value in parameters.items():
        port, k = element(name)
        arrays.setdefault(port, {})[k] = value
    for v in md.modelVariables:
        if v.causality != "parameter":
            continue
        values = arrays.pop(v.name)
        flat = [values[k] for k in sorted(values, key=lambda k: -1 if k is None else k)]
        setter = {"Float64": fmu.setFloat64, "Int32": fmu.setInt32, "Boolean": fmu.setBoolean}[v.type]
        setter([v.valueReference], [{"Float64": float, "Int32": int, "Boolean": bool}[v.type](x) for x in flat])
    assert not arrays, f"parameters the FMI 3.0 FMU does not have: {sorted(arrays)}"


def element(name):
    """`arm1.tau[3]` → ("arm1.tau", 2); `phase` → ("phase", None)."""
    m = re.fullmatch(r"(.*)\[(\d+)\]", name)
    return (m.group(1), int(m.group(2)) - 1) if m else (name, None)


def test_the_fmi3_time_series_equals_the_fmi2_one(tmp_path):
    assert Path(BIN).is_file(), f"no {BIN}: `cargo build --release` (cargo xtask test does)"
    rows, parameters = recorded_run(tmp_path)
    md = read_model_description(FMU3)
    by_name = {v.name: v for v in md.modelVariables}
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    size = lambda v: int(np.prod(v.shape)) if v.shape else 1  # noqa: E731
    columns = {}
    for name in rows[0]:
        port, k = element(name)
        if port in by_name and by_name[port].causality == "output":
            columns[name] = (port, k)
    assert len(columns) == sum(size(v) for v in outputs) == 89

    unzipped = extract(FMU3)
    fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    set_parameters(fmu, md, parameters)
    with open(tmp_path / "run" / "summary.json") as f:
        summary = json.load(f)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    h = parameters["control_step"]
    in_vrs = [v.valueReference for v in inputs]
    real_out = [v for v in outputs if v.type == "Float64"]
    int_out = [v for v in outputs if v.type == "Int32"]
    for k, row in enumerate(rows):
        t = float(row["time"])
        values = []
        for v in inputs:
            values += [float(row[f"{v.name}[{j + 1}]"]) for j in range(size(v))] if v.shape else [float(row[v.name])]
        fmu.setFloat64(in_vrs, values)
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        got = {}
        flat = fmu.getFloat64([v.valueReference for v in real_out], nValues=sum(size(v) for v in real_out))
        i = 0
        for v in real_out:
            for j in range(size(v)):
                got[(v.name, j if v.shape else None)] = flat[i]
                i += 1
        for v, x in zip(int_out, fmu.getInt32([v.valueReference for v in int_out])):
            got[(v.name, None)] = float(x)
        differ = [
            (name, got[key], float(row[name]))
            for name, key in columns.items()
            if not (got[key] == float(row[name]) or (math.isnan(got[key]) and math.isnan(float(row[name]))))
        ]
        assert not differ, f"step {k} (t = {t}): {len(differ)} outputs differ, e.g. {differ[:3]}"
    fmu.terminate()
    fmu.freeInstance()
    print(f"FMI 3.0 vs the FMI 2.0 run: {len(rows)} steps x {len(columns)} outputs, all identical")
    assert summary["success"]
