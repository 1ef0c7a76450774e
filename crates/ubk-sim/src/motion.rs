//! Motion scripts: the subject's joint variables as smooth functions of time.
//!
//! The paper's five experiments (§III.B, Figs. 4–6) and random smooth motions within joint
//! limits. Every script starts with [`STATIC_SECS`] standing still in the neutral pose (arms
//! hanging, palms to the thighs) — the static pose the host calibrates from — then moves to
//! the experiment's initial posture. Keyframes are joined by minimum-jerk blends; a small
//! physiological sway (≈1°, 0.2–0.7 Hz) rides on every joint except during the static
//! window, as a person never holds perfectly still.

use crate::rng::SimRng;
use nalgebra::Vector3;
use ubk_core::calib::StaticPose;
use ubk_core::kinematics::JointVariables;
use ubk_core::model::{Side, Sides};
use ubk_core::so3;
use ubk_core::types::{Quat, Vec3};

/// Seconds of neutral standing at the start of every script (the calibration pose).
pub const STATIC_SECS: f64 = 3.0;

/// Length of the optional T-pose prefix ([`Motion::with_t_pose`]) that follows the neutral
/// window: arms raised sideways, held, and lowered again, seconds.
pub const T_POSE_PREFIX_SECS: f64 = 5.0;

/// Seconds into the T-pose prefix at which the arms reach the T-pose, and the hold length.
const T_POSE_MOVE_SECS: f64 = 1.5;
const T_POSE_HOLD_SECS: f64 = 2.0;

/// The held T-pose of a [`Motion::with_t_pose`] script, simulation seconds, less 0.2 s at
/// each end for the arms to settle: the second window of a two-pose calibration.
pub const T_POSE_WINDOW_SECS: (f64, f64) = (
    STATIC_SECS + T_POSE_MOVE_SECS + 0.2,
    STATIC_SECS + T_POSE_MOVE_SECS + T_POSE_HOLD_SECS - 0.2,
);

/// The motion a simulated subject performs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionScript {
    /// (a) Right upper arm held to the trunk, forearm stretched forward, then raised and
    /// lowered repeatedly (Fig. 4).
    ForearmRaise,
    /// (b) Right arm stretched out and held still (Fig. 5).
    ArmStill,
    /// (c) Both arms raised over the head from arms spread (Fig. 6a–b).
    ArmsOverHead,
    /// (d) Upper arms at the sides, forearms up, then each arm stretched out in turn
    /// (Fig. 6c–d).
    ForearmsUpStretch,
    /// (e) The waist bent side to side with the pelvis fixed (Fig. 6e–f).
    WaistSideBend,
    /// Random smooth motion of every joint within its limits.
    Random {
        /// Seed of the motion (not of the sensor noise).
        seed: u64,
    },
}

impl MotionScript {
    /// The paper's five experiments, in order (a)–(e).
    pub const PAPER: [MotionScript; 5] = [
        MotionScript::ForearmRaise,
        MotionScript::ArmStill,
        MotionScript::ArmsOverHead,
        MotionScript::ForearmsUpStretch,
        MotionScript::WaistSideBend,
    ];

    /// A short machine name (`"a-forearm-raise"`, …, `"random-7"`).
    pub fn name(&self) -> String {
        match self {
            Self::ForearmRaise => "a-forearm-raise".into(),
            Self::ArmStill => "b-arm-still".into(),
            Self::ArmsOverHead => "c-arms-over-head".into(),
            Self::ForearmsUpStretch => "d-forearms-up-stretch".into(),
            Self::WaistSideBend => "e-waist-side-bend".into(),
            Self::Random { seed } => format!("random-{seed}"),
        }
    }

    /// Parses a name as printed by [`MotionScript::name`], or just its letter (`"a"`…`"e"`),
    /// or `"random"` (seed 1) / `"random-N"`.
    pub fn parse(name: &str) -> Option<Self> {
        let lower = name.to_ascii_lowercase();
        for script in Self::PAPER {
            let full = script.name();
            if lower == full || Some(lower.as_str()) == full.split('-').next() {
                return Some(script);
            }
        }
        if lower == "random" {
            return Some(Self::Random { seed: 1 });
        }
        lower
            .strip_prefix("random-")
            .and_then(|s| s.parse().ok())
            .map(|seed| Self::Random { seed })
    }
}

/// The subject's pose at one instant: what the ground truth is made of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptPose {
    /// Pelvis orientation (the grounded root).
    pub world_from_pelvis: Quat,
    /// The eleven joint variables.
    pub joints: JointVariables,
}

/// Shoulder rotation vector for a flexion (arm forward and up), then an abduction (arm out
/// sideways), then an axial (internal +) rotation, all in radians, for `side`.
pub fn shoulder_from_angles(side: Side, flexion: f64, abduction: f64, internal: f64) -> Vec3 {
    // Flexion turns the hanging arm (−z) towards +x: a rotation about −y. Abduction turns it
    // towards the side's lateral direction: about +x for the left arm, −x for the right.
    // Internal rotation is about the arm's own long axis, +z turning the forearm medially.
    let flex = so3::exp_quat(&Vec3::new(0.0, -flexion, 0.0));
    let abd = so3::exp_quat(&Vec3::new(side.lateral_sign() * abduction, 0.0, 0.0));
    let axial = so3::exp_quat(&Vec3::new(0.0, 0.0, -side.lateral_sign() * internal));
    so3::log_quat(&(flex * abd * axial))
}

