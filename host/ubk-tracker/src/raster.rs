//! A small CPU rasteriser of a [`SceneGeometry`]'s triangles into an image of part labels:
//! what the GL view shows where, without a GPU. The screenshot check compares the tracker's
//! real 3D view against it, and tests use it to check what hides what.
//!
//! It fills triangles at pixel centres (no anti-aliasing, no exact GL fill rules: callers
//! compare away from edges), in one of two orders: per pixel with a depth buffer (what the
//! view does), or whole triangles back to front without one (the painter's algorithm the view
//! used before the depth buffer, kept so tests can show what the check catches).

use crate::scene::{Part, SceneGeometry};
use glam::{Mat4, Vec2, Vec3, Vec4Swizzles as _};

/// How triangles are combined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    /// The nearest surface per pixel wins (a depth buffer, as the GL view).
    DepthBuffer,
    /// Back faces culled, the rest sorted by their centroid's distance from the eye and
    /// painted far to near over each other (the old egui-mesh view).
    BackToFront,
}

/// A `width` × `height` image of the part seen at each pixel (row-major, top row first).
#[derive(Debug, Clone, PartialEq)]
pub struct PartImage {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// The part at each pixel, `None` where nothing is drawn.
    pub parts: Vec<Option<Part>>,
}

impl PartImage {
    /// The part at pixel (`x`, `y`), `None` outside the image or where nothing is drawn.
    pub fn at(&self, x: usize, y: usize) -> Option<Part> {
        if x < self.width && y < self.height {
            self.parts[y * self.width + x]
        } else {
            None
        }
    }
}

/// A triangle in window coordinates: x right, y down (pixels), z the NDC depth.
type ScreenTriangle = [Vec3; 3];

/// Rasterises the triangles of `g` whose part `keep` accepts, seen through
/// `clip_from_world` (OpenGL clip coordinates, as the view's matrix), into a `width` ×
/// `height` image. Triangles with a vertex behind the eye or not finite are skipped (the
/// view's near plane keeps the body in front of it).
pub fn rasterise(
    g: &SceneGeometry,
    clip_from_world: Mat4,
    width: usize,
    height: usize,
    order: Order,
    keep: impl Fn(Part) -> bool,
) -> PartImage {
    let mut img = PartImage {
        width,
        height,
        parts: vec![None; width * height],
    };
    if width == 0 || height == 0 || !clip_from_world.is_finite() {
        return img;
    }
    let (w, h) = (width as f32, height as f32);
    let screen = |p: Vec3| -> Option<Vec3> {
        let c = clip_from_world * p.extend(1.0);
        let n = c.xyz() / c.w;
        (c.w > 1e-6 && n.is_finite())
            .then(|| Vec3::new((n.x + 1.0) * 0.5 * w, (1.0 - n.y) * 0.5 * h, n.z))
    };
    // The eye, for the painter's culling: the one point whose clip x, y and w are all 0.
    let eye_h = clip_from_world.inverse() * glam::Vec4::Z;
    let eye = eye_h.xyz() / eye_h.w;
    let view_dir_w = clip_from_world.row(3);
    let mut triangles: Vec<(f32, ScreenTriangle, Part)> = Vec::new();
    for (part, range) in &g.parts {
        if !keep(*part) {
            continue;
        }
        for t in range.clone() {
            let Some(idx) = g.triangles.get(3 * t..3 * t + 3) else {
                continue;
            };
            let Some(world) = idx
                .iter()
                .map(|i| g.vertices.get(*i as usize).map(|v| v.pos_in_world_m))
                .collect::<Option<Vec<_>>>()
            else {
                continue;
            };
            let [a, b, c] = [world[0], world[1], world[2]];
            let (Some(sa), Some(sb), Some(sc)) = (screen(a), screen(b), screen(c)) else {
                continue;
            };
            let centre = (a + b + c) / 3.0;
            if order == Order::BackToFront {
                // Counter-clockwise seen from outside (as the scene builds them).
                let normal = (b - a).cross(c - a);
                let towards_eye = if eye.is_finite() {
                    eye - centre
                } else {
                    -view_dir_w.xyz()
                };
                if normal.dot(towards_eye) <= 0.0 {
                    continue;
                }
            }
            // Clip w is the distance along the view direction: the painter's sort key.
            let depth = view_dir_w.dot(centre.extend(1.0));
            triangles.push((depth, [sa, sb, sc], *part));
        }
    }
    let mut depth = vec![f32::INFINITY; width * height];
    if order == Order::BackToFront {
        triangles.sort_by(|x, y| y.0.total_cmp(&x.0));
    }
    for (_, tri, part) in &triangles {
        fill(tri, width, height, |i, z| {
            if order == Order::BackToFront || z < depth[i] {
                depth[i] = z;
                img.parts[i] = Some(*part);
            }
        });
    }
    img
}

