//! Pictures and video of an episode: its record replayed through
//! [`mujoco_plant::render::SceneRenderer`] (offscreen, EGL, no GPU needed), with a text overlay
//! (time, phase, squeeze force, m̂, the failure), written as PNG key frames, a strip of them,
//! and an H.264 MP4 through `ffmpeg`.
//!
//! Nothing here runs unless asked for: `parcel-lift run` creates no renderer, and loads no GL
//! library, without `--video`, `--frames` or `--strip`.
//!
//! The frames are drawn from the recorded [`Sample`]s (joint positions and the parcel's pose),
//! so an episode on any plant can be shown, and drawing never changes a simulation.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use controller_fmu::control::{Controller, Phase};
use mujoco_plant::MujocoPlant;
use mujoco_plant::render::{Pose, SceneRenderer, View, png};
use plotters::prelude::*;

use crate::error::InputError;
use crate::master::{Episode, NativeBackend, Sample, Scenario, run_episode};

/// The camera, as on the command line.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Camera {
    /// Three-quarter view from the front: both arms, the parcel and its path.
    #[default]
    Oblique,
    /// Along the push axis, from behind arm 2: the carry runs left to right.
    #[value(name = "push-axis")]
    PushAxis,
}

impl Camera {
    fn view(self) -> View {
        match self {
            Camera::Oblique => View::Oblique,
            Camera::PushAxis => View::PushAxis,
        }
    }
}

/// `--video`, `--frames`, `--strip` and their settings (flattened into `parcel-lift run`).
#[derive(Clone, Debug, Default, clap::Args)]
pub struct VideoArgs {
    /// Write a video of the episode here (MP4, H.264, yuv420p; needs `ffmpeg`).
    #[arg(long, value_name = "FILE.mp4")]
    pub video: Option<PathBuf>,
    /// Frames per second of the video (real time: one second of simulation is one second of video).
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u32).range(1..=240))]
    pub fps: u32,
    /// Frame size of the video, key frames and strip, WxH pixels (even numbers, at most 1920x1080).
    #[arg(long, value_name = "WxH", default_value = "640x480", value_parser = parse_size)]
    pub video_size: (u32, u32),
    /// Write PNG key frames (approach, squeeze, lift-off, mid-carry, set-down, released) into this folder.
    #[arg(long, value_name = "DIR")]
    pub frames: Option<PathBuf>,
    /// Write the key frames side by side, at half size, into this PNG.
    #[arg(long, value_name = "FILE.png")]
    pub strip: Option<PathBuf>,
    /// Which camera.
    #[arg(long, value_enum, default_value_t = Camera::Oblique)]
    pub camera: Camera,
}

impl VideoArgs {
    /// Whether anything is to be rendered.
    pub fn wanted(&self) -> bool {
        self.video.is_some() || self.frames.is_some() || self.strip.is_some()
    }

    /// The options these flags ask for.
    pub fn options(&self) -> RenderOptions {
        RenderOptions {
            video: self.video.clone(),
            fps: self.fps,
            width: self.video_size.0,
            height: self.video_size.1,
            frames: self.frames.clone(),
            strip: self.strip.clone(),
            camera: self.camera,
        }
    }
}

/// `WxH`, e.g. `640x480`.
fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("expected WxH with even numbers of pixels, e.g. 640x480, got {s:?}");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h) = (w.trim().parse::<u32>().map_err(|_| bad())?, h.trim().parse::<u32>().map_err(|_| bad())?);
    let [max_w, max_h] = mujoco_plant::mjcf::OFFSCREEN_SIZE;
    if w < 16 || h < 16 || !w.is_multiple_of(2) || !h.is_multiple_of(2) || w > max_w || h > max_h {
        return Err(format!("{s}: width and height must be even, at least 16 and at most {max_w}x{max_h}"));
    }
    Ok((w, h))
}

/// What to render of an episode.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// MP4 to write.
    pub video: Option<PathBuf>,
    /// Video frames per second.
    pub fps: u32,
    /// Frame width, px (even).
    pub width: u32,
    /// Frame height, px (even).
    pub height: u32,
    /// Folder for the PNG key frames.
    pub frames: Option<PathBuf>,
    /// PNG strip of the key frames.
    pub strip: Option<PathBuf>,
    /// Camera.
    pub camera: Camera,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self { video: None, fps: 30, width: 640, height: 480, frames: None, strip: None, camera: Camera::Oblique }
    }
}