#[derive(Debug, Clone, Copy)]
struct Key {
    t_secs: f64,
    q: [f64; JointVariables::COUNT],
}

fn joints(waist: Vec3, right: Vec3, elbow_r: f64, left: Vec3, elbow_l: f64) -> [f64; 11] {
    JointVariables {
        waist,
        shoulder: Sides { right, left },
        elbow_rad: Sides {
            right: elbow_r,
            left: elbow_l,
        },
    }
    .to_array()
}

fn deg(d: f64) -> f64 {
    d.to_radians()
}

/// A keyframed script: neutral for `STATIC_SECS`, then the given postures, each reached in
/// `move_secs` and held `hold_secs`.
fn keyframes(postures: &[([f64; 11], f64, f64)]) -> Vec<Key> {
    let zero = [0.0; 11];
    let mut keys = vec![
        Key {
            t_secs: 0.0,
            q: zero,
        },
        Key {
            t_secs: STATIC_SECS,
            q: zero,
        },
    ];
    let mut t = STATIC_SECS;
    for (q, move_secs, hold_secs) in postures {
        t += move_secs;
        keys.push(Key { t_secs: t, q: *q });
        if *hold_secs > 0.0 {
            t += hold_secs;
            keys.push(Key { t_secs: t, q: *q });
        }
    }
    keys
}

fn script_keys(script: MotionScript) -> Vec<Key> {
    let z = Vec3::zeros();
    let hang_r = shoulder_from_angles(Side::Right, deg(8.0), deg(5.0), 0.0);
    let hang_l = shoulder_from_angles(Side::Left, deg(8.0), deg(5.0), 0.0);
    match script {
        MotionScript::ForearmRaise => {
            // Upper arm against the trunk, forearm forward (elbow 90°), then up and down.
            let at = |elbow: f64| (joints(z, hang_r, deg(elbow), hang_l, deg(10.0)), 1.2, 0.3);
            let mut p = vec![(joints(z, hang_r, deg(90.0), hang_l, deg(10.0)), 1.5, 1.0)];
            for _ in 0..4 {
                p.push(at(140.0));
                p.push(at(30.0));
            }
            p.push((joints(z, hang_r, deg(90.0), hang_l, deg(10.0)), 1.2, 1.0));
            keyframes(&p)
        }
        MotionScript::ArmStill => {
            let up = shoulder_from_angles(Side::Right, deg(90.0), 0.0, 0.0);
            keyframes(&[
                (joints(z, up, deg(5.0), hang_l, deg(10.0)), 2.0, 12.0),
                (joints(z, hang_r, deg(10.0), hang_l, deg(10.0)), 2.0, 1.0),
            ])
        }
        MotionScript::ArmsOverHead => {
            let spread_r = shoulder_from_angles(Side::Right, 0.0, deg(90.0), 0.0);
            let spread_l = shoulder_from_angles(Side::Left, 0.0, deg(90.0), 0.0);
            let over_r = shoulder_from_angles(Side::Right, deg(10.0), deg(160.0), 0.0);
            let over_l = shoulder_from_angles(Side::Left, deg(10.0), deg(160.0), 0.0);
            let spread = joints(z, spread_r, deg(5.0), spread_l, deg(5.0));
            let over = joints(z, over_r, deg(10.0), over_l, deg(10.0));
            let mut p = vec![(spread, 2.0, 1.0)];
            for _ in 0..3 {
                p.push((over, 1.8, 0.5));
                p.push((spread, 1.8, 0.5));
            }
            keyframes(&p)
        }
        MotionScript::ForearmsUpStretch => {
            let up = joints(z, hang_r, deg(135.0), hang_l, deg(135.0));
            let out_r = shoulder_from_angles(Side::Right, deg(90.0), 0.0, 0.0);
            let out_l = shoulder_from_angles(Side::Left, deg(90.0), 0.0, 0.0);
            keyframes(&[
                (up, 2.0, 1.0),
                (joints(z, out_r, deg(5.0), hang_l, deg(135.0)), 1.5, 1.0),
                (up, 1.5, 1.0),
                (joints(z, hang_r, deg(135.0), out_l, deg(5.0)), 1.5, 1.0),
                (up, 1.5, 1.0),
                (joints(z, out_r, deg(5.0), out_l, deg(5.0)), 1.5, 1.0),
                (up, 1.5, 1.0),
            ])
        }
        MotionScript::WaistSideBend => {
            // Lateral bending: the torso turns about the pelvis's anterior (x) axis.
            let bend = |d: f64| {
                (
                    joints(
                        Vec3::new(deg(d), 0.0, 0.0),
                        hang_r,
                        deg(10.0),
                        hang_l,
                        deg(10.0),
                    ),
                    1.6,
                    0.4,
                )
            };
            let mut p = Vec::new();
            for _ in 0..4 {
                p.push(bend(30.0));
                p.push(bend(-30.0));
            }
            p.push(bend(0.0));
            keyframes(&p)
        }
        MotionScript::Random { seed } => random_keys(seed),
    }
}

