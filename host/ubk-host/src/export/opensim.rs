//! OpenSim's frames and the upper-body joints of its Rajagopal 2015 model: from ubk's
//! segment orientations to that model's coordinates.
//!
//! # Frames
//!
//! OpenSim's ground is X forward, Y up, Z right. With the subject facing ubk's world +x,
//! `ground_from_world` maps X = x, Y = z, Z = −y: the rotation `R_x(−90°)`
//! ([`ground_from_world`]). Every Rajagopal body frame is parallel to ground in the model's
//! default pose (all coordinates zero), and every ubk segment frame is x anterior, y left,
//! z superior in the neutral pose; the neutral pose is taken as the default pose, so a
//! segment's body frame is the same change of axes applied on both sides:
//! `ground_from_body = M · world_from_segment · Mᵀ` with `M = ground_from_world`
//! ([`ground_from_body`]). Segments map to bodies as pelvis → `pelvis`, torso → `torso`,
//! upper arm → `humerus_r/l`, forearm → `radius_r/l` (ubk's forearm is rigid with the hand).
//!
//! # Joints (from the model file, `Rajagopal_2015.osim` of OpenSim's OpenSense example)
//!
//! A CustomJoint's rotation `parent_offset_from_child_offset` is `R(q1, a1) · R(q2, a2) ·
//! R(q3, a3)`: body-fixed rotations about its SpatialTransform's axes in order. A PinJoint
//! turns about the common Z axis of its two offset frames. An offset frame's orientation is
//! body-fixed X-Y-Z angles.
//!
//! | joint | parent → child | rotations (coordinate: axis) | offsets' orientation |
//! |---|---|---|---|
//! | ground_pelvis | ground → pelvis | pelvis_tilt: Z, pelvis_list: X, pelvis_rotation: Y | none |
//! | back | pelvis → torso | lumbar_extension: Z, lumbar_bending: X, lumbar_rotation: Y | none |
//! | acromial_r | torso → humerus_r | arm_flex_r: Z, arm_add_r: X, arm_rot_r: Y | none |
//! | acromial_l | torso → humerus_l | arm_flex_l: Z, arm_add_l: −X, arm_rot_l: −Y | none |
//! | elbow_r/l | humerus → ulna | elbow_flex: Z of the offsets | [`ELBOW_OFFSET_XYZ_RAD`] |
//! | radioulnar_r/l | ulna → radius | pro_sup: Z of the offsets | [`RADIOULNAR_OFFSET_XYZ_RAD`] |
//!
//! Parent and child offset frames of each of these joints have the same orientation, so at
//! zero the child body is parallel to its parent.
//!
//! # Coordinates
//!
//! The pelvis and back decompose the relative rotation parent → child as
//! `R_z(a) · R_x(b) · R_y(c)` ([`euler_zxy_rad`]): both bodies rebuild exactly. Each arm's
//! five coordinates are fitted together ([`arm_fit`]): ubk's forearm has one degree of
//! freedom on its upper arm (its hinge), the model's two (`elbow_flex` about an oblique axis
//! ≈ 13° from ubk's hinge, and `pro_sup`), so the shoulder's closed form (the Z-X-Y angles
//! of torso → humerus; on the left the second and third change sign, its axes being −X
//! and −Y) rebuilds the humerus exactly but leaves the radius up to 25° off. From that
//! closed form (with `elbow_flex` the twist of humerus → radius about the elbow axis,
//! [`twist_about_rad`], and `pro_sup` at 0), a small least-squares fit moves the five so
//! that the humerus and the radius together are as close as the model allows; what is
//! left is documented in `docs/EXPORTS.md`. If the fit cannot run (non-finite input), the
//! closed form is kept and [`RajagopalFit::arm_fitted`] says so.

pub mod arm_fit;

pub use arm_fit::{
    ArmFit, HUMERUS_WEIGHT, PRO_SUP_RANGE_RAD, RADIUS_WEIGHT, arm_bodies, fit_arm, fit_arm_weighted,
};

use ubk_core::model::{Segment, SegmentMap, Side, Sides};
use ubk_core::types::{Mat3, Quat, Vec3};

/// The model's coordinates this export writes, in column order.
pub const RAJAGOPAL_COORDINATES: [&str; 16] = [
    "pelvis_tilt",
    "pelvis_list",
    "pelvis_rotation",
    "lumbar_extension",
    "lumbar_bending",
    "lumbar_rotation",
    "arm_flex_r",
    "arm_add_r",
    "arm_rot_r",
    "elbow_flex_r",
    "pro_sup_r",
    "arm_flex_l",
    "arm_add_l",
    "arm_rot_l",
    "elbow_flex_l",
    "pro_sup_l",
];

/// The elbow_r PinJoint's offset frames (`humerus_r_offset`, `ulna_r_offset`): body-fixed
/// X-Y-Z angles, radians. The left side's are `(−x, −y, z)` of these.
pub const ELBOW_OFFSET_XYZ_RAD: [f64; 3] = [-0.0228627, 0.228018, 0.0051689];

