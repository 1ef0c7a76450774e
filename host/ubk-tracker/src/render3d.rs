//! Draws a [`SceneGeometry`] with OpenGL (eframe's glow context) and a depth buffer, inside
//! an egui paint callback.
//!
//! It draws straight into egui's frame, whose depth buffer (asked for in `main`) is cleared
//! within the view's clip only. Why not an off-screen target with multisampling, which would
//! smooth the outlines: copying it back makes a software rasteriser (llvmpipe, under Xvfb)
//! finish the frame inside the paint, and its 4× samples cost more than the whole rest of the
//! window (measured: frame time 4.4 → 29 ms, 55 → 30 fps).
//!
//! The geometry is uploaded only when a new body frame was built; orbiting or zooming
//! changes a matrix only.

use crate::scene::{SceneGeometry, SceneVertex};
use eframe::egui_glow;
use eframe::glow::{self, HasContext as _};
use egui::Color32;
use glam::{Mat4, Vec3};
use std::sync::{Arc, Mutex};

/// Bytes per vertex: position and normal (3 × f32 each) and colour (4 × u8).
const VERTEX_BYTES: i32 = 28;

/// What one frame of the view draws.
#[derive(Clone)]
pub struct ViewFrame {
    /// The scene.
    pub geometry: Arc<SceneGeometry>,
    /// Changes whenever `geometry` is a new one (uploaded then only).
    pub generation: u64,
    /// OpenGL clip coordinates from world coordinates.
    pub clip_from_world: Mat4,
    /// The camera position, world frame, metres (for the headlight and the depth shading).
    pub eye_in_world: Vec3,
    /// The camera's distance to its target, metres: depth shading is centred there.
    pub target_distance_m: f32,
    /// The view's background.
    pub background: Color32,
}

/// The renderer's state, shared between the app and egui's paint callbacks (which run on
/// the UI thread, during painting).
#[derive(Clone, Default)]
pub struct GlView {
    inner: Arc<Mutex<State>>,
}

#[derive(Default)]
enum State {
    /// Not created yet (created on the first paint, where the GL context is).
    #[default]
    Unborn,
    /// Ready.
    Ready(Box<Renderer>),
    /// Could not be created: why (shown in the view instead of the body).
    Failed(String),
    /// Destroyed at exit.
    Gone,
}

impl GlView {
    /// Why the renderer could not be created, once a paint tried.
    pub fn error(&self) -> Option<String> {
        match &*self.inner.lock().unwrap_or_else(|p| p.into_inner()) {
            State::Failed(e) => Some(e.clone()),
            _ => None,
        }
    }

    /// True once the renderer has been made (the view's background is then its clear).
    pub fn is_ready(&self) -> bool {
        matches!(
            &*self.inner.lock().unwrap_or_else(|p| p.into_inner()),
            State::Ready(_)
        )
    }

    /// An egui paint callback drawing `frame` into `rect`.
    pub fn callback(&self, rect: egui::Rect, frame: ViewFrame) -> egui::PaintCallback {
        let inner = Arc::clone(&self.inner);
        egui::PaintCallback {
            rect,
            callback: Arc::new(egui_glow::CallbackFn::new(move |info, painter| {
                let mut state = inner.lock().unwrap_or_else(|p| p.into_inner());
                if matches!(*state, State::Unborn) {
                    *state = match Renderer::new(painter.gl()) {
                        Ok(r) => State::Ready(Box::new(r)),
                        Err(e) => State::Failed(e),
                    };
                }
                if let State::Ready(r) = &mut *state {
                    r.paint(painter.gl(), &info, &frame);
                }
            })),
        }
    }

    /// Frees the GL objects (at exit, with the context still current).
    pub fn destroy(&self, gl: &glow::Context) {
        let mut state = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        if let State::Ready(r) = &*state {
            r.destroy(gl);
        }
        *state = State::Gone;
    }
}

/// Program and buffers.
struct Renderer {
    program: glow::Program,
    u_clip_from_world: Option<glow::UniformLocation>,
    u_eye: Option<glow::UniformLocation>,
    u_fog: Option<glow::UniformLocation>,
    u_background: Option<glow::UniformLocation>,
    vao: Option<glow::VertexArray>,
    vertices: glow::Buffer,
    indices: glow::Buffer,
    lines: glow::Buffer,
    uploaded: Option<u64>,
    triangle_indices: i32,
    line_vertices: i32,
    /// Reused for the vertex bytes of each upload.
    scratch: Vec<u8>,
}