fn random_keys(seed: u64) -> Vec<Key> {
    let mut rng = SimRng::new(seed);
    let mut postures = Vec::new();
    for _ in 0..12 {
        let waist = Vec3::new(
            rng.range(deg(-25.0), deg(25.0)),
            rng.range(deg(-10.0), deg(35.0)),
            rng.range(deg(-30.0), deg(30.0)),
        );
        let mut arm = |side: Side| {
            let s = shoulder_from_angles(
                side,
                rng.range(deg(-30.0), deg(120.0)),
                rng.range(0.0, deg(100.0)),
                rng.range(deg(-40.0), deg(60.0)),
            );
            (s, rng.range(deg(5.0), deg(140.0)))
        };
        let (r, er) = arm(Side::Right);
        let (l, el) = arm(Side::Left);
        postures.push((joints(waist, r, er, l, el), rng.range(0.8, 2.0), 0.0));
    }
    postures.push(([0.0; 11], 1.5, 1.0));
    keyframes(&postures)
}

/// Minimum-jerk blend: 0 → 1 with zero velocity and acceleration at both ends.
fn min_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// A script ready to be evaluated at any time.
#[derive(Debug, Clone)]
pub struct Motion {
    script: MotionScript,
    keys: Vec<Key>,
    sway: [(f64, f64, f64); JointVariables::COUNT],
    /// The functional step performed after the neutral window ([`Motion::with_functional_step`]).
    functional_step: Option<Directed>,
}

impl Motion {
    /// The motion of `script`.
    pub fn new(script: MotionScript) -> Self {
        let keys = script_keys(script);
        let seed = match script {
            MotionScript::Random { seed } => seed ^ 0xA5A5,
            other => other.name().len() as u64,
        };
        let mut rng = SimRng::new(seed);
        let sway = core::array::from_fn(|_| {
            (
                rng.range(deg(0.4), deg(1.2)),
                rng.range(0.2, 0.7),
                rng.range(0.0, core::f64::consts::TAU),
            )
        });
        Self {
            script,
            keys,
            sway,
            functional_step: None,
        }
    }

    /// The same motion with a T-pose between the neutral window and the script's movement
    /// (both arms abducted 90°, elbows straight, palms down: [`T_POSE_WINDOW_SECS`]), the
    /// second pose of a two-pose calibration. Everything after the neutral window is
    /// [`T_POSE_PREFIX_SECS`] later.
    ///
    /// A person's T-pose is not exact: each arm's flexion (forward of the frontal plane),
    /// abduction and axial rotation deviate from the ideal by a normal error of
    /// `imprecision_deg` (rms, each), and each elbow stays flexed by a half-normal error of
    /// the same size, drawn from `seed`. The host's calibration assumes the ideal pose, so
    /// this is the error a two-pose calibration makes on a real subject.
    pub fn with_t_pose(mut self, seed: u64, imprecision_deg: f64) -> Self {
        let mut rng = SimRng::new(seed ^ 0x7_0005E);
        let sigma = imprecision_deg.to_radians();
        let t_pose = {
            let mut q = [0.0; JointVariables::COUNT];
            for side in Side::ALL {
                let e = rng.normal3(sigma);
                let s = shoulder_from_angles(side, e.x, core::f64::consts::FRAC_PI_2 + e.y, e.z);
                let elbow = (rng.normal() * sigma).abs();
                let at = if side == Side::Right { 3 } else { 7 };
                q[at..at + 3].copy_from_slice(&[s.x, s.y, s.z]);
                q[at + 3] = elbow;
            }
            q
        };
        let zero = [0.0; JointVariables::COUNT];
        let prefix = [
            Key {
                t_secs: STATIC_SECS + T_POSE_MOVE_SECS,
                q: t_pose,
            },
            Key {
                t_secs: STATIC_SECS + T_POSE_MOVE_SECS + T_POSE_HOLD_SECS,
                q: t_pose,
            },
            Key {
                t_secs: STATIC_SECS + T_POSE_PREFIX_SECS,
                q: zero,
            },
        ];
        let split = self.keys.partition_point(|k| k.t_secs <= STATIC_SECS);
        let rest: Vec<Key> = self.keys[split..]
            .iter()
            .map(|k| Key {
                t_secs: k.t_secs + T_POSE_PREFIX_SECS,
                q: k.q,
            })
            .collect();
        self.keys.truncate(split);
        self.keys.extend(prefix);
        self.keys.extend(rest);
        self
    }

    /// The same motion with the functional calibration step between the neutral window and
    /// the script's movement: the subject bends and straightens both elbows while swinging
    /// the upper arms ([`Direction::ElbowMotion`], as the tracker's wizard asks for it),
    /// blended in and out over [`DIRECTION_BLEND_SECS`]. Everything after the neutral window
    /// is [`FUNCTIONAL_PREFIX_SECS`] later. Applied after [`Motion::with_t_pose`], the step
    /// comes first and the T-pose after it.
    pub fn with_functional_step(mut self) -> Self {
        let motion_secs = FUNCTIONAL_PREFIX_SECS - DIRECTION_BLEND_SECS;
        // The elbow motion draws no pose error (only held poses do).
        let mut unused = SimRng::new(0);
        self.functional_step = Directed::new(
            Direction::ElbowMotion { secs: motion_secs },
            STATIC_SECS,
            0.0,
            &mut unused,
        );
        self
    }

