"""The controller FMU alone in the Open Simulation Platform's libcosim (libcosimpy): the plant
inputs recorded by `parcel-lift run` are fed to it through libcosim's override manipulator, one
communication step at a time, and its torques must equal the recorded ones (1e-9 relative)
through the squeeze and the carry.

libcosim counts time in integer nanoseconds, so a 1/240 s step reaches the FMU as 4 166 667 ns
and its clock runs 8e-8 s/s ahead of the recorded episode's. The controller's clock is the
communication point, so the recorded episode here runs on that same clock: a scenario with
`control_step = 4.166667e-3` s and a physics timestep of a quarter of it (the default 240 Hz
episode, as libcosim can represent it). `test_the_1_240_s_episode_in_libcosim_runs_ahead_by_its_clock`
measures what the 1/240 s episode becomes on libcosim's clock.

Run by `cargo xtask test`, which builds the FMU and the release CLI first; their paths come
from PARCEL_LIFT_FMU and PARCEL_LIFT_BIN, else target/fmu/… and target/release/parcel-lift.
"""

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from libcosimpy.CosimEnums import CosimExecutionState, CosimVariableCausality, CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimManipulator import CosimManipulator
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

ROOT = Path(__file__).resolve().parents[2]
FMU = os.environ.get("PARCEL_LIFT_FMU", str(ROOT / "target/fmu/parcel_lift_controller.fmu"))
BIN = os.environ.get("PARCEL_LIFT_BIN", str(ROOT / "target/release/parcel-lift"))

# libcosim's 1/240 s: a whole number of nanoseconds.
STEP_NS = 4_166_667
FIVE_KG = """\
[scene]
parcel_mass = 5.0
parcel_size = [0.2, 0.2, 0.2]
{timestep}

[controller]
{control_step}

[controller.trajectory]
duration = 2.0

[controller.estimator]
adaptive = true
"""
NS_CLOCK = FIVE_KG.format(timestep=f"timestep = {STEP_NS / 4 * 1e-9!r}", control_step=f"control_step = {STEP_NS * 1e-9!r}")
DEFAULT_CLOCK = FIVE_KG.format(timestep="", control_step="")
TAU = [f"arm{a}.tau[{j}]" for a in (1, 2) for j in range(1, 8)]
PHASE_SQUEEZE, PHASE_CARRY, PHASE_DONE = 2, 3, 6


def recorded_episode(tmp_path, scenario_text):
    """`parcel-lift run` on the scenario: its summary, time series rows and FMU parameters."""
    assert Path(BIN).is_file(), f"no {BIN}: `cargo build --release` (cargo xtask test does)"
    assert Path(FMU).is_file(), f"no {FMU}: `cargo xtask fmu`"
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(scenario_text)
    cosim = tmp_path / "cosim.json"
    subprocess.run(
        [BIN, "scene", "--scenario", str(scenario), "--out", str(tmp_path / "scene.xml"), "--cosim-json", str(cosim)],
        check=True,
        capture_output=True,
    )
    out = tmp_path / "run"
    run = subprocess.run(
        [BIN, "run", "--controller", "fmu", "--fmu", FMU, "--scenario", str(scenario), "--json", "--out", str(out)],
        check=True,
        capture_output=True,
        text=True,
    )
    with open(out / "timeseries.csv") as f:
        rows = list(csv.DictReader(f))
    return json.loads(run.stdout), rows, json.loads(cosim.read_text())


class LibcosimController:
    """The controller FMU as the one slave of a fixed-step libcosim execution."""

    def __init__(self, fmu, parameters, step_ns):
        self.execution = CosimExecution.from_step_size(step_size=step_ns)
        self.slave = CosimLocalSlave(fmu_path=fmu, instance_name="controller")
        self.index = self.execution.add_local_slave(local_slave=self.slave)
        assert self.index >= 0, "libcosim refused the FMU"
        self.variables = {v.name.decode(): v for v in self.execution.slave_variables(self.index)}
        setters = {
            CosimVariableType.REAL.value: (self.execution.real_initial_value, float),
            CosimVariableType.INTEGER.value: (self.execution.integer_initial_value, int),
            CosimVariableType.BOOLEAN.value: (self.execution.boolean_initial_value, bool),
        }
        for name, value in parameters.items():
            v = self.variables[name]
            assert v.causality == CosimVariableCausality.PARAMETER.value, name
            set_initial, convert = setters[v.type]
            assert set_initial(slave_index=self.index, variable_reference=v.reference, value=convert(value)), name
        self.inputs = [n for n, v in self.variables.items() if v.causality == CosimVariableCausality.INPUT.value]
        assert len(self.inputs) == 37 and all(self.variables[n].type == CosimVariableType.REAL.value for n in self.inputs)
        self.input_refs = [self.variables[n].reference for n in self.inputs]
        self.tau_refs = [self.variables[n].reference for n in TAU]
        self.phase_ref = self.variables["phase"].reference
        self.manipulator = CosimManipulator.create_override()
        assert self.execution.add_manipulator(manipulator=self.manipulator)
        self.observer = CosimObserver.create_last_value()
        assert self.execution.add_observer(observer=self.observer)

    def step(self, inputs):
        """One communication step on `inputs` (by variable name); False if libcosim's step failed."""
        values = [float(inputs[n]) for n in self.inputs]
        assert self.manipulator.slave_real_values(self.index, self.input_refs, values)
        return self.execution.step()

    def torques(self):
        return self.observer.last_real_values(self.index, self.tau_refs)

    def phase(self):
        return self.observer.last_integer_values(self.index, [self.phase_ref])[0]


