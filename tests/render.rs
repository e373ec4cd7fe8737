//! Pictures and video of an episode: offscreen rendering on EGL/llvmpipe, the key
//! frames, the MP4, and that `parcel-lift run` loads no GL library unless asked to render.

use std::path::Path;
use std::process::Command;
use std::sync::{Mutex, MutexGuard, OnceLock};

use controller_fmu::control::Controller;
use mujoco_plant::MujocoPlant;
use mujoco_plant::mjcf::PARCEL_RGBA;
use mujoco_plant::render::{Pose, SceneRenderer, View};
use parcel_lift::master::{Episode, NativeBackend, Scenario, run_episode};
use parcel_lift::video::{KeyFrame, RenderOptions, key_frames, render_episode, time_frames, video_frame_samples};
use plant_api::SceneSpec;

const W: u32 = 320;
const H: u32 = 240;

/// One GL context at a time in this process.
fn gl() -> MutexGuard<'static, ()> {
    static GL: Mutex<()> = Mutex::new(());
    GL.lock().unwrap_or_else(|p| p.into_inner())
}

/// The default episode (5 kg, 0.2 m, 2 s), run once with the native controller on MuJoCo.
fn default_episode() -> &'static (Scenario, Episode) {
    static EP: OnceLock<(Scenario, Episode)> = OnceLock::new();
    EP.get_or_init(|| {
        let sc = Scenario::default();
        let mut plant = MujocoPlant::new(&sc.scene).unwrap();
        let mut backend = NativeBackend(Controller::new(sc.controller).unwrap());
        let ep = run_episode(&mut plant, &mut backend, &sc).unwrap();
        assert!(ep.summary.success, "the default episode succeeds: {:?}", ep.summary.failure);
        (sc, ep)
    })
}

fn start_pose(spec: &SceneSpec) -> Pose {
    Pose {
        q: spec.arm_start_q,
        parcel_position: [spec.parcel_start_xy[0], spec.parcel_start_xy[1], 0.5 * spec.parcel_size[2]],
        parcel_quat: [1.0, 0.0, 0.0, 0.0],
    }
}

/// Pixels whose chromaticity is the parcel's colour (shading scales all channels alike):
/// green/red and blue/red within 0.06 of the parcel's, not too dark to tell.
fn parcel_pixels(rgb: &[u8], w: u32) -> Vec<(u32, u32)> {
    let [r0, g0, b0, _] = PARCEL_RGBA;
    let (gr, br) = (g0 / r0, b0 / r0);
    rgb.chunks_exact(3)
        .enumerate()
        .filter(|(_, p)| {
            let (r, g, b) = (p[0] as f64, p[1] as f64, p[2] as f64);
            r > 40.0 && (g / r - gr).abs() < 0.06 && (b / r - br).abs() < 0.06
        })
        .map(|(i, _)| (i as u32 % w, i as u32 / w))
        .collect()
}

#[test]
fn a_rendered_frame_is_neither_blank_nor_uniform() {
    let _gl = gl();
    let spec = SceneSpec::default();
    let mut r = SceneRenderer::new(&spec, W, H).unwrap();
    for view in [View::Oblique, View::PushAxis] {
        let rgb = r.render(&start_pose(&spec), view).unwrap().to_vec();
        assert_eq!(rgb.len(), (W * H * 3) as usize);
        let mut counts = std::collections::HashMap::new();
        for p in rgb.chunks_exact(3) {
            *counts.entry([p[0], p[1], p[2]]).or_insert(0usize) += 1;
        }
        let commonest = counts.values().max().copied().unwrap();
        assert!(counts.len() > 500, "{view:?}: only {} distinct colours", counts.len());
        assert!(commonest < (W * H / 2) as usize, "{view:?}: one colour covers {commonest} of {} pixels", W * H);
        let mean = rgb.iter().map(|&v| v as f64).sum::<f64>() / rgb.len() as f64;
        let sd = (rgb.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / rgb.len() as f64).sqrt();
        assert!(sd > 20.0 && (30.0..230.0).contains(&mean), "{view:?}: mean {mean:.0}, sd {sd:.1}");
        // The parcel is in the picture, in its own colour.
        assert!(parcel_pixels(&rgb, W).len() > 300, "{view:?}: {} parcel pixels", parcel_pixels(&rgb, W).len());
    }
}

