//! Heading from the magnetometer: a rotation about world z only, with magnetic-disturbance
//! rejection.
//!
//! The magnetometer reading is first expressed in the 6D frame (inclination already
//! corrected), so only its horizontal direction is used and a disturbed field can never tilt
//! the estimate. The field is accepted when its norm and dip angle agree with a slowly
//! learned reference; a new reference is adopted only after a disturbance has looked like one
//! steady field for long enough while the sensor moved.

use super::quat::V3;

/// Tunable parameters of the heading corrector, derived from `FusionConfig`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct HeadingParams {
    /// Inverse time constant of the heading correction (1/s).
    pub inv_tau: f32,
    /// Inverse time constant of the short low-pass on the current field's norm and dip (1/s).
    pub inv_current_tau: f32,
    /// Inverse time constant with which the reference follows an accepted field (1/s).
    pub inv_reference_tau: f32,
    /// Largest relative deviation of the field norm from the reference.
    pub norm_tol: f32,
    /// Sine of the largest deviation of the dip angle from the reference.
    pub sin_dip_tol: f32,
    /// The field must be accepted this long before it corrects heading (s).
    pub min_undisturbed_secs: f32,
    /// A steady disturbed field becomes the new reference after this long (s).
    pub new_field_secs: f32,
    /// ...and only if the sensor turned at least this much meanwhile (rad).
    pub new_field_min_turn_rad: f32,
    /// Start-up: the heading time constant is this many times the seconds since the heading
    /// was set, until that reaches the steady `1 / inv_tau`.
    pub start_tau_per_sec: f32,
}

/// A field summary: norm and the unit (horizontal, vertical) direction in the 6D frame.
#[derive(Debug, Clone, Copy)]
struct Field {
    norm: f32,
    horizontal: f32,
    vertical: f32,
}

impl Field {
    const ZERO: Self = Self {
        norm: 0.0,
        horizontal: 0.0,
        vertical: 0.0,
    };

    fn approach(&mut self, to: &Field, k: f32) {
        self.norm += k * (to.norm - self.norm);
        self.horizontal += k * (to.horizontal - self.horizontal);
        self.vertical += k * (to.vertical - self.vertical);
    }

    /// True if `other` agrees with `self` in norm and dip angle.
    fn agrees(&self, other: &Field, p: &HeadingParams) -> bool {
        let dn = other.norm - self.norm;
        let norm_ok = dn < p.norm_tol * self.norm && -dn < p.norm_tol * self.norm;
        // sin(dip_self − dip_other) from the two unit (h, v) directions: no trigonometry.
        let sin_dip = self.horizontal * other.vertical - self.vertical * other.horizontal;
        let dip_ok = sin_dip < p.sin_dip_tol && -sin_dip < p.sin_dip_tol;
        norm_ok && dip_ok
    }
}

/// State of the heading corrector.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Heading {
    /// Heading correction as the half-angle quaternion `(w, z)` of a rotation about world z.
    pub q: [f32; 2],
    /// True once a first field has set the heading.
    pub initialized: bool,
    /// True while the current field is rejected.
    pub disturbed: bool,
    /// Seconds since the first field set the heading (for the start-up gain).
    since_init_secs: f32,
    current: Field,
    reference: Field,
    candidate: Field,
    have_reference: bool,
    undisturbed_secs: f32,
    candidate_secs: f32,
    candidate_turn_rad: f32,
}

impl Heading {
    pub const fn new() -> Self {
        Self {
            q: [1.0, 0.0],
            initialized: false,
            disturbed: false,
            since_init_secs: 0.0,
            current: Field::ZERO,
            reference: Field::ZERO,
            candidate: Field::ZERO,
            have_reference: false,
            undisturbed_secs: 0.0,
            candidate_secs: 0.0,
            candidate_turn_rad: 0.0,
        }
    }

    /// One magnetometer sample `mag_in_6d` (any unit; already rotated into the 6D frame),
    /// `dt_secs` after the previous one, the sensor having turned `turn_rad` meanwhile.
    ///
    /// Until `inclination_settled`, the 6D frame's inclination is still converging (a cold
    /// start, possibly in motion): the field's dip in that frame is wrong by up to the
    /// inclination error, so no field is rejected, and a field that disagrees with the
    /// reference replaces it instead. Rejection starts with the first sample of a settled
    /// inclination.
    pub fn update(
        &mut self,
        mag_in_6d: &V3,
        dt_secs: f32,
        turn_rad: f32,
        inclination_settled: bool,
        p: &HeadingParams,
    ) {
        let hx = mag_in_6d[0];
        let hy = mag_in_6d[1];
        let h_sq = hx * hx + hy * hy;
        let n_sq = h_sq + mag_in_6d[2] * mag_in_6d[2];
        if n_sq <= 0.0 {
            return;
        }
        let n = libm::sqrtf(n_sq);
        let h = libm::sqrtf(h_sq);
        let inv_n = 1.0 / n;
        let measured = Field {
            norm: n,
            horizontal: h * inv_n,
            vertical: mag_in_6d[2] * inv_n,
        };

        if !self.have_reference {
            self.current = measured;
            self.reference = measured;
            self.have_reference = true;
        } else {
            self.current
                .approach(&measured, gain(dt_secs, p.inv_current_tau));
        }

        if !inclination_settled {
            // Measured on BROAD trials cut to start in motion: a reference kept from here
            // (its dip off by the inclination error, up to tens of degrees) rejected the
            // true field for seconds to minutes after the inclination had converged, and the
            // heading stayed where the first, misread fields had put it (up to 150° off).
            // A reference that agrees is kept and refined as in the steady state: at rest
            // (the inclination right from the first window) this is the steady behaviour.
            if self.reference.agrees(&self.current, p) {
                self.reference
                    .approach(&self.current, gain(dt_secs, p.inv_reference_tau));
            } else {
                self.reference = self.current;
            }
            self.disturbed = false;
            self.undisturbed_secs = p.min_undisturbed_secs;
            self.candidate_secs = 0.0;
        } else if self.reference.agrees(&self.current, p) {
            self.undisturbed_secs += dt_secs;
            self.candidate_secs = 0.0;
            if self.undisturbed_secs >= p.min_undisturbed_secs || !self.initialized {
                self.disturbed = false;
                self.reference
                    .approach(&self.current, gain(dt_secs, p.inv_reference_tau));
            }
        } else {
            self.undisturbed_secs = 0.0;
            self.disturbed = true;
            self.track_candidate(dt_secs, turn_rad, p);
        }

        if !self.disturbed && h > 0.0 {
            self.correct(hx, hy, h, dt_secs, p);
        }
    }

