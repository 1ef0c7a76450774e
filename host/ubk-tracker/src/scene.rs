//! The 3D view's geometry: the body as shaded capsules, the sensors as small boxes with
//! their axes, and a floor grid, turned into an egui mesh and line shapes.
//!
//! Drawn with egui's painter: the scene is a few thousand triangles, sorted back to front
//! (painter's algorithm) after back-face culling. No GPU callback is needed at this size.

use crate::camera::Projector;
use crate::session::BodyFrame;
use egui::epaint::{Mesh, Vertex, WHITE_UV};
use egui::{Color32, Shape, Stroke};
use glam::{Quat as GQuat, Vec3};
use std::sync::Arc;
use ubk_core::model::{BodyModel, Segment, Side};
use ubk_core::types::{Quat, Vec3 as DVec3};

/// Ring and arc counts of a capsule: enough to look round at tracker sizes.
const AROUND: usize = 14;
const CAP_RINGS: usize = 4;

/// Direction *towards* the light, view frame flavour: set from the camera each frame.
fn shade(base: Color32, normal: Vec3, to_light: Vec3) -> Color32 {
    let diffuse = normal.dot(to_light).max(0.0);
    let k = 0.35 + 0.65 * diffuse;
    let f = |c: u8| (f32::from(c) * k).clamp(0.0, 255.0) as u8;
    Color32::from_rgb(f(base.r()), f(base.g()), f(base.b()))
}

/// The colour of each body part.
pub fn segment_colour(segment: Segment) -> Color32 {
    match segment {
        Segment::Pelvis => Color32::from_rgb(120, 130, 200),
        Segment::Torso => Color32::from_rgb(90, 150, 220),
        Segment::UpperArmR => Color32::from_rgb(230, 120, 90),
        Segment::ForearmR => Color32::from_rgb(240, 170, 90),
        Segment::UpperArmL => Color32::from_rgb(110, 200, 120),
        Segment::ForearmL => Color32::from_rgb(170, 220, 110),
    }
}

fn v(p: &DVec3) -> Vec3 {
    Vec3::new(p.x as f32, p.y as f32, p.z as f32)
}

fn q(r: &Quat) -> GQuat {
    let c = r.quaternion();
    GQuat::from_xyzw(c.i as f32, c.j as f32, c.k as f32, c.w as f32).normalize()
}

/// A world-space triangle soup, sorted and projected at the end.
struct Soup {
    positions: Vec<Vec3>,
    colours: Vec<Color32>,
    normals: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
}

impl Soup {
    fn vertex(&mut self, p: Vec3, n: Vec3, c: Color32) -> u32 {
        self.positions.push(p);
        self.normals.push(n);
        self.colours.push(c);
        (self.positions.len() - 1) as u32
    }

    /// A capsule of `radius_m` from `a` to `b` (a sphere when they coincide).
    fn capsule(&mut self, a: Vec3, b: Vec3, radius_m: f32, colour: Color32) {
        let axis = b - a;
        let w = axis.normalize_or(Vec3::Z);
        let u = w.any_orthonormal_vector();
        let vv = w.cross(u);
        // Rings from the far pole of `a`'s hemisphere to the far pole of `b`'s.
        let mut rings: Vec<(Vec3, f32, f32)> = Vec::with_capacity(2 * CAP_RINGS + 2);
        for i in 0..=CAP_RINGS {
            let phi = -std::f32::consts::FRAC_PI_2 * (1.0 - i as f32 / CAP_RINGS as f32);
            rings.push((a, phi.cos(), phi.sin()));
        }
        for i in 0..=CAP_RINGS {
            let phi = std::f32::consts::FRAC_PI_2 * i as f32 / CAP_RINGS as f32;
            rings.push((b, phi.cos(), phi.sin()));
        }
        let first = self.positions.len() as u32;
        for (centre, c, s) in &rings {
            for k in 0..AROUND {
                let th = std::f32::consts::TAU * k as f32 / AROUND as f32;
                let n = (u * th.cos() + vv * th.sin()) * *c + w * *s;
                self.vertex(*centre + n * radius_m, n, colour);
            }
        }
        let ring = AROUND as u32;
        for r in 0..(rings.len() as u32 - 1) {
            for k in 0..ring {
                let k1 = (k + 1) % ring;
                let i00 = first + r * ring + k;
                let i01 = first + r * ring + k1;
                let i10 = first + (r + 1) * ring + k;
                let i11 = first + (r + 1) * ring + k1;
                self.triangles.push([i00, i01, i11]);
                self.triangles.push([i00, i11, i10]);
            }
        }
    }