    /// The script.
    pub fn script(&self) -> MotionScript {
        self.script
    }

    /// Length of the script, seconds (it holds its last posture afterwards).
    pub fn duration_secs(&self) -> f64 {
        let prefix = if self.functional_step.is_some() {
            FUNCTIONAL_PREFIX_SECS
        } else {
            0.0
        };
        self.keys.last().map_or(0.0, |k| k.t_secs) + prefix
    }

    /// The pose at `t_secs`. The pelvis stays fixed (the paper's grounded segment), facing
    /// world north-east so that heading is not trivially zero.
    pub fn pose_at(&self, t_secs: f64) -> ScriptPose {
        let Some(step) = &self.functional_step else {
            return self.script_pose_at(t_secs);
        };
        // The script waits in its neutral pose while the step runs, then resumes.
        let script_secs = if t_secs <= STATIC_SECS {
            t_secs
        } else {
            (t_secs - FUNCTIONAL_PREFIX_SECS).max(STATIC_SECS)
        };
        step.apply(t_secs, self.script_pose_at(script_secs))
    }

    /// The script's own pose at `t_secs` (no functional step).
    fn script_pose_at(&self, t_secs: f64) -> ScriptPose {
        let after = self.keys.partition_point(|k| k.t_secs <= t_secs);
        let mut q = match (
            after.checked_sub(1).and_then(|i| self.keys.get(i)),
            self.keys.get(after),
        ) {
            (Some(a), Some(b)) => {
                let s = min_jerk((t_secs - a.t_secs) / (b.t_secs - a.t_secs).max(1e-9));
                core::array::from_fn(|i| a.q[i] + s * (b.q[i] - a.q[i]))
            }
            (Some(a), None) => a.q,
            (None, Some(b)) => b.q,
            (None, None) => [0.0; 11],
        };
        // Sway fades in after the static window so calibration sees a still subject.
        let fade = min_jerk((t_secs - STATIC_SECS) / 0.5);
        for (i, (amp, freq, phase)) in self.sway.iter().enumerate() {
            q[i] += fade * amp * (core::f64::consts::TAU * freq * t_secs + phase).sin();
        }
        ScriptPose {
            world_from_pelvis: so3::exp_quat(&Vector3::new(0.0, 0.0, deg(40.0))),
            joints: JointVariables::from_array(&q),
        }
    }
}

/// What the virtual subject is asked to do next, as a person is by the tracker's wizard
/// ([`crate::rig::PtyRig::direct`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Direction {
    /// Get into `pose` (over [`DIRECTION_BLEND_SECS`]) and hold it still for `secs` from
    /// now, then go back to the script.
    HoldPose {
        /// The pose.
        pose: StaticPose,
        /// Seconds from now until the subject leaves the pose again (the blend in included).
        secs: f64,
    },
    /// Bend and straighten both elbows while swinging the upper arms (the functional step)
    /// for `secs`, then go back to the script.
    ElbowMotion {
        /// Seconds of motion (the blends in and out included).
        secs: f64,
    },
    /// Follow the script (ends a direction early).
    Script,
}

/// How long the subject takes to get into a directed pose or motion, and back, seconds.
pub const DIRECTION_BLEND_SECS: f64 = 1.0;

/// Length of the functional step of [`Motion::with_functional_step`], blends included:
/// 10 s of elbow motion, as the tracker's wizard asks for, and a second to get into it.
pub const FUNCTIONAL_PREFIX_SECS: f64 = 11.0;

/// Sway while holding a directed pose: amplitude (rad) and frequency (Hz). A person never
/// holds perfectly still; about a third of a degree moves the sub-window means by far less
/// than the stillness test allows.
const HOLD_SWAY: (f64, f64) = (0.3 * core::f64::consts::PI / 180.0, 0.35);

/// A direction being followed: the joint variables it puts over the script's, blended in
/// and out.
#[derive(Debug, Clone, PartialEq)]
pub struct Directed {
    kind: DirectedKind,
    start_secs: f64,
    end_secs: f64,
    /// The direction this one replaced, blended out as this one blends in (so that going
    /// from one pose to the next never jumps); dropped once this one is fully in.
    from: Option<Box<Directed>>,
}

#[derive(Debug, Clone, PartialEq)]
enum DirectedKind {
    /// The pose's joint variables, with this request's pose error.
    Hold([f64; JointVariables::COUNT]),
    Elbows,
}