/// What was written.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RenderReport {
    /// The video and its number of frames.
    pub video: Option<(PathBuf, usize)>,
    /// The key frames written, in order.
    pub key_frames: Vec<PathBuf>,
    /// The strip.
    pub strip: Option<PathBuf>,
    /// Frames drawn (video and key frames).
    pub frames_rendered: usize,
    /// Wall time per drawn frame (scene, read-back and overlay; not encoding), s.
    pub seconds_per_frame: f64,
}

/// A moment of the episode worth a picture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyFrame {
    Approach,
    Squeeze,
    LiftOff,
    MidCarry,
    SetDown,
    Released,
    /// The last sample of a failed episode.
    Failure,
}

impl KeyFrame {
    /// File-name and overlay label.
    pub fn name(self) -> &'static str {
        match self {
            KeyFrame::Approach => "approach",
            KeyFrame::Squeeze => "squeeze",
            KeyFrame::LiftOff => "lift-off",
            KeyFrame::MidCarry => "mid-carry",
            KeyFrame::SetDown => "set-down",
            KeyFrame::Released => "released",
            KeyFrame::Failure => "failure",
        }
    }
}

/// Height of the parcel above its start that counts as lifted (m).
const LIFTED: f64 = 0.01;
/// Height above its start below which a parcel counts as set down (m).
const SET_DOWN: f64 = 0.005;

/// The key frames of an episode, as sample indices, in time order: the middle of the approach,
/// the end of the squeeze, the first sample of the carry or release with the parcel 1 cm up, the
/// middle of the carry, the first sample after both with the parcel back within 5 mm of its start
/// height, the end of the release; and the last sample of an episode that failed. A moment the episode never reached
/// is left out.
pub fn key_frames(samples: &[Sample]) -> Vec<(KeyFrame, usize)> {
    let Some(first) = samples.first() else { return Vec::new() };
    let z0 = first.inputs.parcel_position[2];
    let in_phase = |p: Phase| samples.iter().enumerate().filter(move |(_, s)| s.outputs.phase == p).map(|(i, _)| i);
    let middle = |p: Phase| {
        let v: Vec<usize> = in_phase(p).collect();
        v.get(v.len() / 2).copied()
    };
    let mut out = Vec::new();
    let mut push = |k, i: Option<usize>| {
        if let Some(i) = i {
            out.push((k, i));
        }
    };
    push(KeyFrame::Approach, middle(Phase::Approach));
    push(KeyFrame::Squeeze, in_phase(Phase::Squeeze).next_back());
    let carrying = |s: &Sample| matches!(s.outputs.phase, Phase::Carry | Phase::Release);
    let lift = samples.iter().position(|s| carrying(s) && s.inputs.parcel_position[2] > z0 + LIFTED);
    push(KeyFrame::LiftOff, lift);
    let mid = middle(Phase::Carry);
    push(KeyFrame::MidCarry, mid);
    // Set down: back near the floor after it was lifted, and not before the middle of the carry.
    let set_down = lift.and_then(|l| {
        let from = mid.map_or(l, |m| m.max(l));
        (from..samples.len()).find(|&i| carrying(&samples[i]) && samples[i].inputs.parcel_position[2] <= z0 + SET_DOWN)
    });
    push(KeyFrame::SetDown, set_down);
    push(KeyFrame::Released, in_phase(Phase::Release).next_back());
    if samples.last().is_some_and(|s| s.outputs.failure.is_some()) {
        push(KeyFrame::Failure, Some(samples.len() - 1));
    }
    out.sort_by_key(|&(_, i)| i);
    out
}

/// The sample each video frame shows: frame k at time k/fps of the episode (nearest sample),
/// up to the last sample.
pub fn video_frame_samples(samples: &[Sample], fps: u32) -> Vec<usize> {
    let (Some(first), Some(last)) = (samples.first(), samples.last()) else { return Vec::new() };
    let (t0, t1) = (first.inputs.time, last.inputs.time);
    let n = ((t1 - t0) * fps as f64 + 1e-9).floor() as usize + 1;
    let mut j = 0;
    (0..n)
        .map(|k| {
            let t = t0 + k as f64 / fps as f64;
            while j + 1 < samples.len() && (samples[j + 1].inputs.time - t).abs() <= (samples[j].inputs.time - t).abs() {
                j += 1;
            }
            j
        })
        .collect()
}

