//! The 3D view's geometry, in the world frame: the body as capsules, the sensors as small
//! boxes with their axes as thin sticks, and a floor grid as lines.
//!
//! Nothing here is projected or sorted: [`crate::render3d`] draws it with a depth buffer,
//! so limbs occlude each other per pixel, also where capsules interpenetrate (a shoulder in
//! the trunk), which no back-to-front order of whole triangles can get right.

use crate::session::BodyFrame;
use egui::Color32;
use glam::{Quat as GQuat, Vec3};
use std::ops::Range;
use std::sync::Arc;
use ubk_core::model::{BodyModel, Segment, Side};
use ubk_core::types::{Quat, Vec3 as DVec3};

/// Ring and arc counts of a capsule: enough to look round at tracker sizes.
const AROUND: usize = 18;
const CAP_RINGS: usize = 5;

/// Skin, for the head, neck and hands.
const SKIN: Color32 = Color32::from_rgb(225, 200, 175);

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

/// One vertex of the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneVertex {
    /// Position, world frame, metres.
    pub pos_in_world_m: Vec3,
    /// Unit outward normal, world frame; zero for lines (drawn unlit).
    pub normal_in_world: Vec3,
    /// Base colour (sRGB, as egui's).
    pub colour: Color32,
}

/// What a run of triangles is, for tests and for reading the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// A body segment's capsule (the pelvis and torso have two).
    Segment(Segment),
    /// The head and neck.
    Head,
    /// A hand.
    Hand(Side),
    /// The sensor box on a segment.
    Sensor(Segment),
    /// One of a sensor's axes (0 = x, 1 = y, 2 = z).
    SensorAxis(Segment, usize),
}

/// The scene of one body frame, world frame: equal inputs give an equal scene.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneGeometry {
    /// Vertices of [`Self::triangles`].
    pub vertices: Vec<SceneVertex>,
    /// Triangle list, three indices into [`Self::vertices`] each.
    pub triangles: Vec<u32>,
    /// Which triangles (a range of triangle numbers, not of indices) are which part.
    pub parts: Vec<(Part, Range<usize>)>,
    /// Line list (pairs of vertices): the floor grid.
    pub lines: Vec<SceneVertex>,
}

impl SceneGeometry {
    fn vertex(&mut self, p: Vec3, n: Vec3, c: Color32) -> u32 {
        self.vertices.push(SceneVertex {
            pos_in_world_m: p,
            normal_in_world: n,
            colour: c,
        });
        (self.vertices.len() - 1) as u32
    }

    fn triangle_count(&self) -> usize {
        self.triangles.len() / 3
    }

    /// Records that the triangles added since `first` are `part`.
    fn mark(&mut self, part: Part, first: usize) {
        let end = self.triangle_count();
        if end > first {
            self.parts.push((part, first..end));
        }
    }

    /// A capsule of `radius_m` from `a` to `b` (a sphere when they coincide). Nothing is
    /// added when an end is not finite (a pose from a diverged solve draws no NaN).
    fn capsule(&mut self, part: Part, a: Vec3, b: Vec3, radius_m: f32, colour: Color32) {
        if !(a.is_finite() && b.is_finite() && radius_m.is_finite()) {
            return;
        }
        let first_triangle = self.triangle_count();
        let axis = b - a;
        let w = axis.normalize_or(Vec3::Z);
        let u = w.any_orthonormal_vector();
        let vv = w.cross(u);
        // Rings from the far pole of `a`'s hemisphere to the far pole of `b`'s.
        let ring = |i: usize| -> (Vec3, f32, f32) {
            let half = std::f32::consts::FRAC_PI_2;
            if i <= CAP_RINGS {
                let phi = -half * (1.0 - i as f32 / CAP_RINGS as f32);
                (a, phi.cos(), phi.sin())
            } else {
                let phi = half * (i - CAP_RINGS - 1) as f32 / CAP_RINGS as f32;
                (b, phi.cos(), phi.sin())
            }
        };
        let rings = 2 * CAP_RINGS + 2;
        let first = self.vertices.len() as u32;
        for i in 0..rings {
            let (centre, c, s) = ring(i);
            for k in 0..AROUND {
                let th = std::f32::consts::TAU * k as f32 / AROUND as f32;
                let n = (u * th.cos() + vv * th.sin()) * c + w * s;
                self.vertex(centre + n * radius_m, n, colour);
            }
        }
        let around = AROUND as u32;
        for r in 0..(rings as u32 - 1) {
            for k in 0..around {
                let k1 = (k + 1) % around;
                let i00 = first + r * around + k;
                let i01 = first + r * around + k1;
                let i10 = first + (r + 1) * around + k;
                let i11 = first + (r + 1) * around + k1;
                self.triangles
                    .extend_from_slice(&[i00, i01, i11, i00, i11, i10]);
            }
        }
        self.mark(part, first_triangle);
    }