impl Directed {
    /// Starts following `direction` at `now_secs` (any monotonic clock the caller also
    /// passes to [`Directed::apply`]). A held pose is off the ideal one by a random error
    /// drawn from `rng`: each shoulder's flexion, abduction and axial rotation and the
    /// waist's three angles normal with `pose_error_deg` rms (the waist half of it: the trunk
    /// is held better than the arms), each elbow flexed by a half-normal error of that size.
    /// `None` for [`Direction::Script`].
    pub fn new(
        direction: Direction,
        now_secs: f64,
        pose_error_deg: f64,
        rng: &mut SimRng,
    ) -> Option<Self> {
        let sigma = pose_error_deg.max(0.0).to_radians();
        let (kind, secs) = match direction {
            Direction::Script => return None,
            Direction::ElbowMotion { secs } => (DirectedKind::Elbows, secs),
            Direction::HoldPose { pose, secs } => {
                // Any other pose is held as the neutral one (arms hanging).
                let abduction = if matches!(pose, StaticPose::TPose) {
                    core::f64::consts::FRAC_PI_2
                } else {
                    0.0
                };
                let mut q = [0.0; JointVariables::COUNT];
                let w = rng.normal3(0.5 * sigma);
                q[..3].copy_from_slice(&[w.x, w.y, w.z]);
                for side in Side::ALL {
                    let e = rng.normal3(sigma);
                    let s = shoulder_from_angles(side, e.x, abduction + e.y, e.z);
                    let at = if side == Side::Right { 3 } else { 7 };
                    q[at..at + 3].copy_from_slice(&[s.x, s.y, s.z]);
                    q[at + 3] = (rng.normal() * sigma).abs();
                }
                (DirectedKind::Hold(q), secs)
            }
        };
        let secs = if secs.is_finite() { secs.max(0.0) } else { 0.0 };
        Some(Self {
            kind,
            start_secs: now_secs,
            end_secs: now_secs + secs,
            from: None,
        })
    }

    /// This direction, blending in from `previous` (still being followed) instead of from
    /// the script.
    pub fn replacing(mut self, previous: Option<Directed>) -> Self {
        self.from = previous.map(Box::new);
        self
    }

    /// Ends the direction at `now_secs` (it blends back into the script from there), if it
    /// would end later.
    pub fn end_at(&mut self, now_secs: f64) {
        self.end_secs = self.end_secs.min(now_secs.max(self.start_secs));
    }

    /// Forgets the replaced direction once this one is fully in at `t_secs`.
    pub fn prune(&mut self, t_secs: f64) {
        if self.weight(t_secs) >= 1.0 {
            self.from = None;
        }
    }

    /// The direction is over and the subject back on the script at `t_secs`.
    pub fn finished(&self, t_secs: f64) -> bool {
        t_secs >= self.end_secs + DIRECTION_BLEND_SECS
            && self.from.as_ref().is_none_or(|f| f.finished(t_secs))
    }

    /// The weight of the direction over the script at `t_secs`: 0 → 1 over the blend after
    /// the start, 1 → 0 over the blend after the end (minimum-jerk, so rates stay smooth).
    fn weight(&self, t_secs: f64) -> f64 {
        let rise = min_jerk((t_secs - self.start_secs) / DIRECTION_BLEND_SECS);
        let fall = 1.0 - min_jerk((t_secs - self.end_secs) / DIRECTION_BLEND_SECS);
        rise.min(fall)
    }

    /// The directed joint variables at `t_secs` (before blending).
    fn target(&self, t_secs: f64) -> [f64; JointVariables::COUNT] {
        let tau = t_secs - self.start_secs;
        match &self.kind {
            DirectedKind::Hold(q) => {
                let mut q = *q;
                let sway = HOLD_SWAY.0 * (core::f64::consts::TAU * HOLD_SWAY.1 * tau).sin();
                for v in &mut q {
                    *v += sway;
                }
                q
            }
            DirectedKind::Elbows => {
                // Both elbows 0–100° at about 0.4 Hz, out of phase; the upper arms swing
                // forward and out (not in one plane) so the hinge is seen from many
                // directions. No forearm rotation: the model's elbow is one hinge.
                let mut q = [0.0; JointVariables::COUNT];
                let tau_rad = core::f64::consts::TAU * tau;
                for (side, phase) in [(Side::Right, 0.0), (Side::Left, 1.3)] {
                    let flexion = deg(25.0) * (0.17 * tau_rad + phase).sin();
                    let abduction = deg(12.0) * (1.0 - (0.11 * tau_rad + phase).cos());
                    let s = shoulder_from_angles(side, flexion, abduction, 0.0);
                    let at = if side == Side::Right { 3 } else { 7 };
                    q[at..at + 3].copy_from_slice(&[s.x, s.y, s.z]);
                    q[at + 3] = deg(50.0) * (1.0 - (0.4 * tau_rad + phase).cos());
                }
                q
            }
        }
    }

    /// `script` (the script's pose at the same instant) with the direction blended over it.
    pub fn apply(&self, t_secs: f64, script: ScriptPose) -> ScriptPose {
        let script = match &self.from {
            Some(previous) => previous.apply(t_secs, script),
            None => script,
        };
        let w = self.weight(t_secs);
        if w <= 0.0 {
            return script;
        }
        let base = script.joints.to_array();
        let target = self.target(t_secs);
        let q: [f64; JointVariables::COUNT] =
            core::array::from_fn(|i| base[i] + w * (target[i] - base[i]));
        ScriptPose {
            world_from_pelvis: script.world_from_pelvis,
            joints: JointVariables::from_array(&q),
        }
    }
}

/// Default length of a calibration tumble, seconds ("turn it in every direction for 20 s").
pub const TUMBLE_SECS: f64 = 20.0;

/// How long the hand holds the board still at each pause of a tumble, seconds (about; each
/// is drawn within ±0.1 s): long enough for a 0.5 s stillness window to fit anywhere in it.
const TUMBLE_PAUSE_SECS: f64 = 0.75;

/// Speed ramps at the start and end of each turn of a tumble, seconds: a hand speeds up and
/// slows down smoothly, so the accelerometer sees no jolt.
const TUMBLE_RAMP_SECS: f64 = 0.3;

