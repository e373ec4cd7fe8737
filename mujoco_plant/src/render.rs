//! Offscreen pictures of the scene, headless: mujoco-rs's [`MjRenderer`] on an EGL pbuffer,
//! which on a machine without a GPU is Mesa's software rasteriser (llvmpipe).
//!
//! Why this renderer: it is the MuJoCo binding this crate already uses, its EGL path needs no
//! window system (no X server, no Xvfb) and no OSMesa, and glutin loads `libEGL.so.1` with
//! `dlopen` on the first [`SceneRenderer::new`] — a process that never renders loads no GL
//! library (the test `tests/render.rs` checks this on `parcel-lift run`).
//!
//! A [`SceneRenderer`] owns its own copy of the scene's model and data: it draws a [`Pose`]
//! (joint positions and the parcel's pose, e.g. replayed from an episode's record), never the
//! plant that is being stepped, so rendering cannot change a simulation.

use std::fmt;

use mujoco_rs::prelude::*;
use mujoco_rs::renderer::{MjRenderer, RendererError};
use plant_api::{N_ARMS, N_JOINTS, SceneSpec};

use crate::mjcf::{self, ARM_PREFIXES, PARCEL};

pub use mujoco_rs::renderer::png;

/// The Debian packages offscreen rendering needs: the EGL loader, Mesa's EGL vendor and Mesa's
/// DRI drivers (llvmpipe among them).
pub const GL_PACKAGES: [&str; 3] = ["libegl1", "libegl-mesa0", "libgl1-mesa-dri"];

/// A named camera of the generated scene ([`mjcf::CAMERAS`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// Three-quarter view from the front: both arms, the parcel and its path.
    Oblique,
    /// Along the push axis (from +x, behind arm 2): the transport runs left (pick) to right (place).
    PushAxis,
}

impl View {
    /// The camera's name in the MJCF.
    pub fn camera_name(self) -> &'static str {
        match self {
            View::Oblique => mjcf::CAMERAS[0].0,
            View::PushAxis => mjcf::CAMERAS[1].0,
        }
    }
}

/// What a frame shows: both arms' joint positions and the parcel's pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Joint positions A1…A7 of arm 1 and arm 2, rad.
    pub q: [[f64; N_JOINTS]; N_ARMS],
    /// Parcel box centre, world, m.
    pub parcel_position: [f64; 3],
    /// Parcel orientation `[w, x, y, z]`.
    pub parcel_quat: [f64; 4],
}

/// Why nothing could be rendered.
#[derive(Debug)]
pub enum RenderError {
    /// No OpenGL context: EGL or Mesa is missing (the message names the packages).
    NoGl(String),
    /// The frame size is zero, odd or larger than the scene's offscreen buffer.
    Size(String),
    /// The scene does not compile.
    Scene(String),
    /// Drawing or reading back the frame failed.
    Render(String),
}

impl fmt::Display for RenderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RenderError::NoGl(m) | RenderError::Size(m) | RenderError::Scene(m) | RenderError::Render(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for RenderError {}

/// The message for a failed OpenGL start: glutin's reason and what to install.
fn no_gl(e: &RendererError) -> RenderError {
    let mut reason = e.to_string();
    let mut source = std::error::Error::source(e);
    while let Some(s) = source {
        reason.push_str(": ");
        reason.push_str(&s.to_string());
        source = s.source();
    }
    RenderError::NoGl(format!(
        "offscreen rendering needs EGL with Mesa's software renderer, and no EGL context could be \
         opened ({reason}); install the Debian packages {} (`cargo xtask setup` does)",
        GL_PACKAGES.join(" ")
    ))
}

/// Draws poses of one scene into RGB frames.
pub struct SceneRenderer {
    // Field order: the renderer (GL context, MuJoCo's rendering context) goes before the data.
    renderer: MjRenderer,
    data: MjData<Box<MjModel>>,
    arms: [[usize; N_JOINTS]; N_ARMS],
    parcel_qpos: usize,
    cameras: [usize; 2],
    width: u32,
    height: u32,
}

impl fmt::Debug for SceneRenderer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SceneRenderer").field("width", &self.width).field("height", &self.height).finish_non_exhaustive()
    }
}