/// Calls `plot(pixel index, depth)` for each pixel centre inside `tri` (either winding).
fn fill(tri: &ScreenTriangle, width: usize, height: usize, mut plot: impl FnMut(usize, f32)) {
    let [a, b, c] = *tri;
    let area = (b - a).truncate().perp_dot((c - a).truncate());
    if area.is_nan() || area.abs() <= 1e-9 {
        return;
    }
    let lo = a.min(b).min(c);
    let hi = a.max(b).max(c);
    let x0 = lo.x.floor().max(0.0) as usize;
    let y0 = lo.y.floor().max(0.0) as usize;
    let x1 = (hi.x.ceil().max(0.0) as usize).min(width);
    let y1 = (hi.y.ceil().max(0.0) as usize).min(height);
    for y in y0..y1 {
        for x in x0..x1 {
            let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let wa = (c - b).truncate().perp_dot(p - b.truncate()) / area;
            let wb = (a - c).truncate().perp_dot(p - c.truncate()) / area;
            let wc = 1.0 - wa - wb;
            if wa < 0.0 || wb < 0.0 || wc < 0.0 {
                continue;
            }
            plot(y * width + x, wa * a.z + wb * b.z + wc * c.z);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{SceneVertex, build_scene};
    use crate::test_pose::TestPose;
    use egui::Color32;
    use ubk_core::model::{BodyModel, Segment};

    /// Two overlapping squares facing the eye; `near` is nearer, drawn first in the list.
    fn two_squares(near_first: bool) -> SceneGeometry {
        let mut g = SceneGeometry::default();
        let square = |g: &mut SceneGeometry, part: Part, x_m: f32, depth_m: f32| {
            let first = g.triangles.len() / 3;
            let base = g.vertices.len() as u32;
            for (u, v) in [(-0.2, -0.2), (0.2, -0.2), (0.2, 0.2), (-0.2, 0.2)] {
                g.vertices.push(SceneVertex {
                    // Seen from +x (the camera below looks down −x): y is screen left.
                    pos_in_world_m: Vec3::new(depth_m, x_m + u, v),
                    normal_in_world: Vec3::X,
                    colour: Color32::WHITE,
                });
            }
            g.triangles
                .extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
            g.parts.push((part, first..first + 2));
        };
        let near = Part::Segment(Segment::ForearmR);
        let far = Part::Segment(Segment::Torso);
        if near_first {
            square(&mut g, near, 0.0, 0.3);
            square(&mut g, far, 0.1, 0.0);
        } else {
            square(&mut g, far, 0.1, 0.0);
            square(&mut g, near, 0.0, 0.3);
        }
        g
    }

    fn camera_on_x() -> Mat4 {
        let mut cam = crate::camera::OrbitCamera::default();
        cam.apply_preset(crate::camera::ViewPreset::Front);
        cam.pitch_rad = 0.0;
        cam.target_in_world = [0.0; 3];
        cam.distance_m = 1.5;
        cam.clip_from_world(1.0)
    }

    #[test]
    fn the_nearer_surface_wins_whatever_the_draw_order() {
        for near_first in [true, false] {
            let g = two_squares(near_first);
            let img = rasterise(&g, camera_on_x(), 64, 64, Order::DepthBuffer, |_| true);
            assert_eq!(img.at(32, 32), Some(Part::Segment(Segment::ForearmR)));
            assert_eq!(img.at(0, 0), None, "outside both squares");
            let seen = img.parts.iter().filter(|p| p.is_some()).count();
            assert!(seen > 200, "{seen}");
        }
    }

    #[test]
    fn keep_leaves_parts_out() {
        let g = two_squares(true);
        let img = rasterise(&g, camera_on_x(), 64, 64, Order::DepthBuffer, |p| {
            p != Part::Segment(Segment::ForearmR)
        });
        assert_eq!(img.at(32, 32), Some(Part::Segment(Segment::Torso)));
    }

    #[test]
    fn the_painter_culls_back_faces_and_paints_far_to_near() {
        let g = two_squares(false);
        let img = rasterise(&g, camera_on_x(), 64, 64, Order::BackToFront, |_| true);
        assert_eq!(img.at(32, 32), Some(Part::Segment(Segment::ForearmR)));
        // Seen from behind, both squares are back faces.
        let cam = crate::camera::OrbitCamera {
            yaw_rad: std::f32::consts::PI,
            pitch_rad: 0.0,
            target_in_world: [0.0; 3],
            distance_m: 1.5,
            ..Default::default()
        };
        let behind = rasterise(
            &g,
            cam.clip_from_world(1.0),
            64,
            64,
            Order::BackToFront,
            |_| true,
        );
        assert!(behind.parts.iter().all(Option::is_none));
    }

    #[test]
    fn bad_input_draws_nothing_and_does_not_panic() {
        let g = two_squares(true);
        for m in [Mat4::NAN, Mat4::ZERO] {
            let img = rasterise(&g, m, 16, 16, Order::DepthBuffer, |_| true);
            assert!(img.parts.iter().all(Option::is_none));
        }
        assert!(
            rasterise(&g, camera_on_x(), 0, 0, Order::DepthBuffer, |_| true)
                .parts
                .is_empty()
        );
        let mut broken = g.clone();
        broken.parts.push((Part::Head, 10..20));
        broken.triangles.push(9999);
        let _ = rasterise(&broken, camera_on_x(), 16, 16, Order::BackToFront, |_| true);
    }

    /// The arms-crossed pose from the front: the forearms cover the chest where they cross
    /// it, with the depth buffer.
    #[test]
    fn crossed_forearms_cover_the_chest() {
        let model = BodyModel::from_height(1.75).unwrap();
        let pose = TestPose::ArmsCrossed;
        let g = build_scene(&pose.frame(&model), &model, -0.9);
        let clip = pose.camera().clip_from_world(4.0 / 3.0);
        let img = rasterise(&g, clip, 160, 120, Order::DepthBuffer, |_| true);
        let count = |s: Segment| {
            img.parts
                .iter()
                .filter(|p| **p == Some(Part::Segment(s)))
                .count()
        };
        assert!(
            count(Segment::ForearmR) > 40,
            "{}",
            count(Segment::ForearmR)
        );
        assert!(
            count(Segment::ForearmL) > 20,
            "{}",
            count(Segment::ForearmL)
        );
        assert!(count(Segment::Torso) > 100, "{}", count(Segment::Torso));
    }
}