fn pose(s: &Sample) -> Pose {
    Pose { q: s.inputs.q, parcel_position: s.inputs.parcel_position, parcel_quat: s.inputs.parcel_quat }
}

/// Runs `scenario` with the native controller on MuJoCo and renders it as `options` ask (for
/// callers that have no episode yet, e.g. a campaign's worst cases).
///
/// # Errors
/// As [`run_episode`] and [`render_episode`].
pub fn record_episode(scenario: &Scenario, options: &RenderOptions) -> Result<(Episode, RenderReport)> {
    let controller = Controller::new(scenario.controller).map_err(|e| InputError(e.to_string()))?;
    let mut plant = MujocoPlant::new(&scenario.scene).map_err(|e| InputError(e.to_string()))?;
    let episode = run_episode(&mut plant, &mut NativeBackend(controller), scenario)?;
    let report = render_episode(scenario, &episode, options)?;
    Ok((episode, report))
}

/// Renders a recorded `episode` of `scenario`: the video, key frames and strip `options` ask for.
///
/// # Errors
/// When no GL context can be opened (the message names the Debian packages), `ffmpeg` is
/// missing or fails, or a file cannot be written.
pub fn render_episode(scenario: &Scenario, episode: &Episode, options: &RenderOptions) -> Result<RenderReport> {
    let samples = &episode.samples;
    if samples.is_empty() {
        bail!("the episode has no samples to render");
    }
    let mut report = RenderReport::default();
    if options.video.is_none() && options.frames.is_none() && options.strip.is_none() {
        return Ok(report);
    }
    let (w, h) = (options.width, options.height);
    let mut renderer = SceneRenderer::new(&scenario.scene, w, h).map_err(|e| anyhow!("{e}"))?;
    let view = options.camera.view();
    let mut frame = vec![0u8; (w * h * 3) as usize];
    let mut drawing = 0.0;
    let mut raw = vec![0u8; (w * h * 3) as usize];
    let mut draw = |i: usize, label: Option<&str>, frame: &mut Vec<u8>, raw: &mut Vec<u8>| -> Result<()> {
        let start = Instant::now();
        raw.copy_from_slice(renderer.render(&pose(&samples[i]), view).map_err(|e| anyhow!("{e}"))?);
        frame.copy_from_slice(raw);
        let lines = overlay_lines(scenario, &samples[i], label, episode.summary.failure.as_deref());
        overlay(frame, w, h, &lines, 0, h as f64 / 26.0)?;
        drawing += start.elapsed().as_secs_f64();
        report.frames_rendered += 1;
        Ok(())
    };

    if let Some(path) = &options.video {
        let mut enc = Mp4Writer::start(path, w, h, options.fps)?;
        let indices = video_frame_samples(samples, options.fps);
        for &i in &indices {
            draw(i, None, &mut frame, &mut raw)?;
            enc.push(&frame)?;
        }
        enc.finish()?;
        report.video = Some((path.clone(), indices.len()));
    }

    if options.frames.is_some() || options.strip.is_some() {
        let keys = key_frames(samples);
        let mut pictures = Vec::with_capacity(keys.len());
        for (n, &(key, i)) in keys.iter().enumerate() {
            draw(i, Some(key.name()), &mut frame, &mut raw)?;
            if let Some(dir) = &options.frames {
                std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
                let path = dir.join(format!("{:02}_{}.png", n + 1, key.name()));
                write_png(&path, &frame, w, h)?;
                report.key_frames.push(path);
            }
            pictures.push(raw.clone());
        }
        if let Some(path) = &options.strip {
            let (mut strip, sw, sh) = strip(&pictures, w, h);
            // One line per tile, large enough to read at half size: the moment, the time, the phase.
            for (k, &(key, i)) in keys.iter().enumerate() {
                let s = &samples[i];
                let text = format!("{}  t = {:.2} s", key.name(), s.inputs.time);
                let x0 = k as i32 * (w / 2 + STRIP_GAP) as i32;
                overlay(&mut strip, sw, sh, &[(text, RGBColor(255, 255, 255))], x0, sh as f64 / 13.0)?;
            }
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
            }
            write_png(path, &strip, sw, sh)?;
            report.strip = Some(path.clone());
        }
    }
    report.seconds_per_frame = if report.frames_rendered > 0 { drawing / report.frames_rendered as f64 } else { 0.0 };
    Ok(report)
}