impl SceneRenderer {
    /// The scene `spec` with an offscreen buffer of `width` × `height` pixels (even numbers, at
    /// most [`mjcf::OFFSCREEN_SIZE`]: H.264 in yuv420p needs even sizes).
    ///
    /// # Errors
    /// [`RenderError::Size`] for a bad size, [`RenderError::Scene`] if the scene does not
    /// compile, [`RenderError::NoGl`] when no EGL context can be opened (no libEGL, no Mesa
    /// vendor, no usable device).
    pub fn new(spec: &SceneSpec, width: u32, height: u32) -> Result<Self, RenderError> {
        let [max_w, max_h] = mjcf::OFFSCREEN_SIZE;
        if width == 0 || height == 0 || !width.is_multiple_of(2) || !height.is_multiple_of(2) || width > max_w || height > max_h {
            return Err(RenderError::Size(format!(
                "the frame size must be even and between 2x2 and {max_w}x{max_h} pixels, got {width}x{height}"
            )));
        }
        let xml = mjcf::scene_mjcf(spec).map_err(|e| RenderError::Scene(e.to_string()))?;
        let model = MjModel::from_xml_string(&xml).map_err(|e| RenderError::Scene(e.to_string()))?;
        let id = |ty: MjtObjBase, name: &str| {
            model.name_to_id(ty, name).ok_or_else(|| RenderError::Scene(format!("the generated scene has no {ty:?} named {name}")))
        };
        let mut arms = [[0; N_JOINTS]; N_ARMS];
        for (arm, prefix) in ARM_PREFIXES.iter().enumerate() {
            for (j, adr) in arms[arm].iter_mut().enumerate() {
                let act = id(MjtObjBase::mjOBJ_ACTUATOR, &format!("{prefix}A{}", j + 1))?;
                *adr = model.jnt_qposadr()[model.actuator_trnid()[act][0] as usize] as usize;
            }
        }
        let free = id(MjtObjBase::mjOBJ_JOINT, &format!("{PARCEL}_free"))?;
        let parcel_qpos = model.jnt_qposadr()[free] as usize;
        let cameras = [id(MjtObjBase::mjOBJ_CAMERA, View::Oblique.camera_name())?, id(MjtObjBase::mjOBJ_CAMERA, View::PushAxis.camera_name())?];
        let renderer = MjRenderer::builder()
            .width(width)
            .height(height)
            .camera(MjvCamera::new_fixed(cameras[0]))
            .build(&model)
            .map_err(|e| match e {
                RendererError::GlutinError(_) => no_gl(&e),
                other => RenderError::Render(format!("creating the offscreen renderer: {other}")),
            })?;
        let data = MjData::try_new(Box::new(model)).map_err(|e| RenderError::Scene(e.to_string()))?;
        Ok(Self { renderer, data, arms, parcel_qpos, cameras, width, height })
    }

    /// Frame width, px.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Frame height, px.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Draws `pose` seen from `view`; returns the frame as RGB bytes, rows top to bottom
    /// (`width × height × 3`).
    ///
    /// # Errors
    /// [`RenderError::Render`] if the GL context cannot be made current or the pixels cannot
    /// be read back.
    pub fn render(&mut self, pose: &Pose, view: View) -> Result<&[u8], RenderError> {
        let qpos = self.data.qpos_mut();
        for (adrs, q) in self.arms.iter().zip(&pose.q) {
            for (&adr, &v) in adrs.iter().zip(q) {
                qpos[adr] = v;
            }
        }
        let p = self.parcel_qpos;
        qpos[p..p + 3].copy_from_slice(&pose.parcel_position);
        qpos[p + 3..p + 7].copy_from_slice(&pose.parcel_quat);
        // Positions only (bodies, geoms, cameras, lights): nothing else is drawn.
        self.data.forward_kinematics();
        let camera = match view {
            View::Oblique => self.cameras[0],
            View::PushAxis => self.cameras[1],
        };
        self.renderer.set_camera(MjvCamera::new_fixed(camera));
        let failed = |e: RendererError| RenderError::Render(format!("rendering a frame: {e}"));
        self.renderer.sync_data(&mut self.data).map_err(failed)?;
        self.renderer.render().map_err(failed)?;
        self.renderer.rgb_flat().ok_or_else(|| RenderError::Render("the renderer has no RGB buffer".into()))
    }
}