#[test]
fn the_parcel_moves_from_the_pick_side_to_the_place_side_of_the_picture() {
    let (sc, ep) = default_episode();
    let keys = key_frames(&ep.samples);
    let names: Vec<KeyFrame> = keys.iter().map(|k| k.0).collect();
    assert_eq!(
        names,
        [KeyFrame::Approach, KeyFrame::Squeeze, KeyFrame::LiftOff, KeyFrame::MidCarry, KeyFrame::SetDown, KeyFrame::Released]
    );
    let at = |k: KeyFrame| keys.iter().find(|e| e.0 == k).unwrap().1;
    let _gl = gl();
    let mut r = SceneRenderer::new(&sc.scene, W, H).unwrap();
    // Along the push axis +y (pick at y = -0.4, place at +0.4) runs left to right.
    let mut centroid = |i: usize| {
        let s = &ep.samples[i];
        let pose = Pose { q: s.inputs.q, parcel_position: s.inputs.parcel_position, parcel_quat: s.inputs.parcel_quat };
        let px = parcel_pixels(r.render(&pose, View::PushAxis).unwrap(), W);
        assert!(px.len() > 200, "sample {i}: {} parcel pixels", px.len());
        px.iter().map(|p| p.0 as f64).sum::<f64>() / px.len() as f64 / W as f64
    };
    let pick = centroid(at(KeyFrame::Squeeze));
    let mid = centroid(at(KeyFrame::MidCarry));
    let place = centroid(at(KeyFrame::SetDown));
    eprintln!("parcel centroid: {pick:.3} W picked, {mid:.3} W mid-carry, {place:.3} W set down");
    // (Measured: 0.37 W picked, 0.49 W mid-carry, 0.62 W set down.)
    assert!(pick < 0.45 && place > 0.55 && place - pick > 0.15, "parcel centroid at {pick:.2} W when picked, {place:.2} W when set down");
    assert!(pick < mid && mid < place, "mid-carry at {mid:.2} W is not between {pick:.2} and {place:.2}");
}

