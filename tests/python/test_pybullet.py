"""examples/python/cosim_pybullet.py: the controller FMU against PyBullet at 240 Hz (the
thesis's simulator), built from models/iiwa14.urdf and the scene `parcel-lift scene` writes.

* the arm PyBullet imports has MuJoCo's dynamics (gravity torques, mass matrix) at random
  configurations: the URDF, its inertials and the massless flange arrive intact;
* the parcel's pose is reported at the box centre whatever its CoM offset (PyBullet's base
  frame is the inertial frame);
* the default episode succeeds on PyBullet, ends within the measured distance of the place,
  and its parcel trajectory stays within a measured bound of MuJoCo's (cosim_mujoco.py, the
  same FMU and the same loop);
* the thesis's failed table 4.3 cell (8 kg, 0.2 m) succeeds on PyBullet with MuJoCo's carry
  squeeze, and Bullet's spinning friction is what holds the parcel upright.

Run by `cargo xtask test`, which builds the FMU and the release CLI first; their paths come
from PARCEL_LIFT_FMU and PARCEL_LIFT_BIN, else target/fmu/… and target/release/parcel-lift.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pybullet as pb
import pytest

ROOT = Path(__file__).resolve().parents[2]
FMU = os.environ.get("PARCEL_LIFT_FMU", str(ROOT / "target/fmu/parcel_lift_controller.fmu"))
BIN = os.environ.get("PARCEL_LIFT_BIN", str(ROOT / "target/release/parcel-lift"))

sys.path.insert(0, str(ROOT / "examples/python"))
import cosim_mujoco  # noqa: E402
import cosim_pybullet  # noqa: E402

# Measured on the default episode (5 kg, 0.2 m, 2 s, adaptive; pybullet 3.2.7): final error
# 0.54 mm; the parcel trajectory within 5.66 mm of MuJoCo's at every sample since the carry starts
# with the regrasp's probe lift (0.31 mm and 1.52 mm before it). The bounds leave room for
# PyBullet builds, not for a different outcome.
FINAL_ERROR_BOUND_M = 0.002
TRAJECTORY_BOUND_M = 0.008


def scene(tmp_path, toml=""):
    assert Path(BIN).is_file(), f"no {BIN}: `cargo build --release` (cargo xtask test does)"
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(toml)
    xml, cosim = tmp_path / "scene.xml", tmp_path / "cosim.json"
    subprocess.run([BIN, "scene", "--scenario", str(scenario), "--out", str(xml), "--cosim-json", str(cosim)], check=True, capture_output=True)
    return xml.read_text(), json.loads(cosim.read_text())


def test_pybullet_arm_has_mujocos_dynamics(tmp_path):
    xml, _ = scene(tmp_path)
    plant = cosim_pybullet.Plant(cosim_pybullet.scene_from_mjcf(xml))
    try:
        plant.reset()
        m = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(m)
        rng = np.random.default_rng(7)
        worst_g = worst_m = 0.0
        for arm in (0, 1):
            body = plant.arms[arm]["body"]
            for _ in range(10):
                q = rng.uniform(-1.5, 1.5, 7)
                g = np.array(pb.calculateInverseDynamics(body, list(q), [0.0] * 7, [0.0] * 7, physicsClientId=plant.cid))
                mass = np.array(pb.calculateMassMatrix(body, list(q), physicsClientId=plant.cid))
                mujoco.mj_resetDataKeyframe(m, d, 0)
                d.qpos[7 * arm : 7 * arm + 7] = q
                mujoco.mj_forward(m, d)
                full = np.zeros((m.nv, m.nv))
                mujoco.mj_fullM(m, d, full)
                rows = slice(7 * arm, 7 * arm + 7)
                worst_g = max(worst_g, np.abs(g - d.qfrc_bias[rows]).max())
                worst_m = max(worst_m, np.abs(mass - full[rows, rows]).max())
        # Measured 5.7e-14 N·m and 7.1e-15 kg·m². The unedited URDF (PyBullet gives the flange,
        # which has no <inertial>, 1 kg and inertia 1) is off by 73.8 N·m and 1.86 kg·m².
        assert worst_g < 1e-10, worst_g
        assert worst_m < 1e-10, worst_m
    finally:
        plant.close()


def test_parcel_pose_is_the_box_centre(tmp_path):
    com = [0.075, -0.05, 0.04]
    xml, _ = scene(tmp_path, f"[scene]\nparcel_mass = 5.0\nparcel_size = [0.3, 0.3, 0.3]\nparcel_com_offset = {com}\n")
    truth = cosim_pybullet.scene_from_mjcf(xml)
    assert truth["parcel_com_offset"] == com
    plant = cosim_pybullet.Plant(truth)
    try:
        plant.reset()
        s = plant.sense()
        assert np.allclose(s["parcel_position"], truth["parcel_start"], atol=1e-12), s["parcel_position"]
        assert s["parcel_quat"] == [1.0, 0.0, 0.0, 0.0]
        com_world, _ = pb.getBasePositionAndOrientation(plant.parcel, physicsClientId=plant.cid)
        assert np.allclose(np.array(com_world) - truth["parcel_start"], com, atol=1e-12)
        assert s["normal_force"] == [-0.0, -0.0]
    finally:
        plant.close()


def test_default_episode_on_pybullet(tmp_path):
    assert Path(FMU).is_file(), f"no {FMU}: `cargo xtask fmu`"
    xml, cosim = scene(tmp_path)
    rows, summary = cosim_pybullet.run(xml, cosim, FMU)
    print(json.dumps(summary))
    assert summary["pybullet"]["substeps_per_control_step"] == 1
    assert summary["success"], summary
    assert summary["phase"] == cosim_mujoco.PHASE_DONE and summary["failure_code"] == 0
    assert summary["final_position_error_m"] <= FINAL_ERROR_BOUND_M, summary
    # The fingertips squeezed: the controller's commanded internal force is far above the
    # parcel's weight share, and PyBullet reports it through getContactPoints.
    assert 50.0 < summary["peak_normal_force_n"] < 600.0, summary

    mj_rows, mj_summary = cosim_mujoco.run(xml, cosim, FMU)
    assert len(rows) == len(mj_rows) == cosim["steps"] + 1
    a, b = np.array(rows), np.array(mj_rows)
    assert np.abs(a[:, 0] - b[:, 0]).max() < 1e-9
    deviation = np.abs(a[:, 1:4] - b[:, 1:4]).max()
    print(f"pybullet vs mujoco: parcel trajectory max {deviation:.3e} m")
    assert deviation <= TRAJECTORY_BOUND_M, deviation
    assert mj_summary["success"]


def test_a_bad_step_is_refused(tmp_path):
    xml, _ = scene(tmp_path)
    plant = cosim_pybullet.Plant(cosim_pybullet.scene_from_mjcf(xml))
    try:
        plant.reset()
        with pytest.raises(ValueError, match="whole number"):
            plant.step(0.001)
    finally:
        plant.close()


def test_the_thesis_failed_cell_succeeds_on_pybullet(tmp_path):
    """Table 4.3's 8 kg, 0.2 m cell, which failed in the thesis's PyBullet runs: with this
    controller it succeeds on PyBullet (measured 0.4 mm), and PyBullet's carry squeeze matches
    MuJoCo's (measured 309 N against 314 N)."""
    xml, cosim = scene(tmp_path, "[scene]\nparcel_mass = 8.0\nparcel_size = [0.2, 0.2, 0.2]\n\n[controller.trajectory]\nduration = 2.0\n")
    rows, summary = cosim_pybullet.run(xml, cosim, FMU)
    assert summary["success"], summary
    assert summary["final_position_error_m"] <= FINAL_ERROR_BOUND_M, summary
    mj_rows, forces = cosim_pybullet.mujoco_forces(xml, cosim, FMU)
    carry = max(f for f, r in zip(forces, mj_rows) if r[4] == cosim_pybullet.PHASE_CARRY)
    print(f"carry peak: pybullet {summary['carry_peak_normal_force_n']:.1f} N, mujoco {carry:.1f} N")
    assert abs(summary["carry_peak_normal_force_n"] / carry - 1) < 0.1