    /// A box of half sizes `half_m` (box frame) at `centre`, oriented `world_from_box`.
    fn cuboid(
        &mut self,
        part: Part,
        centre: Vec3,
        world_from_box: GQuat,
        half_m: Vec3,
        colour: Color32,
    ) {
        if !(centre.is_finite() && world_from_box.is_finite()) {
            return;
        }
        let first_triangle = self.triangle_count();
        for axis in 0..3 {
            for sign in [-1.0f32, 1.0] {
                let mut n = Vec3::ZERO;
                n[axis] = sign;
                let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
                let mut corner = |s1: f32, s2: f32| {
                    let mut p = n * half_m;
                    p[a1] = s1 * half_m[a1];
                    p[a2] = s2 * half_m[a2];
                    self.vertex(centre + world_from_box * p, world_from_box * n, colour)
                };
                let c0 = corner(-1.0, -1.0);
                let c1 = corner(1.0, -1.0);
                let c2 = corner(1.0, 1.0);
                let c3 = corner(-1.0, 1.0);
                self.triangles.extend_from_slice(&[c0, c1, c2, c0, c2, c3]);
            }
        }
        self.mark(part, first_triangle);
    }

    /// The parts whose triangles include triangle number `t`.
    pub fn part_of_triangle(&self, t: usize) -> Option<Part> {
        self.parts
            .iter()
            .find(|(_, r)| r.contains(&t))
            .map(|(p, _)| *p)
    }
}

/// The segment a board is strapped to, as capsule ends and radius.
fn segment_capsule(segment: Segment, j: &Joints) -> (Vec3, Vec3, f32) {
    match segment {
        Segment::Pelvis => (j.hip_centre, j.waist, 0.085),
        Segment::Torso => (j.waist, j.neck, 0.11),
        Segment::UpperArmR => (j.shoulder[0], j.elbow[0], 0.045),
        Segment::ForearmR => (j.elbow[0], j.wrist[0], 0.037),
        Segment::UpperArmL => (j.shoulder[1], j.elbow[1], 0.045),
        Segment::ForearmL => (j.elbow[1], j.wrist[1], 0.037),
    }
}

/// The joint centres drawn, world frame, right side first.
struct Joints {
    hips: [Vec3; 2],
    hip_centre: Vec3,
    waist: Vec3,
    neck: Vec3,
    head_top: Vec3,
    shoulder: [Vec3; 2],
    elbow: [Vec3; 2],
    wrist: [Vec3; 2],
    hand_tip: [Vec3; 2],
}

/// Builds the scene of `frame` with `model` (for the sensor mounts). `floor_z_m` is the
/// floor's height in the world frame (the pelvis origin is at 0).
pub fn build_scene(frame: &BodyFrame, model: &BodyModel, floor_z_m: f32) -> SceneGeometry {
    let mut g = SceneGeometry {
        vertices: Vec::with_capacity(8192),
        triangles: Vec::with_capacity(3 * 8192),
        parts: Vec::with_capacity(48),
        lines: Vec::with_capacity(72),
    };
    build_scene_into(&mut g, frame, model, floor_z_m);
    g
}