/// Wall time of drawing video frames of `episode` at `width` × `height` from the oblique
/// camera (scene, read-back and overlay; no encoding): `(first frame, mean of the next `frames`)`
/// in s. The first frame includes the context's and the shaders' creation.
///
/// # Errors
/// As [`render_episode`].
pub fn time_frames(scenario: &Scenario, episode: &Episode, width: u32, height: u32, frames: usize) -> Result<(f64, f64)> {
    let samples = &episode.samples;
    let indices = video_frame_samples(samples, 30);
    if indices.len() < 2 {
        bail!("the episode is too short to time its frames");
    }
    let start = Instant::now();
    let mut renderer = SceneRenderer::new(&scenario.scene, width, height).map_err(|e| anyhow!("{e}"))?;
    let mut frame = vec![0u8; (width * height * 3) as usize];
    let mut one = |i: usize, frame: &mut Vec<u8>| -> Result<()> {
        frame.copy_from_slice(renderer.render(&pose(&samples[i]), View::Oblique).map_err(|e| anyhow!("{e}"))?);
        overlay(frame, width, height, &overlay_lines(scenario, &samples[i], None, None), 0, height as f64 / 26.0)
    };
    one(indices[0], &mut frame)?;
    let first = start.elapsed().as_secs_f64();
    let start = Instant::now();
    for k in 0..frames {
        one(indices[1 + k % (indices.len() - 1)], &mut frame)?;
    }
    Ok((first, start.elapsed().as_secs_f64() / frames.max(1) as f64))
}

/// The overlay's lines: time and phase; squeeze force measured and desired; m̂ and the true
/// mass; the failure (if the episode failed, from the moment it did).
fn overlay_lines(scenario: &Scenario, s: &Sample, label: Option<&str>, episode_failure: Option<&str>) -> Vec<(String, RGBColor)> {
    let white = RGBColor(255, 255, 255);
    let mut lines = Vec::new();
    let phase = s.outputs.phase.name().replace('_', "-");
    let head = match label {
        Some(l) => format!("{l}   t = {:.2} s   phase: {phase}", s.inputs.time),
        None => format!("t = {:.2} s   phase: {phase}", s.inputs.time),
    };
    lines.push((head, white));
    // Adding +0.0 turns a −0.0 (no contact) into 0.0, so the overlay never reads "-0 N".
    let [f1, f2] = s.inputs.normal_force.map(|f| f + 0.0);
    let [d1, d2] = s.outputs.force_desired.map(|f| f + 0.0);
    lines.push((format!("squeeze {f1:.0} N | {f2:.0} N   (desired {d1:.0} | {d2:.0} N)"), white));
    lines.push((format!("mass estimate {:.2} kg   (true {:.2} kg)", s.outputs.mass_estimate, scenario.scene.parcel_mass), white));
    match (s.outputs.failure, episode_failure) {
        (Some(f), _) => lines.push((format!("FAILED: {}", f.name().replace('_', " ")), RGBColor(255, 90, 80))),
        (None, Some(f)) if s.outputs.phase == Phase::Done || s.outputs.phase == Phase::Retreat => {
            lines.push((format!("episode failed: {}", f.replace('_', " ")), RGBColor(255, 90, 80)))
        }
        _ => {}
    }
    lines
}

/// Draws `lines` in `size` px type on a dark translucent panel at the top of the RGB `frame`,
/// from column `x0`.
fn overlay(frame: &mut [u8], w: u32, h: u32, lines: &[(String, RGBColor)], x0: i32, size: f64) -> Result<()> {
    crate::plot::register_font();
    let size = size.max(11.0);
    let line_h = (size * 1.25).round() as i32;
    let pad = (size * 0.5).round() as i32;
    let root = BitMapBackend::with_buffer(frame, (w, h)).into_drawing_area();
    let font = FontDesc::new(FontFamily::SansSerif, size, FontStyle::Normal);
    let widest = lines.iter().map(|(t, _)| root.estimate_text_size(t, &TextStyle::from(font.clone())).map_or(0, |(tw, _)| tw as i32)).max().unwrap_or(0);
    let panel = [(x0, 0), (x0 + widest + 2 * pad, line_h * lines.len() as i32 + 2 * pad)];
    root.draw(&Rectangle::new(panel, RGBAColor(0, 0, 0, 0.55).filled())).map_err(|e| anyhow!("overlay: {e}"))?;
    for (k, (text, color)) in lines.iter().enumerate() {
        let style = font.clone().color(color);
        root.draw(&Text::new(text.as_str(), (x0 + pad, pad + k as i32 * line_h), style)).map_err(|e| anyhow!("overlay: {e}"))?;
    }
    root.present().map_err(|e| anyhow!("overlay: {e}"))?;
    Ok(())
}