def test_spinning_friction_holds_the_parcel(tmp_path):
    """Bullet's spinning friction is what keeps the squeezed parcel from turning about the line
    through the contacts: the default episode's carry tilt is 0.20° with the scene's μ_t and
    8.4° with none (measured, regrasps off; 1.5° and 25.7° at the configured tool pitch, before the
    limit-aware timing chose a steeper one for the 2 s carry). The regrasps are off: from a 4°
    turn they would set the parcel down and grasp it again (4.0° without μ_t)."""
    xml, cosim = scene(tmp_path, "[controller.schedule]\nmax_regrasps = 0\n")
    _, with_spin = cosim_pybullet.run(xml, cosim, FMU)
    _, without = cosim_pybullet.run(xml, cosim, FMU, overrides={"torsional_friction": 0.0})
    print(f"carry tilt: {with_spin['max_carry_tilt_deg']:.2f}° with μ_t, {without['max_carry_tilt_deg']:.2f}° without")
    assert with_spin["max_carry_tilt_deg"] < 3.0
    assert without["max_carry_tilt_deg"] > 5.0 and without["max_carry_tilt_deg"] > 10 * with_spin["max_carry_tilt_deg"]


def test_an_off_axis_parcel_is_held_at_the_torsional_capacity(tmp_path):
    """Table 4.4's 5 kg cell with the CoM 75 mm off centre along +y: the spin loop squeezes until
    torsional friction holds the gravity moment. Both contacts hold μ_t (N₁ + N₂), so each
    fingertip needs at least N = m g d / (2 μ_t) = 92.0 N. Measured: the larger fingertip force
    is 112.4 N (1.22×): the parcel turns before the spin loop holds it (234.1 N, 2.55×, with the
    wrists' target fixed)."""
    xml, cosim = scene(tmp_path, "[scene]\nparcel_mass = 5.0\nparcel_size = [0.3, 0.3, 0.3]\nparcel_com_offset = [0.0, 0.075, 0.0]\n\n[controller.trajectory]\nduration = 2.0\n")
    truth = cosim_pybullet.scene_from_mjcf(xml)
    _, summary = cosim_pybullet.run(xml, cosim, FMU)
    assert summary["success"], summary
    cap = -truth["gravity"][2] * truth["parcel_mass"] * 0.075 / (2 * truth["torsional_friction"])
    print(f"carry squeeze {summary['carry_peak_normal_force_n']:.1f} N per fingertip, m g d / (2 mu_t) = {cap:.1f} N")
    assert 1.0 <= summary["carry_peak_normal_force_n"] / cap < 1.7