/// Spins of the board about its own z during a tumble's tilt from z up to z down: the
/// spiral's turns 60° apart, as many as fit in 20 s at about 90 °/s.
const TUMBLE_SPIN_TURNS: f64 = 3.0;

/// Turns of the heading (about the vertical) over a whole tumble: the field's horizontal part
/// then sweeps round the board as well, so the field's directions come out even whichever
/// way the person faced at the start.
const TUMBLE_HEADING_TURNS: f64 = 1.0;

/// One turn of a tumble: from one (tilt, spin) to the next, then a pause or none.
#[derive(Debug, Clone, Copy)]
struct TumbleLeg {
    start_secs: f64,
    move_secs: f64,
    /// Tilt about the world-horizontal axis and spin about the board's z, radians.
    from: (f64, f64),
    to: (f64, f64),
    pause_secs: f64,
}

/// A slow tumble of one board in a hand: "turn it in every direction for 20 s".
///
/// `world_from_board = Rz(heading) · Rx(tilt) · Rz(spin)`: the board starts flat (its z
/// up) and tilts steadily on to its back (z down) while spinning three times about its own
/// z, and the person turns round once meanwhile. Gravity then spirals over the whole board
/// frame, and the earth's field sweeps it too, whichever way the person faces. The hand
/// holds still for about 0.75 s at the start, with each of x, y, −x and −y up (within about
/// 30°) round the middle of the tilt, and at the end (the accelerometer's six still
/// orientations); between pauses it turns at one steady rate, about 90 °/s at most, with
/// smooth starts and stops, and sways a couple of centimetres. The seed turns the starting
/// heading and spin, jitters each pause's orientation by a few degrees (a hand is not
/// exact) and its length.
///
/// A 20 s tumble at a human pace cannot pass close to every direction: it hits about 16–22
/// of a cube's 26 face, edge and corner directions with the field, and more with gravity,
/// spread evenly (the mean field direction stays within 0.2 of centre).
#[derive(Debug, Clone)]
pub struct Tumble {
    legs: Vec<TumbleLeg>,
    heading0_rad: f64,
    heading_turn_rad: f64,
    sway: [(f64, f64, f64); 3],
    duration_secs: f64,
}

impl Tumble {
    /// A tumble of about [`TUMBLE_SECS`] drawn from `seed`.
    pub fn new(seed: u64) -> Self {
        Self::with_duration(seed, TUMBLE_SECS)
    }

    /// A tumble lasting `duration_secs` (at least 12 s; a non-finite value gives the
    /// default). The path is the same whatever the length; the pace scales with it: about
    /// 90 °/s at the default 20 s, faster when shorter.
    pub fn with_duration(seed: u64, duration_secs: f64) -> Self {
        let duration_secs = if duration_secs.is_finite() {
            duration_secs.max(12.0)
        } else {
            TUMBLE_SECS
        };
        let mut rng = SimRng::new(seed ^ 0x7_0B1E);
        let quarter = core::f64::consts::FRAC_PI_2;
        let half = core::f64::consts::PI;
        // One spiral from flat (z up) to upside down (z down), TUMBLE_SPIN_TURNS spins about
        // the board's z meanwhile. The spin at mid-tilt falls half way between two quarter
        // turns, so the four pauses round the middle have x, y, −x, −y up, each within
        // about 30° of the tilt's 90°.
        let turns = TUMBLE_SPIN_TURNS;
        let spin0 = quarter * (rng.next_u64() % 4) as f64;
        let spin_offset = 0.5 * quarter - (half * turns).rem_euclid(quarter);
        let on_spiral = |s: f64| {
            (
                half * s,
                spin0 + spin_offset + core::f64::consts::TAU * turns * s,
            )
        };
        let mid_offsets = [-3.0, -1.0, 1.0, 3.0].map(|k| 0.5 + k / (8.0 * turns));
        let mut jitter = || rng.normal() * deg(3.0);
        let waypoints = core::iter::once(0.0)
            .chain(mid_offsets)
            .chain(core::iter::once(1.0))
            .map(|s| {
                let (tilt, spin) = on_spiral(s);
                (tilt + jitter(), spin + jitter(), true)
            })
            .collect::<Vec<_>>();
        let mut pauses: Vec<f64> = waypoints
            .iter()
            .map(|w| {
                if w.2 {
                    TUMBLE_PAUSE_SECS + rng.range(-0.05, 0.05)
                } else {
                    0.0
                }
            })
            .collect();
        // The first pause is the start: the hand holds the board flat before turning it.
        let first_pause = pauses.remove(0);
        let heading_turn_rad = TUMBLE_HEADING_TURNS * core::f64::consts::TAU;
        let heading_per_leg = heading_turn_rad / (waypoints.len() - 1).max(1) as f64;
        // Each leg's fastest turn rate per unit of its progress, rad: with
        // R = Rz(heading)·Rx(tilt)·Rz(spin), |ω|² = tilt'² + spin'² + heading'² +
        // 2·heading'·spin'·cos(tilt).
        let peaks: Vec<f64> = waypoints
            .windows(2)
            .map(|w| {
                let (dtilt, dspin) = (w[1].0 - w[0].0, w[1].1 - w[0].1);
                (0..=16)
                    .map(|k| {
                        let tilt = w[0].0 + dtilt * f64::from(k) / 16.0;
                        (dtilt * dtilt
                            + dspin * dspin
                            + heading_per_leg * heading_per_leg
                            + 2.0 * heading_per_leg * dspin * tilt.cos())
                        .max(0.0)
                        .sqrt()
                    })
                    .fold(0.0, f64::max)
            })
            .collect();
        let moving_secs = duration_secs - first_pause - pauses.iter().sum::<f64>();
        // Every leg cruises at the same peak rate, in the time left after the pauses and the
        // ramps (each ramp covers half its time at cruise speed).
        let ramps = peaks.len() as f64 * TUMBLE_RAMP_SECS;
        let secs_per_rad = (moving_secs - ramps).max(1.0) / peaks.iter().sum::<f64>().max(1e-9);
        let mut legs = Vec::with_capacity(peaks.len());
        let mut t = first_pause;
        for (i, peak) in peaks.iter().enumerate() {
            let move_secs = peak * secs_per_rad + TUMBLE_RAMP_SECS;
            let pause_secs = pauses.get(i).copied().unwrap_or(0.0);
            legs.push(TumbleLeg {
                start_secs: t,
                move_secs,
                from: (waypoints[i].0, waypoints[i].1),
                to: (waypoints[i + 1].0, waypoints[i + 1].1),
                pause_secs,
            });
            t += move_secs + pause_secs;
        }
        let heading0_rad = rng.range(0.0, core::f64::consts::TAU);
        let sway = core::array::from_fn(|_| {
            (
                rng.range(0.01, 0.025),
                rng.range(0.3, 0.6),
                rng.range(0.0, core::f64::consts::TAU),
            )
        });
        Self {
            legs,
            heading0_rad,
            heading_turn_rad,
            sway,
            duration_secs: t,
        }
    }