/// White columns between the tiles of a strip, px.
const STRIP_GAP: u32 = 4;

/// The frames side by side at half size (2×2 box filter), [`STRIP_GAP`] apart.
fn strip(frames: &[Vec<u8>], w: u32, h: u32) -> (Vec<u8>, u32, u32) {
    let (hw, hh, gap) = (w / 2, h / 2, STRIP_GAP);
    let n = frames.len().max(1) as u32;
    let sw = n * hw + (n - 1) * gap;
    let mut out = vec![255u8; (sw * hh * 3) as usize];
    for (k, f) in frames.iter().enumerate() {
        let x0 = k as u32 * (hw + gap);
        for y in 0..hh {
            for x in 0..hw {
                for c in 0..3 {
                    let at = |dx: u32, dy: u32| f[(((2 * y + dy) * w + 2 * x + dx) * 3 + c) as usize] as u32;
                    let v = (at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1) + 2) / 4;
                    out[((y * sw + x0 + x) * 3 + c) as usize] = v as u8;
                }
            }
        }
    }
    (out, sw, hh)
}

/// Writes an RGB image as PNG.
///
/// # Errors
/// If the file cannot be written.
pub fn write_png(path: &Path, rgb: &[u8], w: u32, h: u32) -> Result<()> {
    let file = std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::High);
    let mut writer = enc.write_header().with_context(|| format!("cannot write {}", path.display()))?;
    writer.write_image_data(rgb).with_context(|| format!("cannot write {}", path.display()))?;
    writer.finish().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// `ffmpeg` encoding raw RGB frames from its stdin into H.264 (yuv420p, faststart: plays in a
/// browser).
struct Mp4Writer {
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    path: PathBuf,
}

impl Mp4Writer {
    fn start(path: &Path, w: u32, h: u32, fps: u32) -> Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let mut child = Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24"])
            .args(["-s", &format!("{w}x{h}"), "-r", &fps.to_string(), "-i", "-"])
            .args(["-c:v", "libx264", "-preset", "medium", "-crf", "23", "-pix_fmt", "yuv420p", "-movflags", "+faststart"])
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                if e.kind() == std::io::ErrorKind::NotFound {
                    anyhow!("--video needs ffmpeg, which is not on PATH: install the Debian package ffmpeg (`cargo xtask setup` does)")
                } else {
                    anyhow!("cannot start ffmpeg: {e}")
                }
            })?;
        let stdin = child.stdin.take();
        Ok(Self { child: Some(child), stdin, path: path.to_path_buf() })
    }

    fn push(&mut self, rgb: &[u8]) -> Result<()> {
        let ok = self.stdin.as_mut().is_some_and(|s| s.write_all(rgb).is_ok());
        if !ok {
            // ffmpeg has quit; its stderr says why.
            return Err(self.wait().err().unwrap_or_else(|| anyhow!("ffmpeg stopped reading frames for {}", self.path.display())));
        }
        Ok(())
    }

    /// Closes ffmpeg's input and waits for it.
    fn wait(&mut self) -> Result<()> {
        drop(self.stdin.take());
        let Some(child) = self.child.take() else { return Ok(()) };
        let out = child.wait_with_output().with_context(|| format!("waiting for ffmpeg writing {}", self.path.display()))?;
        if !out.status.success() {
            bail!("ffmpeg could not write {} ({}): {}", self.path.display(), out.status, String::from_utf8_lossy(&out.stderr).trim());
        }
        Ok(())
    }

    fn finish(mut self) -> Result<()> {
        self.wait()
    }
}

impl Drop for Mp4Writer {
    fn drop(&mut self) {
        // An episode that failed to render still reaps its ffmpeg.
        let _ = self.wait();
    }
}