fn shader_source(version: egui_glow::ShaderVersion, vertex: bool) -> String {
    let new = version.is_new_shader_interface();
    let mut s = String::from(version.version_declaration());
    if version.is_embedded() {
        s.push_str("precision highp float;\n");
    }
    let (attr, vary_out, vary_in) = if new {
        ("in", "out", "in")
    } else {
        ("attribute", "varying", "varying")
    };
    if vertex {
        s.push_str(&format!(
            "uniform mat4 u_clip_from_world;
{attr} vec3 a_pos;
{attr} vec3 a_normal;
{attr} vec4 a_colour;
{vary_out} vec3 v_pos;
{vary_out} vec3 v_normal;
{vary_out} vec4 v_colour;
void main() {{
    v_pos = a_pos;
    v_normal = a_normal;
    v_colour = a_colour;
    gl_Position = u_clip_from_world * vec4(a_pos, 1.0);
}}
"
        ));
    } else {
        let (out_decl, out_name) = if new {
            ("out vec4 f_colour;\n", "f_colour")
        } else {
            ("", "gl_FragColor")
        };
        s.push_str(&format!(
            "uniform vec3 u_eye;
uniform vec2 u_fog;
uniform vec3 u_background;
{vary_in} vec3 v_pos;
{vary_in} vec3 v_normal;
{vary_in} vec4 v_colour;
{out_decl}void main() {{
    float lit = step(0.25, dot(v_normal, v_normal));
    vec3 n = normalize(v_normal + vec3(0.0, 0.0, 1.0 - lit));
    vec3 to_eye = normalize(u_eye - v_pos);
    // A headlight a little above the camera: what faces the viewer is bright, the
    // silhouettes dark, so each limb reads as round and its outline stands out.
    vec3 to_light = normalize(u_eye + vec3(0.0, 0.0, 1.5) - v_pos);
    float diffuse = max(dot(n, to_light), 0.0);
    float rim = 1.0 - max(dot(n, to_eye), 0.0);
    float k = mix(1.0, 0.30 + 0.70 * diffuse - 0.15 * rim * rim, lit);
    vec3 c = v_colour.rgb * k;
    // Depth cue: what is far behind the target fades towards the background.
    float fog = clamp((length(u_eye - v_pos) - u_fog.x) / u_fog.y, 0.0, 0.55);
    {out_name} = vec4(mix(c, u_background, fog), 1.0);
}}
"
        ));
    }
    s
}

/// Compiles and links the program, attribute locations 0 (position), 1 (normal),
/// 2 (colour).
fn program(gl: &glow::Context) -> Result<glow::Program, String> {
    let version = egui_glow::ShaderVersion::get(gl);
    // SAFETY: plain GL calls on the current context (the paint callback runs with egui's
    // context current); every object created is deleted on the error paths.
    unsafe {
        let program = gl.create_program()?;
        let mut shaders = Vec::with_capacity(2);
        for (kind, vertex) in [(glow::VERTEX_SHADER, true), (glow::FRAGMENT_SHADER, false)] {
            let shader = gl.create_shader(kind)?;
            gl.shader_source(shader, &shader_source(version, vertex));
            gl.compile_shader(shader);
            if !gl.get_shader_compile_status(shader) {
                let log = gl.get_shader_info_log(shader);
                gl.delete_shader(shader);
                for s in shaders {
                    gl.delete_shader(s);
                }
                gl.delete_program(program);
                return Err(format!("3D view shader did not compile: {log}"));
            }
            gl.attach_shader(program, shader);
            shaders.push(shader);
        }
        for (i, name) in ["a_pos", "a_normal", "a_colour"].into_iter().enumerate() {
            gl.bind_attrib_location(program, i as u32, name);
        }
        gl.link_program(program);
        for s in shaders {
            gl.detach_shader(program, s);
            gl.delete_shader(s);
        }
        if !gl.get_program_link_status(program) {
            let log = gl.get_program_info_log(program);
            gl.delete_program(program);
            return Err(format!("3D view shader did not link: {log}"));
        }
        Ok(program)
    }
}