/// The radioulnar_r PinJoint's offset frames (`ulna_r_offset`, `radius_r_offset`): body-fixed
/// X-Y-Z angles, radians. The left side's are `(−x, −y, z)` of these.
pub const RADIOULNAR_OFFSET_XYZ_RAD: [f64; 3] = [-1.56884, 0.056428, 1.53614];

/// Below this `cos b` the Z-X-Y decomposition is at its gimbal lock (`b = ±90°`, the third
/// angle undefined) and the third angle keeps the value the caller gives.
const LOCK_COS: f64 = 1e-12;

/// `ground_from_world`: OpenSim ground (X forward, Y up, Z right) from ubk's world (z up)
/// for a subject facing world +x: X = x, Y = z, Z = −y, i.e. `R_x(−90°)`.
pub fn ground_from_world() -> Quat {
    Quat::from_axis_angle(&Vec3::x_axis(), -core::f64::consts::FRAC_PI_2)
}

/// A segment's OpenSim body orientation in ground, `M · world_from_segment · Mᵀ` with
/// `M =` [`ground_from_world`] (see the module docs).
pub fn ground_from_body(world_from_segment: &Quat) -> Quat {
    let m = ground_from_world();
    m * world_from_segment * m.inverse()
}

/// The rotation of a body-fixed X-Y-Z angle triple, `R_x(a) · R_y(b) · R_z(c)` (how an
/// OpenSim offset frame's `orientation` reads).
pub fn body_fixed_xyz(angles_rad: [f64; 3]) -> Quat {
    Quat::from_axis_angle(&Vec3::x_axis(), angles_rad[0])
        * Quat::from_axis_angle(&Vec3::y_axis(), angles_rad[1])
        * Quat::from_axis_angle(&Vec3::z_axis(), angles_rad[2])
}

/// A right-side offset triple mirrored as the model defines the left side: `(−x, −y, z)`.
pub fn mirrored_for(side: Side, angles_rad: [f64; 3]) -> [f64; 3] {
    match side {
        Side::Right => angles_rad,
        Side::Left => [-angles_rad[0], -angles_rad[1], angles_rad[2]],
    }
}

/// The elbow's hinge axis in the humerus frame of `side`: Z of its offset frame.
pub fn elbow_axis_in_humerus(side: Side) -> Vec3 {
    body_fixed_xyz(mirrored_for(side, ELBOW_OFFSET_XYZ_RAD)) * Vec3::z()
}

/// The Z-X-Y angles `(a, b, c)` of `r = R_z(a) · R_x(b) · R_y(c)`, radians, `b` in
/// [−π/2, π/2]. At the gimbal lock (`b = ±π/2`, where only `a ± c` is defined) `c` is
/// `c_at_lock` and `a` takes the rest, so that a caller can keep `c` continuous.
pub fn euler_zxy_rad(r: &Mat3, c_at_lock: f64) -> [f64; 3] {
    // Row 3 is (−cos b · sin c, sin b, cos b · cos c).
    let c = if r[(2, 0)].hypot(r[(2, 2)]) > LOCK_COS {
        (-r[(2, 0)]).atan2(r[(2, 2)])
    } else {
        c_at_lock
    };
    // r · R_y(−c) = R_z(a) · R_x(b), whose first column is (cos a, sin a, 0) and third row
    // (0, sin b, cos b): both read off well-conditioned however close to the lock, and exact
    // for whatever c was chosen there.
    let p = r * *Quat::from_axis_angle(&Vec3::y_axis(), -c)
        .to_rotation_matrix()
        .matrix();
    let a = p[(1, 0)].atan2(p[(0, 0)]);
    let b = p[(2, 1)].atan2(p[(2, 2)]);
    [a, b, c]
}

/// The twist angle of `q` about the unit `axis`, radians in (−π, π]: the angle `θ` whose
/// rotation about `axis` is nearest to `q` (it maximises `|⟨q, exp(θ axis / 2)⟩|`, so it
/// minimises the angle between the two rotations).
pub fn twist_about_rad(q: &Quat, axis: &Vec3) -> f64 {
    let along = q.imag().dot(axis);
    let w = q.w;
    // q and −q are the same rotation: take w ≥ 0 so that the angle is the short way round.
    let (along, w) = if w < 0.0 { (-along, -w) } else { (along, w) };
    2.0 * along.atan2(w)
}

/// The Rajagopal coordinates of one body pose and whether each arm's fit ran.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RajagopalFit {
    /// Radians, in [`RAJAGOPAL_COORDINATES`] order.
    pub coordinates_rad: [f64; 16],
    /// Per arm: true when its coordinates are the fit ([`fit_arm`]), false when the fit could
    /// not run and they are the closed form.
    pub arm_fitted: Sides<bool>,
}