/// [`build_scene`] into `g`, whose contents are replaced and whose buffers are reused (a
/// new scene 200 times a second would otherwise map and unmap a few hundred kB each time).
pub fn build_scene_into(
    g: &mut SceneGeometry,
    frame: &BodyFrame,
    model: &BodyModel,
    floor_z_m: f32,
) {
    g.vertices.clear();
    g.triangles.clear();
    g.parts.clear();
    g.lines.clear();
    let pose = &frame.pose;
    let sides = |f: &dyn Fn(Side) -> Vec3| [f(Side::Right), f(Side::Left)];
    let hips = sides(&|s| v(&pose.hip_in_world_m[s]));
    let j = Joints {
        hips,
        hip_centre: 0.5 * (hips[0] + hips[1]),
        waist: v(&pose.waist_in_world_m),
        neck: v(&pose.neck_in_world_m),
        head_top: v(&pose.head_top_in_world_m),
        shoulder: sides(&|s| v(&pose.shoulder_in_world_m[s])),
        elbow: sides(&|s| v(&pose.elbow_in_world_m[s])),
        wrist: sides(&|s| v(&pose.wrist_in_world_m[s])),
        hand_tip: sides(&|s| v(&pose.hand_tip_in_world_m[s])),
    };
    let pelvis_c = segment_colour(Segment::Pelvis);
    let torso_c = segment_colour(Segment::Torso);
    let pelvis = Part::Segment(Segment::Pelvis);
    let torso = Part::Segment(Segment::Torso);
    g.capsule(pelvis, j.hips[0], j.hips[1], 0.075, pelvis_c);
    g.capsule(pelvis, j.hip_centre, j.waist, 0.085, pelvis_c);
    g.capsule(
        torso,
        j.waist,
        j.neck - (j.neck - j.waist) * 0.1,
        0.11,
        torso_c,
    );
    g.capsule(torso, j.shoulder[0], j.shoulder[1], 0.055, torso_c);
    let head_len = (j.head_top - j.neck).length();
    let head_dir = (j.head_top - j.neck).normalize_or(Vec3::Z);
    let head_r = (0.28 * head_len).clamp(0.04, 0.15);
    g.capsule(
        Part::Head,
        j.neck + head_dir * (0.45 * head_len),
        j.head_top - head_dir * head_r,
        head_r,
        SKIN,
    );
    g.capsule(
        Part::Head,
        j.neck,
        j.neck + head_dir * (0.4 * head_len),
        0.045,
        SKIN,
    );
    for (i, side) in Side::ALL.into_iter().enumerate() {
        for segment in [side.upper_arm(), side.forearm()] {
            let (a, b, r) = segment_capsule(segment, &j);
            g.capsule(Part::Segment(segment), a, b, r, segment_colour(segment));
        }
        g.capsule(Part::Hand(side), j.wrist[i], j.hand_tip[i], 0.028, SKIN);
    }

    // Sensors: a box on each segment, pushed out along the segment's anterior axis, with
    // its x, y, z axes as thin red, green, blue sticks.
    let world_from_sensor = pose.world_from_sensor(model);
    for segment in Segment::ALL {
        let (a, b, r) = segment_capsule(segment, &j);
        let world_from_segment = q(&pose.world_from_segment[segment]);
        let out = world_from_segment * Vec3::X;
        let centre = 0.5 * (a + b) + out * (r + 0.012);
        let wfs = q(&world_from_sensor[segment]);
        let colour = if frame.gaps[segment] {
            Color32::from_rgb(200, 60, 60)
        } else {
            Color32::from_rgb(60, 60, 70)
        };
        g.cuboid(
            Part::Sensor(segment),
            centre,
            wfs,
            Vec3::new(0.025, 0.018, 0.008),
            colour,
        );
        for (axis, c) in [
            Color32::from_rgb(230, 50, 50),
            Color32::from_rgb(50, 200, 50),
            Color32::from_rgb(60, 110, 240),
        ]
        .into_iter()
        .enumerate()
        {
            let mut dir = Vec3::ZERO;
            dir[axis] = 1.0;
            let mut half = Vec3::splat(0.004);
            half[axis] = 0.035;
            g.cuboid(
                Part::SensorAxis(segment, axis),
                centre + wfs * dir * 0.035,
                wfs,
                half,
                c,
            );
        }
    }
    floor_grid(&mut g.lines, floor_z_m);
}

/// A 4 m × 4 m floor grid, 25 cm pitch, at `floor_z_m`; every metre a brighter line.
fn floor_grid(lines: &mut Vec<SceneVertex>, floor_z_m: f32) {
    if !floor_z_m.is_finite() {
        return;
    }
    let n = 8;
    let step = 0.25;
    let ext = n as f32 * step;
    for i in -n..=n {
        let c = i as f32 * step;
        let colour = if i % 4 == 0 {
            Color32::from_gray(110)
        } else {
            Color32::from_gray(70)
        };
        for p in [
            Vec3::new(c, -ext, floor_z_m),
            Vec3::new(c, ext, floor_z_m),
            Vec3::new(-ext, c, floor_z_m),
            Vec3::new(ext, c, floor_z_m),
        ] {
            lines.push(SceneVertex {
                pos_in_world_m: p,
                normal_in_world: Vec3::ZERO,
                colour,
            });
        }
    }
}

/// Everything a [`SceneGeometry`] is built from: equal inputs give an equal scene. The
/// camera is not among them: orbiting changes only the matrix the renderer is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneInputs {
    /// The solved frame drawn.
    pub frame: BodyFrame,
    /// The model (sensor mounts).
    pub model: BodyModel,
    /// The floor's height, world frame, metres.
    pub floor_z_m: f32,
}