/// `ffprobe`'s count of decoded frames, codec, pixel format and duration of `path`.
fn probe(path: &Path) -> (usize, String, String, f64) {
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args(["-show_entries", "stream=nb_read_frames,codec_name,pix_fmt:format=duration", "-of", "json"])
        .arg(path)
        .output()
        .expect("ffprobe runs (Debian ffmpeg; `cargo xtask setup` installs it)");
    assert!(out.status.success(), "ffprobe: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let s = &v["streams"][0];
    (
        s["nb_read_frames"].as_str().unwrap().parse().unwrap(),
        s["codec_name"].as_str().unwrap().to_string(),
        s["pix_fmt"].as_str().unwrap().to_string(),
        v["format"]["duration"].as_str().unwrap().parse().unwrap(),
    )
}

#[test]
fn a_video_has_one_frame_per_step_of_its_rate_and_the_episode_s_duration() {
    let (sc, ep) = default_episode();
    let dir = tempdir("video");
    let fps = 12;
    let opts = RenderOptions {
        video: Some(dir.join("episode.mp4")),
        fps,
        width: 160,
        height: 120,
        frames: Some(dir.join("frames")),
        strip: Some(dir.join("strip.png")),
        ..RenderOptions::default()
    };
    let report = {
        let _gl = gl();
        // The bench's frame timing runs (its numbers are printed, not judged: timing lives in the bench).
        let (first, each) = time_frames(sc, ep, 640, 480, 10).unwrap();
        assert!(first > 0.0 && each > 0.0, "{first} {each}");
        eprintln!("640x480: first frame {:.0} ms, then {:.0} ms a frame", first * 1e3, each * 1e3);
        render_episode(sc, ep, &opts).unwrap()
    };
    let sim = ep.samples.last().unwrap().inputs.time - ep.samples[0].inputs.time;
    let expected = video_frame_samples(&ep.samples, fps).len();
    assert_eq!(expected, (sim * fps as f64).floor() as usize + 1);
    assert_eq!(report.video.as_ref().unwrap().1, expected);
    let (frames, codec, pix_fmt, duration) = probe(&dir.join("episode.mp4"));
    assert_eq!((frames, codec.as_str(), pix_fmt.as_str()), (expected, "h264", "yuv420p"));
    assert!((duration - expected as f64 / fps as f64).abs() < 0.5 / fps as f64, "duration {duration} s for {expected} frames at {fps} fps");
    // Six key frames and a strip of them at half size.
    assert_eq!(report.key_frames.len(), 6);
    for f in &report.key_frames {
        assert!(f.is_file(), "{}", f.display());
    }
    assert!(report.key_frames[2].ends_with("03_lift-off.png"));
    let strip = std::fs::read(dir.join("strip.png")).unwrap();
    let (sw, sh) = (u32::from_be_bytes(strip[16..20].try_into().unwrap()), u32::from_be_bytes(strip[20..24].try_into().unwrap()));
    assert_eq!((sw, sh), (6 * 80 + 5 * 4, 60));
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("parcel-lift-render-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The GL libraries the dynamic loader loaded into a `parcel-lift run` (glibc's `LD_DEBUG=libs`
/// reports every library it loads, `dlopen`ed ones included).
fn gl_libraries_loaded(name: &str, extra: &[&str], env: &[(&str, &str)]) -> (Vec<String>, std::process::Output) {
    let dir = tempdir(name);
    let out = Command::new(env!("CARGO_BIN_EXE_parcel-lift"))
        .args(["run", "--controller", "native", "--duration", "1", "--out"])
        .arg(dir.join("run"))
        .args(extra)
        .envs(env.iter().copied())
        .env("LD_DEBUG", "libs")
        .env("LD_DEBUG_OUTPUT", dir.join("ld"))
        .current_dir(&dir)
        .output()
        .unwrap();
    let mut gl = Vec::new();
    for e in std::fs::read_dir(&dir).unwrap().flatten() {
        if e.file_name().to_string_lossy().starts_with("ld.") {
            let log = std::fs::read_to_string(e.path()).unwrap();
            for line in log.lines().filter(|l| l.contains("calling init:")) {
                let lib = line.rsplit('/').next().unwrap_or(line).to_string();
                if ["libEGL", "libGL", "libOpenGL", "libgbm", "_dri.so", "libglapi"].iter().any(|n| lib.contains(n)) {
                    gl.push(lib);
                }
            }
        }
    }
    (gl, out)
}

#[test]
fn run_without_video_loads_no_gl_library_and_with_frames_it_does() {
    let (gl, out) = gl_libraries_loaded("no-video", &[], &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(gl.is_empty(), "`parcel-lift run` without --video loaded {gl:?}");
    // The same check sees them when the run renders.
    let (gl, out) = gl_libraries_loaded("frames", &["--frames", "frames", "--video-size", "160x120"], &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(gl.iter().any(|l| l.starts_with("libEGL")), "rendering loaded {gl:?}");
}

#[test]
fn a_missing_gl_stack_is_an_error_naming_the_packages_not_a_crash() {
    // glvnd then finds no EGL vendor (as without libegl-mesa0).
    let env = [("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent/50_mesa.json"), ("__EGL_VENDOR_LIBRARY_DIRS", "/nonexistent")];
    let (_, out) = gl_libraries_loaded("no-vendor", &["--frames", "frames", "--video-size", "160x120"], &env);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "exit {:?}: {stderr}", out.status);
    assert!(stderr.contains("libegl1 libegl-mesa0 libgl1-mesa-dri") && stderr.contains("cargo xtask setup"), "{stderr}");
}

#[test]
fn bad_video_flags_are_input_errors() {
    for (flag, value) in [("--video-size", "641x480"), ("--video-size", "big"), ("--video-size", "4000x100"), ("--fps", "0")] {
        let out = Command::new(env!("CARGO_BIN_EXE_parcel-lift")).args(["run", flag, value]).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {stderr}");
        assert!(stderr.contains(flag), "{flag} {value}: {stderr}");
    }
}

#[test]
fn a_failed_episode_s_key_frames_end_with_the_failure_in_time_order() {
    let mut sc = Scenario::default();
    // 24 kg: past the first failing mass (21 kg since the squeeze cap, 19 kg before it).
    sc.scene.parcel_mass = 24.0;
    // Limits reported: enforced, a wrist's safety stop would end it before the slip.
    sc.limits = parcel_lift::limits::LimitMode::Report;
    let sc = sc.consistent();
    let mut plant = MujocoPlant::new(&sc.scene).unwrap();
    let ep = run_episode(&mut plant, &mut NativeBackend(Controller::new(sc.controller).unwrap()), &sc).unwrap();
    assert_eq!(ep.summary.failure.as_deref(), Some("slipped"));
    let keys = key_frames(&ep.samples);
    assert_eq!(keys.last(), Some(&(KeyFrame::Failure, ep.samples.len() - 1)));
    assert!(keys.windows(2).all(|w| w[0].1 <= w[1].1), "{keys:?}");
    assert!(!keys.iter().any(|k| matches!(k.0, KeyFrame::SetDown | KeyFrame::Released)), "{keys:?}");
}

#[test]
fn a_missing_ffmpeg_is_an_error_naming_the_package() {
    let (_, out) = gl_libraries_loaded("no-ffmpeg", &["--video", "v.mp4", "--video-size", "160x120"], &[("PATH", "/nonexistent")]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "exit {:?}: {stderr}", out.status);
    assert!(stderr.contains("install the Debian package ffmpeg"), "{stderr}");
}