/// The Rajagopal coordinates of one body pose (every segment's `world_from_segment`),
/// radians, in [`RAJAGOPAL_COORDINATES`] order (see [`rajagopal_fit_rad`]).
pub fn rajagopal_coordinates_rad(
    world_from_segment: &SegmentMap<Quat>,
    previous: Option<&[f64; 16]>,
) -> [f64; 16] {
    rajagopal_fit_rad(world_from_segment, previous).coordinates_rad
}

/// The Rajagopal coordinates of one body pose (every segment's `world_from_segment`): the
/// pelvis and back in closed form, each arm fitted (see the module docs). `previous` (the
/// last row's values, if any) keeps each angle continuous: every angle is moved by whole
/// turns to the one nearest its previous value, and at a gimbal lock the third angle of a
/// decomposition keeps its previous value.
pub fn rajagopal_fit_rad(
    world_from_segment: &SegmentMap<Quat>,
    previous: Option<&[f64; 16]>,
) -> RajagopalFit {
    let body = |s: Segment| ground_from_body(&world_from_segment[s]);
    let prev = |i: usize| previous.map(|p| p[i]);
    let zxy = |r: Quat, first: usize| {
        let m = *r.to_rotation_matrix().matrix();
        euler_zxy_rad(&m, prev(first + 2).unwrap_or(0.0))
    };
    let pelvis = body(Segment::Pelvis);
    let torso = body(Segment::Torso);
    let mut out = [0.0; 16];
    let mut arm_fitted = Sides::from_fn(|_| false);
    out[0..3].copy_from_slice(&zxy(pelvis, 0));
    out[3..6].copy_from_slice(&zxy(pelvis.inverse() * torso, 3));
    for (side, first) in [(Side::Right, 6), (Side::Left, 11)] {
        let humerus = body(side.upper_arm());
        let radius = body(side.forearm());
        let start = closed_form_arm_rad(
            side,
            &torso,
            &humerus,
            &radius,
            prev(first + 2).unwrap_or(0.0),
        );
        let fit = fit_arm(side, &torso, &humerus, &radius, start);
        arm_fitted[side] = fit.fitted;
        out[first..first + 5].copy_from_slice(&fit.coordinates_rad);
    }
    if let Some(p) = previous {
        for (v, p) in out.iter_mut().zip(p) {
            *v = nearest_turn(*v, *p);
        }
    }
    RajagopalFit {
        coordinates_rad: out,
        arm_fitted,
    }
}

/// One arm's closed-form coordinates (`arm_flex, arm_add, arm_rot, elbow_flex, pro_sup`,
/// radians), the fit's start: the shoulder's Z-X-Y angles of torso → humerus (the second and
/// third negated on the left, its axes being −X and −Y; `arm_rot` is `rot_at_lock` at the
/// decomposition's lock), `pro_sup` at the model's default 0, and `elbow_flex` the twist of
/// humerus → radius about the elbow axis. It rebuilds the humerus exactly; the radius is off
/// by what turning about the model's elbow axis instead of ubk's hinge leaves.
pub fn closed_form_arm_rad(
    side: Side,
    ground_from_torso: &Quat,
    ground_from_humerus: &Quat,
    ground_from_radius: &Quat,
    rot_at_lock: f64,
) -> [f64; 5] {
    let m = *(ground_from_torso.inverse() * ground_from_humerus)
        .to_rotation_matrix()
        .matrix();
    // The left shoulder turns about −X and −Y: its second and third coordinates are the
    // decomposition's angles negated (so is the third angle kept at the lock).
    let sign = match side {
        Side::Right => 1.0,
        Side::Left => -1.0,
    };
    let [flex, add, rot] = euler_zxy_rad(&m, sign * rot_at_lock);
    let (add, rot) = (sign * add, sign * rot);
    // With pro_sup at 0 the radioulnar joint's turn is the identity; taking it off all the
    // same keeps this right should the start ever change.
    let pro_sup = 0.0;
    let radioulnar = radioulnar_rotation(side, pro_sup);
    let humerus_from_ulna =
        ground_from_humerus.inverse() * ground_from_radius * radioulnar.inverse();
    let elbow = twist_about_rad(&humerus_from_ulna, &elbow_axis_in_humerus(side));
    [flex, add, rot, elbow, pro_sup]
}

/// The radioulnar joint's rotation `ulna_from_radius` at `pro_sup_rad`: `B · R_z(q) · Bᵀ`
/// with `B` its offset frames' orientation.
pub fn radioulnar_rotation(side: Side, pro_sup_rad: f64) -> Quat {
    let b = body_fixed_xyz(mirrored_for(side, RADIOULNAR_OFFSET_XYZ_RAD));
    b * Quat::from_axis_angle(&Vec3::z_axis(), pro_sup_rad) * b.inverse()
}

/// `angle` moved by whole turns to the value nearest `reference`; a non-finite reference
/// leaves it as it is.
fn nearest_turn(angle: f64, reference: f64) -> f64 {
    if !reference.is_finite() {
        return angle;
    }
    let tau = core::f64::consts::TAU;
    angle + ((reference - angle) / tau).round() * tau
}