/// The last scene built and what it was built from: a repaint with nothing new (orbiting,
/// a paused replay, hovering the plots) reuses it instead of rebuilding it, and the renderer
/// uploads it only when its generation changed.
#[derive(Default)]
pub struct SceneCache {
    built: Option<(SceneInputs, Arc<SceneGeometry>)>,
    generation: u64,
}

impl SceneCache {
    /// The scene for `inputs`, built only when they changed, and its generation (a number
    /// that changes whenever a new scene is built).
    pub fn get(&mut self, inputs: &SceneInputs) -> (Arc<SceneGeometry>, u64) {
        match &self.built {
            Some((i, g)) if i == inputs => (Arc::clone(g), self.generation),
            _ => {
                // The last scene's buffers, when the renderer no longer holds it (it is
                // shared only while a frame is painted).
                let mut g = match self.built.take().map(|(_, g)| Arc::try_unwrap(g)) {
                    Some(Ok(g)) => g,
                    _ => SceneGeometry::default(),
                };
                build_scene_into(&mut g, &inputs.frame, &inputs.model, inputs.floor_z_m);
                let g = Arc::new(g);
                self.generation += 1;
                self.built = Some((*inputs, Arc::clone(&g)));
                (g, self.generation)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{OrbitCamera, ViewPreset};
    use egui::{Pos2, Rect};
    use glam::Mat4;
    use ubk_core::kinematics::JointVariables;

    fn frame_with(model: &BodyModel, joints: JointVariables) -> BodyFrame {
        BodyFrame::exact(0.0, model, &Quat::identity(), &joints)
    }

    fn frame(model: &BodyModel) -> BodyFrame {
        frame_with(model, JointVariables::ZERO)
    }

    /// What the GL renderer shows at each pixel (the CPU reference rasteriser).
    fn rasterise(
        g: &SceneGeometry,
        clip_from_world: Mat4,
        w: usize,
        h: usize,
    ) -> Vec<Option<Part>> {
        crate::raster::rasterise(
            g,
            clip_from_world,
            w,
            h,
            crate::raster::Order::DepthBuffer,
            |_| true,
        )
        .parts
    }

    #[test]
    fn the_body_fills_the_middle_of_the_view() {
        let model = BodyModel::from_height(1.75).unwrap();
        let g = build_scene(&frame(&model), &model, -0.9);
        assert!(g.triangles.len() > 3000);
        assert_eq!(g.triangles.len() % 3, 0);
        assert!(g.triangles.iter().all(|i| (*i as usize) < g.vertices.len()));
        let rect = Rect::from_min_size(Pos2::ZERO, egui::vec2(800.0, 600.0));
        let proj = OrbitCamera::default().projector(rect);
        let inside = g
            .vertices
            .iter()
            .filter(|v| {
                proj.project(v.pos_in_world_m)
                    .is_some_and(|p| rect.contains(p.pos))
            })
            .count();
        assert!(inside * 10 > g.vertices.len() * 9, "{inside}");
        let axes = g
            .parts
            .iter()
            .filter(|(p, _)| matches!(p, Part::SensorAxis(..)))
            .count();
        assert_eq!(axes, 18);
        assert_eq!(g.lines.len(), 4 * 17);
    }

    /// Seen from behind, with the right arm raised forward (in front of the trunk for a
    /// viewer in front, so behind it from here), the trunk hides the arm where they overlap
    /// on screen, and the arm still shows beyond the trunk's outline.
    #[test]
    fn the_trunk_hides_an_arm_behind_it() {
        let model = BodyModel::from_height(1.75).unwrap();
        // A front view from behind: the subject faces +x, so the camera at yaw π is behind.
        let mut cam = OrbitCamera::default();
        cam.apply_preset(ViewPreset::Front);
        cam.yaw_rad = std::f32::consts::PI;
        let mut found_pose = None;
        // The right upper arm forward and across the chest: elevation 90° in the sagittal
        // plane, found by trying the joint variables (their sign conventions are the core's).
        for sign in [1.0, -1.0] {
            for k in 0..3 {
                let mut j = JointVariables::ZERO;
                j.shoulder.right[k] = sign * std::f64::consts::FRAC_PI_2;
                let f = frame_with(&model, j);
                let e = f.pose.elbow_in_world_m.right;
                let s = f.pose.shoulder_in_world_m.right;
                if e.x - s.x > 0.2 {
                    found_pose = Some(f);
                }
            }
        }
        let f = found_pose.expect("a joint variable raises the right arm forward");
        let g = build_scene(&f, &model, -0.9);
        let (w, h) = (160, 120);
        let clip = cam.clip_from_world(w as f32 / h as f32);
        let img = rasterise(&g, clip, w, h);
        let pixel = |p: &DVec3| {
            let n = clip.project_point3(v(p));
            let x = ((n.x + 1.0) * 0.5 * w as f32) as usize;
            let y = ((1.0 - n.y) * 0.5 * h as f32) as usize;
            img[y.min(h - 1) * w + x.min(w - 1)]
        };
        // The elbow is straight in front of the right shoulder: from behind, the shoulder
        // and trunk cover it.
        let at_elbow = pixel(&f.pose.elbow_in_world_m.right);
        assert!(
            matches!(at_elbow, Some(Part::Segment(Segment::Torso))),
            "at the elbow, behind the trunk: {at_elbow:?}"
        );
        let arm_pixels = img
            .iter()
            .filter(|p| matches!(p, Some(Part::Segment(Segment::UpperArmR))))
            .count();
        let torso_pixels = img
            .iter()
            .filter(|p| matches!(p, Some(Part::Segment(Segment::Torso))))
            .count();
        assert!(torso_pixels > 200, "{torso_pixels}");
        // From the front, the same arm covers the trunk instead.
        cam.yaw_rad = 0.0;
        let clip_front = cam.clip_from_world(w as f32 / h as f32);
        let front = rasterise(&g, clip_front, w, h);
        let n = clip_front.project_point3(v(&f.pose.elbow_in_world_m.right));
        let (x, y) = (
            ((n.x + 1.0) * 0.5 * w as f32) as usize,
            ((1.0 - n.y) * 0.5 * h as f32) as usize,
        );
        let front_at_elbow = front[y.min(h - 1) * w + x.min(w - 1)];
        assert!(
            matches!(
                front_at_elbow,
                Some(
                    Part::Segment(Segment::UpperArmR | Segment::ForearmR)
                        | Part::Hand(Side::Right)
                        | Part::Sensor(_)
                        | Part::SensorAxis(..)
                )
            ),
            "from the front the arm is in front: {front_at_elbow:?}"
        );
        let front_arm = front
            .iter()
            .filter(|p| matches!(p, Some(Part::Segment(Segment::UpperArmR))))
            .count();
        assert!(front_arm > arm_pixels, "{front_arm} {arm_pixels}");
    }

    #[test]
    fn a_nan_or_degenerate_pose_draws_nothing_not_finite() {
        let model = BodyModel::from_height(1.75).unwrap();
        let mut f = frame(&model);
        f.pose.elbow_in_world_m.right = DVec3::new(f64::NAN, 0.0, 0.0);
        f.pose.world_from_segment[Segment::Torso] =
            Quat::from_axis_angle(&DVec3::x_axis(), f64::NAN);
        // A degenerate one too: every joint at one point.
        let mut squashed = frame(&model);
        let p = squashed.pose.waist_in_world_m;
        squashed.pose.neck_in_world_m = p;
        squashed.pose.head_top_in_world_m = p;
        squashed.pose.shoulder_in_world_m = ubk_core::model::Sides { right: p, left: p };
        for (g, floor) in [
            (build_scene(&f, &model, -0.9), -0.9),
            (build_scene(&squashed, &model, f32::NAN), f32::NAN),
        ] {
            assert!(!g.triangles.is_empty());
            assert!(
                g.vertices
                    .iter()
                    .all(|v| v.pos_in_world_m.is_finite() && v.normal_in_world.is_finite()),
                "floor {floor}"
            );
            assert!(g.triangles.iter().all(|i| (*i as usize) < g.vertices.len()));
        }
    }

    #[test]
    fn the_cache_rebuilds_only_when_the_body_moved() {
        let model = BodyModel::from_height(1.75).unwrap();
        let mut inputs = SceneInputs {
            frame: frame(&model),
            model,
            floor_z_m: -0.9,
        };
        let mut cache = SceneCache::default();
        let (first, gen1) = cache.get(&inputs);
        let (again, gen2) = cache.get(&inputs);
        assert!(Arc::ptr_eq(&first, &again) && gen1 == gen2, "reused");
        inputs.frame.t_secs = 1.0;
        inputs.frame.pose.elbow_in_world_m.right.x += 0.1;
        let first_copy = (*first).clone();
        drop((first, again));
        let (moved, gen3) = cache.get(&inputs);
        assert!(gen3 != gen1, "rebuilt");
        assert_ne!(*moved, first_copy);
        assert_eq!(
            *moved,
            build_scene(&inputs.frame, &inputs.model, inputs.floor_z_m),
            "a scene built into reused buffers is the scene built afresh"
        );
    }
}