    /// Length of the tumble, seconds (it holds its last orientation afterwards).
    pub fn duration_secs(&self) -> f64 {
        self.duration_secs
    }

    /// The windows during which the hand holds the board still, seconds from the tumble's
    /// start: the first before any motion, then one after each turn that ends in a pause.
    pub fn pauses_secs(&self) -> Vec<(f64, f64)> {
        let first = self.legs.first().map_or(0.0, |l| l.start_secs);
        core::iter::once((0.0, first))
            .chain(self.legs.iter().filter(|l| l.pause_secs > 0.0).map(|l| {
                let end = l.start_secs + l.move_secs;
                (end, end + l.pause_secs)
            }))
            .collect()
    }

    /// Progress along the tumble at `t_secs`: the leg index plus the fraction of its turn
    /// done, which holds still during pauses (so everything driven by it pauses too).
    fn progress(&self, t_secs: f64) -> (usize, f64) {
        let last = self.legs.len().saturating_sub(1);
        for (i, leg) in self.legs.iter().enumerate() {
            if t_secs < leg.start_secs {
                return (i, 0.0);
            }
            if t_secs < leg.start_secs + leg.move_secs {
                return (i, ramped_fraction(t_secs - leg.start_secs, leg.move_secs));
            }
        }
        (last, 1.0)
    }

    /// The board's orientation `t_secs` after the tumble starts.
    pub fn world_from_board(&self, t_secs: f64) -> Quat {
        let (i, f) = self.progress(t_secs);
        let Some(leg) = self.legs.get(i) else {
            return Quat::identity();
        };
        let tilt = leg.from.0 + f * (leg.to.0 - leg.from.0);
        let spin = leg.from.1 + f * (leg.to.1 - leg.from.1);
        let u = (i as f64 + f) / self.legs.len().max(1) as f64;
        let heading = self.heading0_rad + u * self.heading_turn_rad;
        so3::exp_quat(&Vec3::new(0.0, 0.0, heading))
            * so3::exp_quat(&Vec3::new(tilt, 0.0, 0.0))
            * so3::exp_quat(&Vec3::new(0.0, 0.0, spin))
    }

    /// Where the hand holds the board `t_secs` after the start, relative to where it started
    /// (a sway of a couple of centimetres while it turns, none while it pauses), m.
    pub fn offset_in_world_m(&self, t_secs: f64) -> Vec3 {
        let (i, f) = self.progress(t_secs);
        let u = i as f64 + f;
        let wave = |(amp, cycles, phase): (f64, f64, f64)| {
            amp * ((core::f64::consts::TAU * cycles * u + phase).sin() - phase.sin())
        };
        Vec3::new(wave(self.sway[0]), wave(self.sway[1]), wave(self.sway[2]))
    }
}

