"""The FMI cross-check files that `cargo xtask cross-check` writes for both FMUs
(target/fmu/cross-check/fmus/{2.0,3.0}/cs/…/parcel_lift_controller/): the layout and the CSV
rules of the cross-check, and fmpy, given only the FMU, `_in.csv` and `_ref.opt`, reproduces
`_ref.csv`.

Run by `cargo xtask test`, which regenerates the files first; their root comes from
PARCEL_LIFT_CROSS_CHECK, else target/fmu/cross-check.
"""

import os
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi3 import FMU3Slave
from fmpy.util import read_csv
from fmpy.validation import validate_fmu

ROOT = Path(__file__).resolve().parents[2]
CROSS_CHECK = Path(os.environ.get("PARCEL_LIFT_CROSS_CHECK", str(ROOT / "target/fmu/cross-check")))
MODEL = "parcel_lift_controller"
PLATFORMS = {"2.0": "linux64", "3.0": "x86_64-linux"}


def model_dir(version):
    dirs = list((CROSS_CHECK / "fmus" / version / "cs" / PLATFORMS[version] / "parcel-lift").glob(f"*/{MODEL}"))
    assert len(dirs) == 1, f"no cross-check files for FMI {version} under {CROSS_CHECK}: `cargo xtask cross-check`"
    return dirs[0]


def options(path):
    opts = {}
    for line in path.read_text().splitlines():
        key, value = (s.strip() for s in line.split(","))
        opts[key] = float(value)
    return opts


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_the_files_follow_the_cross_check_rules(version):
    d = model_dir(version)
    names = sorted(p.name for p in d.iterdir())
    assert names == sorted(["ReadMe.md", f"{MODEL}.fmu", f"{MODEL}_in.csv", f"{MODEL}_ref.csv", f"{MODEL}_ref.opt"]), names
    fmu = d / f"{MODEL}.fmu"
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.fmiVersion == version
    opts = options(d / f"{MODEL}_ref.opt")
    assert set(opts) == {"StartTime", "StopTime", "StepSize", "RelTol"}
    assert opts["StartTime"] == 0.0 and opts["StopTime"] > 4.0
    for kind in ("in", "ref"):
        path = d / f"{MODEL}_{kind}.csv"
        assert path.stat().st_size <= 1 << 20, f"{path.name} is over 1 MB"
        header = path.read_text().splitlines()[0].split(",")
        assert all(h.startswith('"') and h.endswith('"') for h in header), header
        names = [h.strip('"') for h in header]
        assert names[0] == "time"
        declared = {v.name: v for v in md.modelVariables}
        base = [n.split("[")[0] if version == "2.0" else n for n in names[1:]]
        assert all(b in declared or n in declared for b, n in zip(base, names[1:])), names
        data = read_csv(path)
        assert data["time"][0] == opts["StartTime"] and np.isclose(data["time"][-1], opts["StopTime"])
        assert np.all(np.diff(data["time"]) > 0)
        if kind == "in":
            inputs = [v.name for v in md.modelVariables if v.causality == "input"]
            assert names[1:] == inputs
        else:
            scalars = len(names) - 1 if version == "2.0" else len(names) - 1
            assert scalars <= 10, names
    assert "cargo xtask cross-check" in (d / "ReadMe.md").read_text()


def simulate_fmi3(fmu, md, signals, opts, outputs):
    """fmpy's FMU3Slave stepped at StepSize with the array inputs of `signals` (fmpy's
    simulate_fmu stacks all Float64 inputs into one table, which arrays of different sizes
    cannot be), recording after initialization and after each step, as simulate_fmu does."""
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    by_name = {v.name: v for v in md.modelVariables}
    slave = FMU3Slave(guid=md.instantiationToken, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier)
    slave.instantiate()
    slave.enterInitializationMode(startTime=opts["StartTime"])
    slave.exitInitializationMode()

    def sample():
        row = {}
        for name in outputs:
            v = by_name[name]
            n = int(np.prod(v.shape)) if v.shape else 1
            get = slave.getInt32 if v.type == "Int32" else slave.getFloat64
            values = get([v.valueReference], nValues=n)
            row[name] = np.array(values, dtype=float) if v.shape else float(values[0])
        return row

    rows = [sample()]
    h = opts["StepSize"]
    for k in range(len(signals) - 1):
        t = opts["StartTime"] + k * h
        values = []
        for v in inputs:
            x = signals[v.name][k]
            values += list(np.atleast_1d(x))
        slave.setFloat64([v.valueReference for v in inputs], [float(x) for x in values])
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        rows.append(sample())
    slave.terminate()
    slave.freeInstance()
    return rows


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmpy_reproduces_the_reference_from_the_inputs(version):
    d = model_dir(version)
    fmu = str(d / f"{MODEL}.fmu")
    opts = options(d / f"{MODEL}_ref.opt")
    signals = read_csv(d / f"{MODEL}_in.csv")
    ref = read_csv(d / f"{MODEL}_ref.csv")
    names = list(ref.dtype.names[1:])
    if version == "2.0":
        result = simulate_fmu(
            fmu,
            start_time=opts["StartTime"],
            stop_time=opts["StopTime"],
            output_interval=opts["StepSize"],
            input=signals,
            output=names,
        )
        assert len(result) == len(ref)
        got = {n: result[n] for n in names}
    else:
        rows = simulate_fmi3(fmu, read_model_description(fmu), signals, opts, names)
        assert len(rows) == len(ref)
        got = {n: np.array([r[n] for r in rows]) for n in names}
    worst = 0.0
    for n in names:
        want = ref[n]
        scale = np.maximum(np.abs(want), 1.0)
        worst = max(worst, float(np.max(np.abs(got[n] - want) / scale)))
    print(f"FMI {version}: {len(ref)} samples of {len(names)} variables, largest relative difference {worst:.3e}")
    assert worst <= opts["RelTol"]
    if version == "3.0":
        # Same code, the same inputs set at the same communication points: exact. (fmpy's
        # simulate_fmu, for 2.0, interpolates the inputs, which at a sample can differ in the last bit.)
        assert worst == 0.0