@pytest.fixture(scope="module")
def ns_episode(tmp_path_factory):
    return recorded_episode(tmp_path_factory.mktemp("ns"), NS_CLOCK)


@pytest.fixture(scope="module")
def default_episode(tmp_path_factory):
    return recorded_episode(tmp_path_factory.mktemp("default"), DEFAULT_CLOCK)


def replay(episode, step_ns):
    """Replays a recorded episode's inputs through libcosim: per step, libcosim's phase, the
    recorded phase and the largest relative torque difference (each torque against the largest
    magnitude of its joint's recorded torque, the strictest scale)."""
    summary, rows, cosim = episode
    controller = LibcosimController(FMU, cosim["parameters"], step_ns)
    scale = [max(abs(float(r[n])) for r in rows) for n in TAU]
    steps = []
    for k, row in enumerate(rows):
        assert controller.step(row), f"libcosim step {k} (t = {k * step_ns} ns) failed: {controller.execution.status()}"
        diff = max(abs(got - float(row[n])) / s for got, n, s in zip(controller.torques(), TAU, scale))
        steps.append((controller.phase(), int(float(row["phase"])), diff))
    return steps, summary


def test_libcosim_reproduces_the_recorded_torques(ns_episode):
    steps, summary = replay(ns_episode, STEP_NS)
    worst = max(d for _, _, d in steps)
    print(f"libcosim, {STEP_NS} ns steps: {len(steps)} steps, largest relative torque difference {worst:.3e}")
    assert summary["success"], summary
    assert all(mine == recorded for mine, recorded, _ in steps)
    assert {PHASE_SQUEEZE, PHASE_CARRY, PHASE_DONE} <= {p for p, _, _ in steps}
    # Not 0: the recorded run's clock is MuJoCo's sum of physics steps, up to 3e-13 s off
    # k * 4 166 667 ns, and libcosim's step sizes are differences of rounded times; the
    # controller's integrators carry those ulps.
    assert worst <= 1e-9


def test_the_1_240_s_episode_in_libcosim_runs_ahead_by_its_clock(default_episode):
    # The FMU accepts libcosim's rounded communication points (each step starts where the last
    # ended), but libcosim's clock gains 240 * 4 166 667 ns - 1 s = 8e-8 s per second on the
    # recorded one: the trajectory sees that shift, and a phase that starts on a step of the
    # recorded run starts one step earlier.
    steps, summary = replay(default_episode, STEP_NS)
    assert summary["success"], summary
    first = next(k for k, (mine, recorded, _) in enumerate(steps) if mine != recorded)
    before = max(d for _, _, d in steps[:first])
    print(f"libcosim, 1/240 s episode at {STEP_NS} ns steps: phase {steps[first][0]} starts at step {first} "
          f"instead of {first + 1}; before it the torques differ by {before:.3e} (relative)")
    assert steps[first][0] == steps[first + 1][1] == steps[first][1] + 1
    assert 1e-9 < before <= 1e-4


def test_a_nan_input_fails_the_libcosim_step_without_a_crash(default_episode):
    _, rows, cosim = default_episode
    controller = LibcosimController(FMU, cosim["parameters"], STEP_NS)
    assert controller.step(rows[0])
    bad = dict(rows[1], **{"arm1.q[3]": math.nan})
    assert not controller.step(bad)
    status = controller.execution.status()
    assert CosimExecutionState(status.state) == CosimExecutionState.ERROR, status


REFUSED_PARAMETER = """
import sys
sys.path.insert(0, sys.argv[1])
import test_libcosim as t
controller = t.LibcosimController(t.FMU, {"trajectory.duration": -1.0}, t.STEP_NS)
print("step:", controller.step({n: 0.0 for n in controller.inputs}), flush=True)
"""


def test_a_refused_parameter_is_named_in_libcosims_log():
    # The FMU refuses the parameter at fmi2ExitInitializationMode with fmi2Error and a log line;
    # libcosim (libcosimpy 0.0.6) lets the resulting cosim::error escape its worker thread and
    # aborts the process, so this runs in a subprocess.
    run = subprocess.run([sys.executable, "-c", REFUSED_PARAMETER, str(Path(__file__).parent)], capture_output=True, text=True, timeout=120)
    log = run.stdout + run.stderr
    assert "fmi2ExitInitializationMode: parameter trajectory.duration = -1 must be finite and > 0" in log, log[-2000:]
    assert "step: True" not in log
