"""The closed loop's SSP (target/fmu/parcel_lift.ssp) in fmpy's SSP support (`fmpy.ssp`): its
SystemStructure.ssd validates against fmpy's copy of the SSP 1.0 schema, and `simulate_ssp`
runs it against `parcel-lift run` on the default episode: the same success, the final parcel
position within 2 mm (measured 1.22 mm in fmpy and 1.21 mm in libcosim since the carry starts with the
regrasp's probe, both placed 0.25 mm from the place against the run's 1.45 mm; within 1 mm
before it).

fmpy's SSP master is minimal: a Jacobi loop on a float clock, connectors that start at 0.0
(the controller's first step sees zero sensors, the plant's first step zero torques), and
parameter bindings read but not applied, so the test hands them over as `parameter_set`
(names prefixed with the component) with the values typed from the SSD, since `simulate_ssp`
would turn the Boolean "false" into True.

Run by `cargo xtask test`; paths from PARCEL_LIFT_SSP, PARCEL_LIFT_FMU and PARCEL_LIFT_BIN.
"""

import math

import pytest
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

from test_ssp_libcosim import POSITION, SSP, outcome, reference_episode


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return reference_episode(tmp_path_factory.mktemp("run"))


def typed(p):
    """A parameter's value as fmpy's setters need it."""
    return {"Real": float, "Integer": int, "Boolean": lambda v: v == "true"}[p.type](p.value)


def parameter_set(ssd):
    """The SSD's parameter bindings as one set, each name prefixed with its component's."""
    parameters = []
    for component in ssd.system.elements:
        for binding in component.parameterBindings:
            for values in binding.parameterValues:
                for p in values.parameters:
                    parameters.append(Parameter(name=f"{component.name}.{p.name}", type=p.type, value=typed(p)))
    return ParameterSet(name="default_episode", parameters=parameters)


def test_fmpy_reads_the_ssd_against_the_ssp_schema():
    ssd = read_ssd(SSP, validate=True)
    components = {c.name: c for c in ssd.system.elements}
    assert set(components) == {"controller", "plant"}
    assert len(ssd.system.connections) == 51
    params = parameter_set(ssd).parameters
    by_name = {p.name: p.value for p in params}
    assert by_name["plant.parcel_mass"] == 5.0 and by_name["controller.trajectory.duration"] == 2.0
    assert by_name["controller.estimator.adaptive"] is True
    assert len([p for p in params if p.name.startswith("plant.")]) == 34


def test_fmpy_simulates_the_ssp_and_reproduces_the_run(reference):
    summary, expected, cosim = reference
    steps, h = cosim["steps"], cosim["control_step"]
    ssd = read_ssd(SSP)
    # fmpy steps while time < stop_time on a float sum: half a step short ends after `steps`.
    result = simulate_ssp(SSP, stop_time=(steps - 0.5) * h, step_size=h, parameter_set=parameter_set(ssd))
    assert len(result) == steps
    final = [float(result[f"plant.{n}"][-1]) for n in POSITION]
    phase, failure = int(result["controller.phase"][-1]), int(result["controller.failure_code"][-1])
    success, error = outcome(final, phase, failure, cosim["parameters"])
    gap = math.dist(final, expected[-1])
    worst = max(math.dist([float(result[f"plant.{n}"][k]) for n in POSITION], expected[k + 1]) for k in range(steps))
    print(
        f"fmpy SSP: {steps} steps of {h} s, success {success} (run: {summary['success']}), final error {error * 1e3:.3f} mm, "
        f"final position {gap * 1e3:.3f} mm from the run's, largest gap along the path {worst * 1e3:.3f} mm"
    )
    assert summary["success"] and success == summary["success"]
    assert gap <= 2e-3