    /// Follows a steady disturbed field; adopts it as the new reference when it has stayed
    /// steady long enough while the sensor turned (a field that only looks steady because
    /// the sensor is still proves nothing).
    fn track_candidate(&mut self, dt_secs: f32, turn_rad: f32, p: &HeadingParams) {
        if self.candidate_secs > 0.0 && self.candidate.agrees(&self.current, p) {
            self.candidate_secs += dt_secs;
            self.candidate_turn_rad += turn_rad;
            self.candidate
                .approach(&self.current, gain(dt_secs, p.inv_reference_tau));
        } else {
            self.candidate = self.current;
            self.candidate_secs = dt_secs;
            self.candidate_turn_rad = 0.0;
        }
        if self.candidate_secs >= p.new_field_secs
            && self.candidate_turn_rad >= p.new_field_min_turn_rad
        {
            self.reference = self.candidate;
            self.candidate_secs = 0.0;
            self.undisturbed_secs = p.min_undisturbed_secs;
            self.disturbed = false;
        }
    }

    /// Turns the heading a fraction of the way so that the horizontal field points north
    /// (+y of ENU).
    fn correct(&mut self, hx: f32, hy: f32, h: f32, dt_secs: f32, p: &HeadingParams) {
        // Current heading as a full-angle rotation (c, s) about z, from the half angle.
        let (w, z) = (self.q[0], self.q[1]);
        let c = w * w - z * z;
        let s = 2.0 * w * z;
        // Horizontal field in the world frame.
        let vx = c * hx - s * hy;
        let vy = s * hx + c * hy;
        if !self.initialized {
            // Exact: the half-way quaternion turning v onto +y is normalize(|v| + v_y, v_x)
            // about z.
            let qw = h + vy;
            let qz = vx;
            let m_sq = qw * qw + qz * qz;
            if m_sq <= 0.0 {
                // Field points exactly south: turn by π.
                self.q = [-z, w];
            } else {
                let k = 1.0 / libm::sqrtf(m_sq);
                self.q = [(w * qw - z * qz) * k, (w * qz + z * qw) * k];
            }
            self.initialized = true;
            self.since_init_secs = 0.0;
            return;
        }
        // Start-up: a time constant proportional to the time t since the heading was set
        // (`start_tau_per_sec · t`), until it reaches the steady one. With factor 1 this is
        // the running mean of the heading errors (gain 1/n), which keeps the first ones at
        // weight 1/n; but those were measured while the inclination, and with it the
        // field's horizontal direction, was still wrong (at a cold start in motion, by up
        // to 150° of heading). Factor 0.5 weights each error by its time since the start
        // (a mean with linearly growing weights), so the first ones fade as 1/t².
        self.since_init_secs += dt_secs;
        let tau_start = p.start_tau_per_sec * self.since_init_secs;
        let k = if tau_start * p.inv_tau < 1.0 {
            let k = dt_secs / tau_start;
            if k > 1.0 { 1.0 } else { k }
        } else {
            gain(dt_secs, p.inv_tau)
        };
        // Heading error δ = atan2(v_x, v_y); near zero (the steady case) sin δ = v_x / h is
        // the error to within δ³/6, which only changes the gain slightly.
        let sin_delta = vx / h;
        let delta = if vy > 0.0 && sin_delta < 0.3 && sin_delta > -0.3 {
            sin_delta
        } else {
            libm::atan2f(vx, vy)
        };
        let half = 0.5 * k * delta;
        let (dw, dz) = if half < 0.1 && half > -0.1 {
            (1.0 - 0.5 * half * half, half)
        } else {
            (libm::cosf(half), libm::sinf(half))
        };
        let nw = w * dw - z * dz;
        let nz = w * dz + z * dw;
        // Renormalise (Newton step about 1; exact to f32 resolution here).
        let m_sq = nw * nw + nz * nz;
        let r = 0.5 * (3.0 - m_sq);
        self.q = [nw * r, nz * r];
    }
}

/// First-order low-pass gain for a step `dt` and inverse time constant `inv_tau`:
/// `dt/tau` capped at 1.
///
/// The forward-Euler form: for `dt ≪ tau` it equals `1 − exp(−dt/tau)` to first order, and
/// it needs no transcendental call at the magnetometer's variable rate.
pub(crate) fn gain(dt_secs: f32, inv_tau: f32) -> f32 {
    let k = dt_secs * inv_tau;
    if k > 1.0 { 1.0 } else { k }
}