    /// A box of half sizes `half_m` (sensor frame) at `centre`, oriented `world_from_sensor`.
    fn cuboid(&mut self, centre: Vec3, world_from_sensor: GQuat, half_m: Vec3, colour: Color32) {
        for axis in 0..3 {
            for sign in [-1.0f32, 1.0] {
                let mut n = Vec3::ZERO;
                n[axis] = sign;
                let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
                let mut corner = |s1: f32, s2: f32| {
                    let mut p = n * half_m;
                    p[a1] = s1 * half_m[a1];
                    p[a2] = s2 * half_m[a2];
                    self.vertex(
                        centre + world_from_sensor * p,
                        world_from_sensor * n,
                        colour,
                    )
                };
                let c0 = corner(-1.0, -1.0);
                let c1 = corner(1.0, -1.0);
                let c2 = corner(1.0, 1.0);
                let c3 = corner(-1.0, 1.0);
                self.triangles.push([c0, c1, c2]);
                self.triangles.push([c0, c2, c3]);
            }
        }
    }
}

/// What the 3D view draws for one frame.
pub struct Scene {
    /// The shaded, depth-sorted triangles.
    pub mesh: Mesh,
    /// Floor grid lines (draw first) and sensor axes (draw last).
    pub grid: Vec<Shape>,
    /// The sensors' axes, x red, y green, z blue.
    pub axes: Vec<Shape>,
}

/// Everything a [`Scene`] is built from: equal inputs give an equal scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneInputs {
    /// The solved frame drawn.
    pub frame: BodyFrame,
    /// The model (sensor mounts).
    pub model: BodyModel,
    /// The camera.
    pub camera: crate::camera::OrbitCamera,
    /// The view rectangle, points.
    pub rect: egui::Rect,
    /// The floor's height, world frame, metres.
    pub floor_z_m: f32,
}

/// The last scene built and what it was built from: a repaint with nothing moved (a paused
/// replay, hovering the plots) reuses it instead of rebuilding and re-sorting the mesh.
#[derive(Default)]
pub struct SceneCache {
    built: Option<Built>,
}

/// A cached scene: its inputs, and its mesh shared with the painter.
struct Built {
    inputs: SceneInputs,
    mesh: Arc<Mesh>,
    grid: Vec<Shape>,
    axes: Vec<Shape>,
}

impl SceneCache {
    /// The mesh, the grid and the axes for `inputs`, built only when they changed.
    pub fn get(&mut self, inputs: &SceneInputs) -> (Arc<Mesh>, &[Shape], &[Shape]) {
        let built = match self.built.take() {
            Some(b) if b.inputs == *inputs => b,
            _ => {
                let proj = inputs.camera.projector(inputs.rect);
                let scene = build_scene(&inputs.frame, &inputs.model, &proj, inputs.floor_z_m);
                Built {
                    inputs: *inputs,
                    mesh: Arc::new(scene.mesh),
                    grid: scene.grid,
                    axes: scene.axes,
                }
            }
        };
        let built = self.built.insert(built);
        (Arc::clone(&built.mesh), &built.grid, &built.axes)
    }
}