fn colour_vec(c: Color32) -> [f32; 3] {
    [c.r(), c.g(), c.b()].map(|x| f32::from(x) / 255.0)
}

fn push_vertex(out: &mut Vec<u8>, v: &SceneVertex) {
    for x in v.pos_in_world_m.to_array() {
        out.extend_from_slice(&x.to_ne_bytes());
    }
    for x in v.normal_in_world.to_array() {
        out.extend_from_slice(&x.to_ne_bytes());
    }
    out.extend_from_slice(&v.colour.to_array());
}

impl Renderer {
    fn new(gl: &glow::Context) -> Result<Self, String> {
        let program = program(gl)?;
        // SAFETY: as in `program`.
        unsafe {
            let uniform = |name: &str| gl.get_uniform_location(program, name);
            let vao = if gl.version().major >= 3 {
                Some(gl.create_vertex_array()?)
            } else {
                None
            };
            Ok(Self {
                u_clip_from_world: uniform("u_clip_from_world"),
                u_eye: uniform("u_eye"),
                u_fog: uniform("u_fog"),
                u_background: uniform("u_background"),
                program,
                vao,
                vertices: gl.create_buffer()?,
                indices: gl.create_buffer()?,
                lines: gl.create_buffer()?,
                uploaded: None,
                triangle_indices: 0,
                line_vertices: 0,
                scratch: Vec::new(),
            })
        }
    }

    fn destroy(&self, gl: &glow::Context) {
        // SAFETY: deletes objects this renderer created, on its context.
        unsafe {
            gl.delete_program(self.program);
            if let Some(vao) = self.vao {
                gl.delete_vertex_array(vao);
            }
            gl.delete_buffer(self.vertices);
            gl.delete_buffer(self.indices);
            gl.delete_buffer(self.lines);
        }
    }

    /// Uploads the scene's buffers when it is a new one.
    fn upload(&mut self, gl: &glow::Context, frame: &ViewFrame) {
        if self.uploaded == Some(frame.generation) {
            return;
        }
        let g = &frame.geometry;
        // SAFETY: buffers of this renderer; the data outlives the calls (GL copies it).
        unsafe {
            self.scratch.clear();
            for v in &g.vertices {
                push_vertex(&mut self.scratch, v);
            }
            gl.bind_buffer(glow::ARRAY_BUFFER, Some(self.vertices));
            gl.buffer_data_u8_slice(glow::ARRAY_BUFFER, &self.scratch, glow::DYNAMIC_DRAW);
            self.scratch.clear();
            for v in &g.lines {
                push_vertex(&mut self.scratch, v);
            }
            gl.bind_buffer(glow::ARRAY_BUFFER, Some(self.lines));
            gl.buffer_data_u8_slice(glow::ARRAY_BUFFER, &self.scratch, glow::DYNAMIC_DRAW);
            self.scratch.clear();
            for i in &g.triangles {
                self.scratch.extend_from_slice(&i.to_ne_bytes());
            }
            gl.bind_buffer(glow::ELEMENT_ARRAY_BUFFER, Some(self.indices));
            gl.buffer_data_u8_slice(
                glow::ELEMENT_ARRAY_BUFFER,
                &self.scratch,
                glow::DYNAMIC_DRAW,
            );
        }
        self.triangle_indices = i32::try_from(g.triangles.len()).unwrap_or(0);
        self.line_vertices = i32::try_from(g.lines.len()).unwrap_or(0);
        self.uploaded = Some(frame.generation);
    }

