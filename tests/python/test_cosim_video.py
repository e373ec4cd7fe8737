"""examples/python/cosim_mujoco.py --video: the episode filmed headless by mujoco.Renderer
(MUJOCO_GL=egl, Mesa's llvmpipe) into an H.264 MP4 with one frame per 1/fps of simulated time,
read back with ffprobe.

Run by `cargo xtask test` (which installs ffmpeg and EGL through `cargo xtask setup`); the CLI
and FMU paths come from PARCEL_LIFT_BIN and PARCEL_LIFT_FMU as in test_cosim.py.
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FMU = os.environ.get("PARCEL_LIFT_FMU", str(ROOT / "target/fmu/parcel_lift_controller.fmu"))
BIN = os.environ.get("PARCEL_LIFT_BIN", str(ROOT / "target/release/parcel-lift"))


def test_cosim_video_has_one_frame_per_step_of_its_rate(tmp_path):
    assert Path(BIN).is_file(), f"no {BIN}: `cargo build --release` (cargo xtask test does)"
    assert Path(FMU).is_file(), f"no {FMU}: `cargo xtask fmu`"
    scene, cosim = tmp_path / "scene.xml", tmp_path / "cosim.json"
    subprocess.run([BIN, "scene", "--out", str(scene), "--cosim-json", str(cosim)], check=True, capture_output=True)
    video, fps = tmp_path / "episode.mp4", 10
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    run = subprocess.run(
        [sys.executable, str(ROOT / "examples/python/cosim_mujoco.py"), "--scene", str(scene), "--cosim", str(cosim),
         "--fmu", FMU, "--video", str(video), "--fps", str(fps), "--size", "160x120", "--camera", "push_axis"],
        capture_output=True, text=True, env=env,
    )
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["success"], summary
    # Frame k is the sample nearest to k/fps: every k with k/fps <= T + h/2 for samples up to T.
    h = json.loads(cosim.read_text())["control_step"]
    assert summary["video_frames"] == math.floor((summary["sim_time_s"] + 0.5 * h) * fps) + 1, summary

    probe = subprocess.run(
        ["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
         "-show_entries", "stream=nb_read_frames,codec_name,pix_fmt,width,height:format=duration", "-of", "json", str(video)],
        check=True, capture_output=True, text=True,
    )
    info = json.loads(probe.stdout)
    stream = info["streams"][0]
    assert (stream["codec_name"], stream["pix_fmt"], stream["width"], stream["height"]) == ("h264", "yuv420p", 160, 120)
    assert int(stream["nb_read_frames"]) == summary["video_frames"]
    assert abs(float(info["format"]["duration"]) - summary["video_frames"] / fps) < 0.5 / fps