/// Builds the scene for `frame` with `model` (for the sensor mounts) seen through `proj`.
/// `floor_z_m` is the floor's height in the world frame (the pelvis origin is at 0).
pub fn build_scene(
    frame: &BodyFrame,
    model: &BodyModel,
    proj: &Projector,
    floor_z_m: f32,
) -> Scene {
    let pose = &frame.pose;
    let mut soup = Soup {
        positions: Vec::with_capacity(4096),
        colours: Vec::with_capacity(4096),
        normals: Vec::with_capacity(4096),
        triangles: Vec::with_capacity(8192),
    };
    let waist = v(&pose.waist_in_world_m);
    let neck = v(&pose.neck_in_world_m);
    let head_top = v(&pose.head_top_in_world_m);
    let hips = [
        v(&pose.hip_in_world_m[Side::Right]),
        v(&pose.hip_in_world_m[Side::Left]),
    ];
    let pelvis_c = segment_colour(Segment::Pelvis);
    let torso_c = segment_colour(Segment::Torso);
    soup.capsule(hips[0], hips[1], 0.075, pelvis_c);
    soup.capsule(0.5 * (hips[0] + hips[1]), waist, 0.085, pelvis_c);
    soup.capsule(waist, neck - (neck - waist) * 0.1, 0.11, torso_c);
    let shoulders = [
        v(&pose.shoulder_in_world_m[Side::Right]),
        v(&pose.shoulder_in_world_m[Side::Left]),
    ];
    soup.capsule(shoulders[0], shoulders[1], 0.055, torso_c);
    let head_len = (head_top - neck).length();
    let head_dir = (head_top - neck).normalize_or(Vec3::Z);
    let head_r = (0.28 * head_len).clamp(0.04, 0.15);
    soup.capsule(
        neck + head_dir * (0.45 * head_len),
        head_top - head_dir * head_r,
        head_r,
        Color32::from_rgb(225, 200, 175),
    );
    soup.capsule(
        neck,
        neck + head_dir * (0.4 * head_len),
        0.045,
        Color32::from_rgb(225, 200, 175),
    );
    for side in Side::ALL {
        let s = v(&pose.shoulder_in_world_m[side]);
        let e = v(&pose.elbow_in_world_m[side]);
        let w = v(&pose.wrist_in_world_m[side]);
        let h = v(&pose.hand_tip_in_world_m[side]);
        soup.capsule(s, e, 0.045, segment_colour(side.upper_arm()));
        soup.capsule(e, w, 0.037, segment_colour(side.forearm()));
        soup.capsule(w, h, 0.028, Color32::from_rgb(225, 200, 175));
    }

    // Sensors: a box on each segment, pushed out along the segment's anterior axis.
    let mut axes = Vec::with_capacity(18);
    let world_from_sensor = pose.world_from_sensor(model);
    for segment in Segment::ALL {
        let (a, b, r) = match segment {
            Segment::Pelvis => (0.5 * (hips[0] + hips[1]), waist, 0.085),
            Segment::Torso => (waist, neck, 0.11),
            Segment::UpperArmR => (shoulders[0], v(&pose.elbow_in_world_m[Side::Right]), 0.045),
            Segment::ForearmR => (
                v(&pose.elbow_in_world_m[Side::Right]),
                v(&pose.wrist_in_world_m[Side::Right]),
                0.037,
            ),
            Segment::UpperArmL => (shoulders[1], v(&pose.elbow_in_world_m[Side::Left]), 0.045),
            Segment::ForearmL => (
                v(&pose.elbow_in_world_m[Side::Left]),
                v(&pose.wrist_in_world_m[Side::Left]),
                0.037,
            ),
        };
        let world_from_segment = q(&pose.world_from_segment[segment]);
        let out = world_from_segment * Vec3::X;
        let centre = 0.5 * (a + b) + out * (r + 0.012);
        let wfs = q(&world_from_sensor[segment]);
        let colour = if frame.gaps[segment] {
            Color32::from_rgb(200, 60, 60)
        } else {
            Color32::from_rgb(60, 60, 70)
        };
        soup.cuboid(centre, wfs, Vec3::new(0.025, 0.018, 0.008), colour);
        for (axis, c) in [
            (Vec3::X, Color32::from_rgb(230, 50, 50)),
            (Vec3::Y, Color32::from_rgb(50, 200, 50)),
            (Vec3::Z, Color32::from_rgb(60, 110, 240)),
        ] {
            if let (Some(p0), Some(p1)) = (
                proj.project(centre),
                proj.project(centre + wfs * axis * 0.07),
            ) {
                axes.push(Shape::line_segment([p0.pos, p1.pos], Stroke::new(2.0, c)));
            }
        }
    }

    Scene {
        mesh: project_soup(&soup, proj),
        grid: floor_grid(proj, floor_z_m),
        axes,
    }
}

/// Culls back faces, sorts the rest back to front and projects them into a mesh.
fn project_soup(soup: &Soup, proj: &Projector) -> Mesh {
    let eye = proj.eye_in_world;
    // A headlight a little above and to the left of the camera.
    let projected: Vec<_> = soup.positions.iter().map(|p| proj.project(*p)).collect();
    let mut visible: Vec<(f32, [u32; 3])> = Vec::with_capacity(soup.triangles.len() / 2 + 1);
    for t in &soup.triangles {
        let [a, b, c] = t.map(|i| i as usize);
        let (Some(pa), Some(pb), Some(pc)) = (projected[a], projected[b], projected[c]) else {
            continue;
        };
        let centre = (soup.positions[a] + soup.positions[b] + soup.positions[c]) / 3.0;
        let n =
            (soup.positions[b] - soup.positions[a]).cross(soup.positions[c] - soup.positions[a]);
        if n.dot(eye - centre) <= 0.0 {
            continue;
        }
        visible.push(((pa.depth_m + pb.depth_m + pc.depth_m) / 3.0, *t));
    }
    visible.sort_unstable_by(|x, y| y.0.total_cmp(&x.0));
    let to_light = |p: Vec3| (eye + Vec3::new(0.0, 0.0, 1.5) - p).normalize_or(Vec3::Z);
    let mut mesh = Mesh::default();
    mesh.reserve_triangles(visible.len());
    mesh.reserve_vertices(visible.len() * 3);
    for (_, t) in visible {
        for i in t {
            let i = i as usize;
            let Some(p) = projected[i] else { continue };
            let colour = shade(
                soup.colours[i],
                soup.normals[i],
                to_light(soup.positions[i]),
            );
            mesh.indices.push(mesh.vertices.len() as u32);
            mesh.vertices.push(Vertex {
                pos: p.pos,
                uv: WHITE_UV,
                color: colour,
            });
        }
    }
    mesh
}