/// Fraction of a turn done `tau_secs` into a `move_secs` turn: the speed rises along a
/// half cosine over the first [`TUMBLE_RAMP_SECS`], cruises, and falls symmetrically, so
/// both speed and acceleration are continuous.
fn ramped_fraction(tau_secs: f64, move_secs: f64) -> f64 {
    let r = TUMBLE_RAMP_SECS.min(0.5 * move_secs).max(1e-9);
    let total = move_secs - r;
    let dist = |t: f64| {
        // Distance at unit cruise speed after t of a ramp-up (then cruising).
        if t <= r {
            0.5 * t - r / (2.0 * core::f64::consts::PI) * (core::f64::consts::PI * t / r).sin()
        } else {
            0.5 * r + (t - r)
        }
    };
    let t = tau_secs.clamp(0.0, move_secs);
    let d = if t <= 0.5 * move_secs {
        dist(t)
    } else {
        total - dist(move_secs - t)
    };
    (d / total.max(1e-9)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripts_start_neutral_and_are_continuous() {
        for (script, t_pose) in MotionScript::PAPER
            .into_iter()
            .chain([MotionScript::Random { seed: 3 }])
            .flat_map(|s| [(s, false), (s, true)])
        {
            let m = if t_pose {
                Motion::new(script).with_t_pose(1, 5.0)
            } else {
                Motion::new(script)
            };
            let p0 = m.pose_at(1.0).joints.to_array();
            assert!(p0.iter().all(|v| v.abs() < 1e-12), "{script:?} not neutral");
            let dt = 0.001;
            let mut prev = m.pose_at(0.0).joints.to_array();
            let mut t = dt;
            while t < m.duration_secs() {
                let q = m.pose_at(t).joints.to_array();
                for i in 0..11 {
                    // Less than 6 rad/s on any joint variable.
                    assert!((q[i] - prev[i]).abs() < 6.0 * dt, "{script:?} jumps at {t}");
                }
                prev = q;
                t += dt;
            }
        }
    }

    #[test]
    fn a_t_pose_prefix_holds_the_t_pose_then_replays_the_script_later() {
        let plain = Motion::new(MotionScript::ArmStill);
        let with = Motion::new(MotionScript::ArmStill).with_t_pose(1, 0.0);
        assert!((with.duration_secs() - plain.duration_secs() - T_POSE_PREFIX_SECS).abs() < 1e-12);
        let model = ubk_core::model::BodyModel::from_height(1.75).unwrap();
        let mid = 0.5 * (T_POSE_WINDOW_SECS.0 + T_POSE_WINDOW_SECS.1);
        let p = ubk_core::kinematics::forward(&model, &Quat::identity(), &with.pose_at(mid).joints);
        for side in Side::ALL {
            let arm = (p.elbow_in_world_m[side] - p.shoulder_in_world_m[side]).normalize();
            // Sideways within the sway (about a degree per joint variable).
            assert!(arm.y * side.lateral_sign() > 0.99, "{side:?}: {arm}");
        }
        assert_eq!(with.pose_at(1.0), plain.pose_at(1.0));
        // Keyframes move with the prefix (the sway does not, so compare without it).
        let t = STATIC_SECS + 8.0;
        let a = plain.pose_at(t).joints.shoulder.right;
        let b = with.pose_at(t + T_POSE_PREFIX_SECS).joints.shoulder.right;
        assert!((a - b).norm() < 0.05, "{a} vs {b}");
    }

    #[test]
    fn the_functional_step_bends_both_elbows_then_the_script_resumes_unchanged() {
        let plain = Motion::new(MotionScript::ArmsOverHead);
        let with = Motion::new(MotionScript::ArmsOverHead).with_functional_step();
        let shift = FUNCTIONAL_PREFIX_SECS;
        assert!((with.duration_secs() - plain.duration_secs() - shift).abs() < 1e-12);
        // The neutral window is untouched.
        for t in [0.0, 1.0, STATIC_SECS] {
            assert_eq!(with.pose_at(t), plain.pose_at(t));
        }
        // Both elbows bend well during the step.
        let mut largest = Sides::from_fn(|_| 0.0_f64);
        let mut t = STATIC_SECS;
        while t < STATIC_SECS + shift {
            let j = with.pose_at(t).joints;
            for side in Side::ALL {
                largest[side] = largest[side].max(j.elbow_rad[side]);
            }
            t += 0.05;
        }
        for side in Side::ALL {
            assert!(
                largest[side] > deg(80.0),
                "{side:?}: {}°",
                largest[side].to_degrees()
            );
        }
        // Afterwards the script, exactly, later by the step.
        for t in [STATIC_SECS + 0.5, STATIC_SECS + 4.0, plain.duration_secs()] {
            assert_eq!(with.pose_at(t + shift), plain.pose_at(t), "{t}");
        }
    }

    #[test]
    fn names_parse_back() {
        for script in MotionScript::PAPER {
            assert_eq!(MotionScript::parse(&script.name()), Some(script));
        }
        assert_eq!(MotionScript::parse("c"), Some(MotionScript::ArmsOverHead));
        assert_eq!(
            MotionScript::parse("random-9"),
            Some(MotionScript::Random { seed: 9 })
        );
    }

    #[test]
    fn flexion_points_the_arm_forward() {
        let model = ubk_core::model::BodyModel::from_height(1.75).unwrap();
        let mut q = JointVariables::ZERO;
        q.shoulder.right = shoulder_from_angles(Side::Right, deg(90.0), 0.0, 0.0);
        q.shoulder.left = shoulder_from_angles(Side::Left, 0.0, deg(90.0), 0.0);
        let p = ubk_core::kinematics::forward(&model, &Quat::identity(), &q);
        let r = (p.elbow_in_world_m.right - p.shoulder_in_world_m.right).normalize();
        let l = (p.elbow_in_world_m.left - p.shoulder_in_world_m.left).normalize();
        assert!((r - Vec3::x()).norm() < 1e-9, "right forward: {r}");
        assert!((l - Vec3::y()).norm() < 1e-9, "left out to the left: {l}");
    }
}
