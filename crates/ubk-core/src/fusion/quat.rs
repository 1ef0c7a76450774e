//! The few quaternion and vector operations the filter needs, as plain `f32` code.
//!
//! Written out by hand (no nalgebra, no `f32` methods) so that every target performs the same
//! operations in the same order: the firmware and the host compute identical bits. Square
//! roots go through `libm`.

/// A 3-vector of `f32`.
pub(crate) type V3 = [f32; 3];

/// Scalar-first Hamilton quaternion `[w, x, y, z]`, private to the filter.
pub(crate) type Q = [f32; 4];

/// The identity rotation.
pub(crate) const Q_IDENTITY: Q = [1.0, 0.0, 0.0, 0.0];

/// Hamilton product `a ⊗ b`.
pub(crate) fn mul(a: &Q, b: &Q) -> Q {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Conjugate (the inverse of a unit quaternion).
pub(crate) fn conj(q: &Q) -> Q {
    [q[0], -q[1], -q[2], -q[3]]
}

/// Cross product `a × b`.
pub(crate) fn cross(a: &V3, b: &V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Dot product.
pub(crate) fn dot(a: &V3, b: &V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Rotates `v` by the unit quaternion `q`: `q ⊗ (0, v) ⊗ q*`, as
/// `v + w·t + q_v × t` with `t = 2 q_v × v` (15 multiplications, 15 additions).
pub(crate) fn rotate(q: &Q, v: &V3) -> V3 {
    let qv = [q[1], q[2], q[3]];
    let c = cross(&qv, v);
    let t = [2.0 * c[0], 2.0 * c[1], 2.0 * c[2]];
    let u = cross(&qv, &t);
    [
        v[0] + q[0] * t[0] + u[0],
        v[1] + q[0] * t[1] + u[1],
        v[2] + q[0] * t[2] + u[2],
    ]
}

/// Rotates `v` by the inverse of the unit quaternion `q`.
pub(crate) fn rotate_inv(q: &Q, v: &V3) -> V3 {
    rotate(&conj(q), v)
}

/// Normalises a quaternion whose norm is already close to one (after a product of unit
/// quaternions, |q|² = 1 + ε with ε of the order of the f32 epsilon).
///
/// One Newton step for `1/sqrt(s)` about `s = 1`, `(3 − s)/2`, leaves a relative error of
/// order ε², far below f32 resolution, for a handful of multiplications instead of a
/// square root and a division. Falls back to the exact form when the norm is far from one.
pub(crate) fn renormalize(q: &Q) -> Q {
    let s = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    let k = if s > 0.99 && s < 1.01 {
        0.5 * (3.0 - s)
    } else if s > 0.0 {
        1.0 / libm::sqrtf(s)
    } else {
        return Q_IDENTITY;
    };
    [q[0] * k, q[1] * k, q[2] * k, q[3] * k]
}

/// `exp` of half a rotation vector: the unit quaternion of the rotation `θ = ω·dt`.
///
/// Below 0.2 rad of half angle the Taylor series of `cos` and `sin(x)/x` to fourth order are
/// exact to f32 resolution (the next terms are below 1e-7), so no trigonometric call runs per
/// sample; larger steps use `libm`.
pub(crate) fn exp_rotation(theta: &V3) -> Q {
    let hx = 0.5 * theta[0];
    let hy = 0.5 * theta[1];
    let hz = 0.5 * theta[2];
    let h2 = hx * hx + hy * hy + hz * hz;
    let (c, s) = if h2 < 0.04 {
        let c = 1.0 - h2 * (0.5 - h2 * (1.0 / 24.0));
        let s = 1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0));
        (c, s)
    } else {
        let h = libm::sqrtf(h2);
        (libm::cosf(h), libm::sinf(h) / h)
    };
    [c, hx * s, hy * s, hz * s]
}

/// Euclidean norm.
pub(crate) fn norm(v: &V3) -> f32 {
    libm::sqrtf(dot(v, v))
}

/// The unit quaternion of smallest angle that turns the direction of `v` onto `+z`.
///
/// `normalize(|v| + v_z, v_y, −v_x, 0)`; the half-way construction avoids trigonometry.
/// When `v` is within 1e-3 rad of `+z` (every steady window) the vector part is
/// `(v_y, −v_x) / 2v_z` and `w = 1 − (x² + y²)/2`: the same to a relative 3e-7 in angle,
/// with one division instead of two square roots and a division.
/// Returns `None` if `v` is zero or points exactly down (no unique shortest rotation: the
/// caller then rotates by π about x).
pub(crate) fn align_to_z(v: &V3) -> Option<Q> {
    let near = 1e-3 * v[2];
    if v[0] < near && v[0] > -near && v[1] < near && v[1] > -near {
        // `near > 0` here, so v_z > 0.
        let inv = 0.5 / v[2];
        let x = v[1] * inv;
        let y = -v[0] * inv;
        return Some([1.0 - 0.5 * (x * x + y * y), x, y, 0.0]);
    }
    let n = norm(v);
    if n <= 0.0 {
        return None;
    }
    let w = n + v[2];
    let s2 = w * w + v[0] * v[0] + v[1] * v[1];
    if w <= 1e-6 * n || s2 <= 0.0 {
        return None;
    }
    let k = 1.0 / libm::sqrtf(s2);
    Some([w * k, v[1] * k, -v[0] * k, 0.0])
}

/// Rotates `v` by a tilt quaternion `q = (w, x, y, 0)` (no z part, as the tilt corrections
/// are). Steady corrections are tiny (|x|, |y| < 1e-3): then the first-order form
/// `v + θ × v` with `θ = 2 (x, y, 0)` differs from the exact rotation by less than |θ|²/2
/// (5e-7 relative), far below the filter's noise, for a third of the operations. Larger
/// corrections (start-up) take the exact rotation.
pub(crate) fn turn_by_tilt(q: &Q, v: &V3) -> V3 {
    if is_small_tilt(q) {
        let tx = 2.0 * q[1];
        let ty = 2.0 * q[2];
        [
            v[0] + ty * v[2],
            v[1] - tx * v[2],
            v[2] + (tx * v[1] - ty * v[0]),
        ]
    } else {
        rotate(q, v)
    }
}

/// True for a tilt quaternion `(w, x, y, 0)` with |x|, |y| < 1e-3 (an angle below 0.16°).
pub(crate) fn is_small_tilt(q: &Q) -> bool {
    let small = 1e-3;
    q[1] < small && q[1] > -small && q[2] < small && q[2] > -small && q[3] == 0.0
}