/// A 4 m × 4 m floor grid, 25 cm pitch, at `floor_z_m`.
fn floor_grid(proj: &Projector, floor_z_m: f32) -> Vec<Shape> {
    let mut shapes = Vec::with_capacity(34);
    let n = 8;
    let step = 0.25;
    for i in -n..=n {
        let c = i as f32 * step;
        let major = i % 4 == 0;
        let stroke = Stroke::new(
            if major { 1.2 } else { 0.6 },
            if major {
                Color32::from_gray(110)
            } else {
                Color32::from_gray(75)
            },
        );
        let ext = n as f32 * step;
        for (a, b) in [
            (Vec3::new(c, -ext, floor_z_m), Vec3::new(c, ext, floor_z_m)),
            (Vec3::new(-ext, c, floor_z_m), Vec3::new(ext, c, floor_z_m)),
        ] {
            if let (Some(pa), Some(pb)) = (proj.project(a), proj.project(b)) {
                shapes.push(Shape::line_segment([pa.pos, pb.pos], stroke));
            }
        }
    }
    shapes
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::OrbitCamera;
    use egui::{Pos2, Rect};
    use ubk_core::kinematics::{self, JointVariables};
    use ubk_core::model::SegmentMap;

    fn frame(model: &BodyModel) -> BodyFrame {
        BodyFrame {
            t_secs: 0.0,
            joints: JointVariables::ZERO,
            pose: kinematics::forward(model, &Quat::identity(), &JointVariables::ZERO),
            residual_rad: SegmentMap::splat(0.0),
            gaps: SegmentMap::splat(false),
            mag_disturbed: SegmentMap::splat(false),
            quality: Default::default(),
        }
    }

    #[test]
    fn the_body_fills_the_middle_of_the_view() {
        let model = BodyModel::from_height(1.75).unwrap();
        let rect = Rect::from_min_size(Pos2::ZERO, egui::vec2(800.0, 600.0));
        let proj = OrbitCamera::default().projector(rect);
        let scene = build_scene(&frame(&model), &model, &proj, -0.9);
        assert!(scene.mesh.indices.len() > 1000);
        assert_eq!(scene.mesh.indices.len() % 3, 0);
        let inside = scene
            .mesh
            .vertices
            .iter()
            .filter(|v| rect.contains(v.pos))
            .count();
        assert!(inside * 10 > scene.mesh.vertices.len() * 9, "{inside}");
        assert_eq!(scene.axes.len(), 18);
        assert!(!scene.grid.is_empty());
    }

    #[test]
    fn the_cache_rebuilds_only_when_something_moved() {
        let model = BodyModel::from_height(1.75).unwrap();
        let mut inputs = SceneInputs {
            frame: frame(&model),
            model,
            camera: OrbitCamera::default(),
            rect: Rect::from_min_size(Pos2::ZERO, egui::vec2(800.0, 600.0)),
            floor_z_m: -0.9,
        };
        let mut cache = SceneCache::default();
        let first = cache.get(&inputs).0;
        assert!(Arc::ptr_eq(&first, &cache.get(&inputs).0), "reused");
        inputs.camera.orbit(30.0, 0.0);
        let moved = cache.get(&inputs).0;
        assert!(!Arc::ptr_eq(&first, &moved), "rebuilt for a new camera");
        assert_ne!(first.vertices[0].pos, moved.vertices[0].pos);
    }

    #[test]
    fn back_faces_are_culled() {
        let rect = Rect::from_min_size(Pos2::ZERO, egui::vec2(800.0, 600.0));
        let proj = OrbitCamera::default().projector(rect);
        let mut soup = Soup {
            positions: vec![],
            colours: vec![],
            normals: vec![],
            triangles: vec![],
        };
        soup.capsule(Vec3::ZERO, Vec3::Z, 0.1, Color32::WHITE);
        let total = soup.triangles.len();
        let mesh = project_soup(&soup, &proj);
        // Roughly half the faces of a closed surface face away.
        assert!(mesh.indices.len() / 3 < total * 2 / 3);
        assert!(mesh.indices.len() / 3 > total / 3);
    }
}