    fn paint(&mut self, gl: &glow::Context, info: &egui::PaintCallbackInfo, frame: &ViewFrame) {
        let vp = info.viewport_in_pixels();
        if vp.width_px <= 0 || vp.height_px <= 0 || self.triangle_count_overflows(frame) {
            return;
        }
        self.upload(gl, frame);
        let bg = colour_vec(frame.background);
        let m = frame.clip_from_world.to_cols_array();
        let fog_start = frame.target_distance_m + 0.3;
        // SAFETY: GL calls on the current context with objects of this renderer. egui has
        // set the viewport to the view and the scissor to its clip, and restores its own
        // state after the callback; the depth test is switched off again here.
        unsafe {
            gl.disable(glow::BLEND);
            gl.enable(glow::DEPTH_TEST);
            gl.depth_func(glow::LESS);
            gl.depth_mask(true);
            gl.clear_color(bg[0], bg[1], bg[2], 1.0);
            gl.clear_depth_f32(1.0);
            // Within the scissor: the view only.
            gl.clear(glow::COLOR_BUFFER_BIT | glow::DEPTH_BUFFER_BIT);

            gl.use_program(Some(self.program));
            gl.uniform_matrix_4_f32_slice(self.u_clip_from_world.as_ref(), false, &m);
            let e = frame.eye_in_world;
            gl.uniform_3_f32(self.u_eye.as_ref(), e.x, e.y, e.z);
            gl.uniform_2_f32(self.u_fog.as_ref(), fog_start, 4.0);
            gl.uniform_3_f32(self.u_background.as_ref(), bg[0], bg[1], bg[2]);
            if let Some(vao) = self.vao {
                gl.bind_vertex_array(Some(vao));
            }
            self.attributes(gl, self.vertices);
            gl.bind_buffer(glow::ELEMENT_ARRAY_BUFFER, Some(self.indices));
            gl.draw_elements(
                glow::TRIANGLES,
                self.triangle_indices,
                glow::UNSIGNED_INT,
                0,
            );
            self.attributes(gl, self.lines);
            gl.draw_arrays(glow::LINES, 0, self.line_vertices);
            for i in 0..3 {
                gl.disable_vertex_attrib_array(i);
            }
            if self.vao.is_some() {
                gl.bind_vertex_array(None);
            }
            gl.bind_buffer(glow::ARRAY_BUFFER, None);
            gl.bind_buffer(glow::ELEMENT_ARRAY_BUFFER, None);
            gl.disable(glow::DEPTH_TEST);
        }
    }

    /// A scene too large for GL's signed counts is not drawn (none is near that size).
    fn triangle_count_overflows(&self, frame: &ViewFrame) -> bool {
        i32::try_from(frame.geometry.triangles.len()).is_err()
            || i32::try_from(frame.geometry.lines.len()).is_err()
    }

    /// Points attributes 0–2 at `buffer`'s interleaved vertices.
    ///
    /// # Safety
    /// The GL context must be current and `buffer` one of this renderer's.
    unsafe fn attributes(&self, gl: &glow::Context, buffer: glow::Buffer) {
        // SAFETY: see the function's contract.
        unsafe {
            gl.bind_buffer(glow::ARRAY_BUFFER, Some(buffer));
            gl.vertex_attrib_pointer_f32(0, 3, glow::FLOAT, false, VERTEX_BYTES, 0);
            gl.vertex_attrib_pointer_f32(1, 3, glow::FLOAT, false, VERTEX_BYTES, 12);
            gl.vertex_attrib_pointer_f32(2, 4, glow::UNSIGNED_BYTE, true, VERTEX_BYTES, 24);
            for i in 0..3 {
                gl.enable_vertex_attrib_array(i);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shaders_declare_what_the_renderer_binds() {
        for version in [
            egui_glow::ShaderVersion::Gl120,
            egui_glow::ShaderVersion::Gl140,
            egui_glow::ShaderVersion::Es100,
            egui_glow::ShaderVersion::Es300,
        ] {
            let vs = shader_source(version, true);
            let fs = shader_source(version, false);
            assert!(vs.starts_with("#version"));
            for name in ["a_pos", "a_normal", "a_colour", "u_clip_from_world"] {
                assert!(vs.contains(name), "{version:?} {name}");
            }
            for name in ["u_eye", "u_fog", "u_background"] {
                assert!(fs.contains(name), "{version:?} {name}");
            }
            assert_eq!(
                fs.contains("gl_FragColor"),
                !version.is_new_shader_interface()
            );
        }
    }

    #[test]
    fn a_vertex_is_packed_in_its_stride() {
        let mut out = Vec::new();
        push_vertex(
            &mut out,
            &SceneVertex {
                pos_in_world_m: Vec3::new(1.0, 2.0, 3.0),
                normal_in_world: Vec3::Z,
                colour: Color32::from_rgb(1, 2, 3),
            },
        );
        assert_eq!(out.len(), VERTEX_BYTES as usize);
        assert_eq!(&out[24..], &[1, 2, 3, 255]);
        assert_eq!(f32::from_ne_bytes([out[8], out[9], out[10], out[11]]), 3.0);
    }
}
