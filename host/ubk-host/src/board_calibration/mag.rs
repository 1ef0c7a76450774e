//! Magnetometer hard- and soft-iron calibration: an ellipsoid fit of the raw counts from a
//! slow tumble ("turn it in every direction for 20 s").
//!
//! The board's own iron turns the sphere the earth's field traces as the board turns into an
//! ellipsoid, `counts = S·field + offset` with `S` symmetric. The fit is a general quadric by
//! linear least squares (the eigenvector of the smallest eigenvalue of the 10×10 scatter of
//! `[x², y², z², 2xy, 2xz, 2yz, 2x, 2y, 2z, 1]`, on samples centred and scaled first so the
//! matrix stays well conditioned); its centre is the hard-iron offset, and the symmetric
//! square root of its shape is `S⁻¹` up to scale. The scale is chosen so the corrected
//! field's radius is the samples' mean field norm in counts: `M` stays close to identity and
//! the board keeps its units. The board then applies `M·(counts − offset)`.
//!
//! Before a fit is accepted, its coverage (how many of 26 directions the corrected field
//! visited, how evenly, and whether in more than one plane) and its residual (how far the
//! corrected norms stray from a sphere) are checked; each refusal says what to do.

use super::first_non_finite;
use nalgebra::{Matrix3, SMatrix, SVector, SymmetricEigen, Vector3};

/// Number of direction bins of the coverage check: the directions of a cube's 6 faces, 12
/// edges and 8 corners, each sample counting for the nearest.
pub const DIRECTION_BINS: usize = 26;

/// Samples a bin needs to count as covered (one stray sample is not a visit).
const MIN_HITS_PER_BIN: usize = 2;

/// What a fit must reach to be accepted. The defaults suit a 20 s tumble at 50 Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagFitLimits {
    /// Fewest samples (a 20 s tumble at 50 Hz gives 1000).
    pub min_samples: usize,
    /// Fewest of the [`DIRECTION_BINS`] directions covered. A hemisphere covers about 17,
    /// a 20 s tumble at a human pace about 17–22: coverage is also checked by
    /// [`MagFitLimits::max_balance`].
    pub min_directions_covered: usize,
    /// Largest length of the mean corrected direction: 0 for an even cover, 0.5 for a
    /// hemisphere.
    pub max_balance: f64,
    /// Smallest eigenvalue of the directions' mean outer product: 1/3 for an even cover, 0
    /// when the board only turned about one axis.
    pub min_direction_spread: f64,
    /// Largest residual, % (RMS of the corrected norm's deviation from the fitted radius).
    pub max_residual_pct: f64,
    /// Largest ratio of the ellipsoid's longest to shortest axis: a board's own iron bends
    /// its field by a few %, far less.
    pub max_axis_ratio: f64,
}

impl Default for MagFitLimits {
    fn default() -> Self {
        Self {
            min_samples: 200,
            min_directions_covered: 15,
            max_balance: 0.3,
            min_direction_spread: 0.1,
            max_residual_pct: 2.0,
            max_axis_ratio: 1.5,
        }
    }
}

/// How good a fit is: coverage and residual.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagFitQuality {
    /// Samples fitted.
    pub samples: usize,
    /// Direction bins holding at least two corrected samples, of [`DIRECTION_BINS`].
    pub directions_covered: usize,
    /// Length of the mean corrected unit direction (0 = even, 0.5 = a hemisphere).
    pub balance: f64,
    /// Smallest eigenvalue of the corrected unit directions' mean outer product (1/3 =
    /// even in every direction, 0 = all in one plane).
    pub smallest_direction_spread: f64,
    /// RMS of the corrected norm's relative deviation from the fitted radius, %.
    pub residual_pct: f64,
    /// Relative standard deviation of the raw counts' norm, % (what the board sees
    /// uncalibrated).
    pub norm_spread_before_pct: f64,
    /// Relative standard deviation of the corrected norm, %.
    pub norm_spread_after_pct: f64,
    /// The fitted ellipsoid's longest over shortest axis.
    pub axis_ratio: f64,
}

/// An accepted magnetometer calibration, in the board's counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagFit {
    /// Hard-iron offset, counts.
    pub offset_counts: Vector3<f64>,
    /// Symmetric soft-iron correction `M`, close to identity (dimensionless).
    pub soft_iron: Matrix3<f64>,
    /// Radius of the corrected field, counts (the samples' mean field norm about the
    /// offset).
    pub field_norm_counts: f64,
    /// Coverage and residual.
    pub quality: MagFitQuality,
}

impl MagFit {
    /// The corrected reading, `M·(counts − offset)`, counts.
    pub fn correct(&self, counts: &Vector3<f64>) -> Vector3<f64> {
        self.soft_iron * (counts - self.offset_counts)
    }
}

/// Why a tumble's readings gave no calibration, each with what to do.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum MagFitError {
    /// Not enough samples to fit.
    #[error(
        "too few samples: {got} magnetometer readings, need {need}; tumble the board slowly in every direction for 20 s"
    )]
    TooFewSamples {
        /// Samples given.
        got: usize,
        /// Samples needed.
        need: usize,
    },
    /// A sample is NaN or infinite.
    #[error(
        "magnetometer reading {index} is not a number: the recording is damaged; record the tumble again"
    )]
    NotFinite {
        /// Index of the first bad sample.
        index: usize,
    },
    /// The readings fit no ellipsoid.
    #[error(
        "the magnetometer readings do not lie on an ellipsoid: the board barely turned, or something magnetic moved near it; tumble it again, away from metal"
    )]
    NotAnEllipsoid,
    /// Too few directions visited.
    #[error(
        "only {covered} of {bins} directions covered: turn the board upside down and on each side"
    )]
    PoorCoverage {
        /// Bins covered.
        covered: usize,
        /// Bins in all.
        bins: usize,
    },
    /// The directions lean to one side.
    #[error(
        "the readings cover one side only (mean direction {balance:.2} off centre, limit {limit:.2}): turn the board upside down and on each side, not only one half"
    )]
    OneSided {
        /// The fit's balance.
        balance: f64,
        /// The limit.
        limit: f64,
    },
    /// The board turned about one axis only.
    #[error(
        "the board turned about one axis only (direction spread {spread:.2} < {limit:.2}): turn it over in every direction, not only round"
    )]
    Flat {
        /// The fit's smallest direction spread.
        spread: f64,
        /// The limit.
        limit: f64,
    },
    /// The corrected norms stray too far from a sphere.
    #[error(
        "residual {residual_pct:.1} % > {limit_pct:.1} %: a magnetic disturbance nearby? move away from metal, magnets and speakers and tumble again"
    )]
    Residual {
        /// The fit's residual, %.
        residual_pct: f64,
        /// The limit, %.
        limit_pct: f64,
    },
    /// The ellipsoid is far more distorted than a board's own iron makes it.
    #[error(
        "the fit's axes differ by a factor {ratio:.2} (limit {limit:.2}): more than a board's own iron; a magnet close by, or too little turning; tumble it again, away from metal"
    )]
    TooDistorted {
        /// Longest over shortest axis.
        ratio: f64,
        /// The limit.
        limit: f64,
    },
}

/// Fits hard and soft iron to raw magnetometer counts with the default limits. See the
/// module docs.
pub fn fit(samples_counts: &[Vector3<f64>]) -> Result<MagFit, MagFitError> {
    fit_with(samples_counts, &MagFitLimits::default())
}

/// Fits hard and soft iron to raw magnetometer counts (missing-reading markers removed by
/// the caller) and accepts the fit only within `limits`.
pub fn fit_with(
    samples_counts: &[Vector3<f64>],
    limits: &MagFitLimits,
) -> Result<MagFit, MagFitError> {
    // Ten quadric coefficients need well over ten samples whatever the limits say.
    let need = limits.min_samples.max(20);
    if samples_counts.len() < need {
        return Err(MagFitError::TooFewSamples {
            got: samples_counts.len(),
            need,
        });
    }
    if let Some(index) = first_non_finite(samples_counts) {
        return Err(MagFitError::NotFinite { index });
    }
    let (offset_counts, shape) =
        fit_ellipsoid(samples_counts).ok_or(MagFitError::NotAnEllipsoid)?;
    let eigen = SymmetricEigen::new(shape);
    let (lo, hi) = eigen
        .eigenvalues
        .iter()
        .fold((f64::INFINITY, 0.0_f64), |(lo, hi), &l| {
            (lo.min(l), hi.max(l))
        });
    let sqrt_shape = eigen.eigenvectors
        * Matrix3::from_diagonal(&eigen.eigenvalues.map(f64::sqrt))
        * eigen.eigenvectors.transpose();
    let n = samples_counts.len() as f64;
    let field_norm_counts = samples_counts
        .iter()
        .map(|m| (m - offset_counts).norm())
        .sum::<f64>()
        / n;
    let soft_iron = sqrt_shape * field_norm_counts;
    // Semi-axes go as 1/√eigenvalue.
    let axis_ratio = (hi / lo).sqrt();
    let corrected: Vec<Vector3<f64>> = samples_counts
        .iter()
        .map(|m| soft_iron * (m - offset_counts))
        .collect();
    let quality = quality(samples_counts, &corrected, field_norm_counts, axis_ratio);
    let all_finite = soft_iron.iter().all(|v| v.is_finite())
        && [
            quality.balance,
            quality.smallest_direction_spread,
            quality.residual_pct,
            quality.norm_spread_after_pct,
            axis_ratio,
        ]
        .iter()
        .all(|v| v.is_finite());
    if !all_finite || field_norm_counts <= 0.0 {
        return Err(MagFitError::NotAnEllipsoid);
    }
    if quality.directions_covered < limits.min_directions_covered {
        return Err(MagFitError::PoorCoverage {
            covered: quality.directions_covered,
            bins: DIRECTION_BINS,
        });
    }
    if quality.balance > limits.max_balance {
        return Err(MagFitError::OneSided {
            balance: quality.balance,
            limit: limits.max_balance,
        });
    }
    if quality.smallest_direction_spread < limits.min_direction_spread {
        return Err(MagFitError::Flat {
            spread: quality.smallest_direction_spread,
            limit: limits.min_direction_spread,
        });
    }
    if quality.residual_pct > limits.max_residual_pct {
        return Err(MagFitError::Residual {
            residual_pct: quality.residual_pct,
            limit_pct: limits.max_residual_pct,
        });
    }
    if axis_ratio > limits.max_axis_ratio {
        return Err(MagFitError::TooDistorted {
            ratio: axis_ratio,
            limit: limits.max_axis_ratio,
        });
    }
    Ok(MagFit {
        offset_counts,
        soft_iron,
        field_norm_counts,
        quality,
    })
}

/// The least-squares quadric through `samples`, as its centre and the positive-definite
/// shape `Q` with `(m − centre)ᵀ·Q·(m − centre) = 1`, or `None` if it is no ellipsoid.
fn fit_ellipsoid(samples: &[Vector3<f64>]) -> Option<(Vector3<f64>, Matrix3<f64>)> {
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<Vector3<f64>>() / n;
    let scale = (samples
        .iter()
        .map(|m| (m - mean).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt();
    if !scale.is_finite() || scale <= 1e-9 {
        return None;
    }
    let mut scatter = SMatrix::<f64, 10, 10>::zeros();
    for m in samples {
        let p = (m - mean) / scale;
        let d = SVector::<f64, 10>::from_column_slice(&[
            p.x * p.x,
            p.y * p.y,
            p.z * p.z,
            2.0 * p.x * p.y,
            2.0 * p.x * p.z,
            2.0 * p.y * p.z,
            2.0 * p.x,
            2.0 * p.y,
            2.0 * p.z,
            1.0,
        ]);
        scatter += d * d.transpose();
    }
    let eigen = SymmetricEigen::new(scatter);
    let smallest = eigen.eigenvalues.imin();
    let v = eigen.eigenvectors.column(smallest);
    let a = Matrix3::new(v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2]);
    let b = Vector3::new(v[6], v[7], v[8]);
    let centre = -(a.try_inverse()? * b);
    let k = centre.dot(&(a * centre)) - v[9];
    if !k.is_finite() || k.abs() <= 1e-12 {
        return None;
    }
    let shape = a / k;
    let positive = SymmetricEigen::new(shape)
        .eigenvalues
        .iter()
        .all(|&l| l > 0.0 && l.is_finite());
    if !positive {
        return None;
    }
    // Back from the scaled coordinates: p = (m − mean)/scale.
    Some((mean + centre * scale, shape / (scale * scale)))
}

/// The 26 bin directions: a cube's faces, edges and corners.
fn bin_directions() -> [Vector3<f64>; DIRECTION_BINS] {
    let mut dirs = [Vector3::zeros(); DIRECTION_BINS];
    let mut next = 0;
    for i in -1..=1_i32 {
        for j in -1..=1_i32 {
            for k in -1..=1_i32 {
                if (i, j, k) == (0, 0, 0) {
                    continue;
                }
                if let Some(slot) = dirs.get_mut(next) {
                    *slot = Vector3::new(f64::from(i), f64::from(j), f64::from(k)).normalize();
                }
                next += 1;
            }
        }
    }
    dirs
}

/// How many of the 26 direction bins hold at least two of `directions` (unit vectors).
pub(crate) fn bins_covered(directions: &[Vector3<f64>]) -> usize {
    let bins = bin_directions();
    let mut hits = [0usize; DIRECTION_BINS];
    for u in directions {
        let mut best = (0, f64::NEG_INFINITY);
        for (i, b) in bins.iter().enumerate() {
            let dot = b.dot(u);
            if dot > best.1 {
                best = (i, dot);
            }
        }
        if let Some(h) = hits.get_mut(best.0) {
            *h += 1;
        }
    }
    hits.iter().filter(|&&h| h >= MIN_HITS_PER_BIN).count()
}

/// Relative standard deviation of `values`, % (0 for none or a zero mean).
fn relative_sd_pct(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let n = values.clone().count() as f64;
    if n == 0.0 {
        return 0.0;
    }
    let mean = values.clone().sum::<f64>() / n;
    let var = values.map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    if mean > 0.0 {
        100.0 * var.sqrt() / mean
    } else {
        0.0
    }
}

fn quality(
    raw: &[Vector3<f64>],
    corrected: &[Vector3<f64>],
    radius: f64,
    axis_ratio: f64,
) -> MagFitQuality {
    let n = corrected.len() as f64;
    let directions: Vec<Vector3<f64>> = corrected
        .iter()
        .filter_map(|y| y.try_normalize(1e-12))
        .collect();
    let balance = (directions.iter().sum::<Vector3<f64>>() / n).norm();
    let outer = directions
        .iter()
        .map(|u| u * u.transpose())
        .sum::<Matrix3<f64>>()
        / n;
    let smallest_direction_spread = SymmetricEigen::new(outer).eigenvalues.min();
    let residual_pct = 100.0
        * (corrected
            .iter()
            .map(|y| (y.norm() / radius - 1.0).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
    MagFitQuality {
        samples: corrected.len(),
        directions_covered: bins_covered(&directions),
        balance,
        smallest_direction_spread,
        residual_pct,
        norm_spread_before_pct: relative_sd_pct(raw.iter().map(|m| m.norm())),
        norm_spread_after_pct: relative_sd_pct(corrected.iter().map(|y| y.norm())),
        axis_ratio,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use ubk_sim::rng::SimRng;

    /// A board's distortion: symmetric soft iron `s` (near identity) and an offset, counts.
    #[derive(Debug, Clone, Copy)]
    struct Iron {
        soft: Matrix3<f64>,
        offset: Vector3<f64>,
        radius: f64,
    }

    fn iron_strategy() -> impl Strategy<Value = Iron> {
        (
            prop::array::uniform3(-0.06..0.06_f64),
            prop::array::uniform3(-0.03..0.03_f64),
            prop::array::uniform3(-160.0..160.0_f64),
            450.0..750.0_f64,
        )
            .prop_map(|(d, c, o, radius)| Iron {
                soft: Matrix3::new(
                    1.0 + d[0],
                    c[2],
                    c[1],
                    c[2],
                    1.0 + d[1],
                    c[0],
                    c[1],
                    c[0],
                    1.0 + d[2],
                ),
                offset: Vector3::from(o),
                radius,
            })
    }

    /// A uniformly random unit vector.
    fn direction(rng: &mut SimRng) -> Vector3<f64> {
        loop {
            if let Some(u) = rng.normal3(1.0).try_normalize(1e-6) {
                return u;
            }
        }
    }

    /// Readings of a field of the iron's radius along `directions`, with white noise of
    /// `noise_counts` and rounding to whole counts when `noise_counts > 0`.
    fn readings(
        iron: &Iron,
        dirs: &[Vector3<f64>],
        noise_counts: f64,
        rng: &mut SimRng,
    ) -> Vec<Vector3<f64>> {
        dirs.iter()
            .map(|u| {
                let m = iron.soft * (u * iron.radius) + iron.offset;
                if noise_counts > 0.0 {
                    (m + rng.normal3(noise_counts)).map(f64::round)
                } else {
                    m
                }
            })
            .collect()
    }

    /// How far `fit.soft_iron · soft` is from a multiple of identity (relative), and the
    /// offset's error, counts.
    fn recovery_errors(fit: &MagFit, iron: &Iron) -> (f64, f64) {
        let product = fit.soft_iron * iron.soft;
        let scale = product.trace() / 3.0;
        let shape_error = (product / scale - Matrix3::identity()).amax();
        (shape_error, (fit.offset_counts - iron.offset).amax())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn noise_free_full_tumbles_recover_the_iron_exactly(iron in iron_strategy(), seed in 0u64..1000) {
            let mut rng = SimRng::new(seed);
            let dirs: Vec<_> = (0..600).map(|_| direction(&mut rng)).collect();
            let fit = fit(&readings(&iron, &dirs, 0.0, &mut rng)).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let (shape_error, offset_error) = recovery_errors(&fit, &iron);
            prop_assert!(shape_error < 1e-8, "{shape_error}");
            prop_assert!(offset_error < 1e-6, "{offset_error}");
            prop_assert!(fit.quality.residual_pct < 1e-8);
            prop_assert_eq!(fit.quality.directions_covered, DIRECTION_BINS);
            // The board's units stay: M's scale is about one.
            let scale = (fit.soft_iron.determinant()).cbrt();
            prop_assert!((scale - 1.0).abs() < 0.1, "{scale}");
        }

        #[test]
        fn noisy_full_tumbles_recover_the_iron_within_the_noise(iron in iron_strategy(), seed in 0u64..1000) {
            let mut rng = SimRng::new(seed);
            // The HMC5843's ~2 mG rms at 1300 counts/G, over a 20 s tumble at 50 Hz.
            let dirs: Vec<_> = (0..1000).map(|_| direction(&mut rng)).collect();
            let fit = fit(&readings(&iron, &dirs, 2.6, &mut rng)).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let (shape_error, offset_error) = recovery_errors(&fit, &iron);
            prop_assert!(shape_error < 0.004, "{shape_error}");
            prop_assert!(offset_error < 1.0, "{offset_error}");
            prop_assert!(fit.quality.residual_pct < 1.0);
            prop_assert!(fit.quality.norm_spread_after_pct < fit.quality.norm_spread_before_pct);
        }

        #[test]
        fn a_tumble_over_one_hemisphere_is_refused(iron in iron_strategy(), seed in 0u64..1000) {
            let mut rng = SimRng::new(seed);
            let pole = direction(&mut rng);
            let dirs: Vec<_> = (0..1000)
                .map(|_| {
                    let u = direction(&mut rng);
                    if u.dot(&pole) < 0.0 { -u } else { u }
                })
                .collect();
            let result = fit(&readings(&iron, &dirs, 2.6, &mut rng));
            prop_assert!(
                matches!(result, Err(MagFitError::PoorCoverage { .. } | MagFitError::OneSided { .. })),
                "{result:?}"
            );
        }

        #[test]
        fn a_disturbance_during_the_tumble_is_refused(iron in iron_strategy(), seed in 0u64..1000) {
            let mut rng = SimRng::new(seed);
            let dirs: Vec<_> = (0..1000).map(|_| direction(&mut rng)).collect();
            let mut samples = readings(&iron, &dirs, 2.6, &mut rng);
            // Steel nearby for 40 % of the tumble: a world-fixed extra field changes the
            // field's norm there by 8 %.
            let disturbed = Iron { radius: iron.radius * 1.08, ..iron };
            samples[300..700].copy_from_slice(&readings(&disturbed, &dirs[300..700], 2.6, &mut rng));
            let result = fit(&samples);
            prop_assert!(matches!(result, Err(MagFitError::Residual { .. })), "{result:?}");
        }
    }

    #[test]
    fn turning_about_one_axis_only_is_refused() {
        let iron = Iron {
            soft: Matrix3::identity(),
            offset: Vector3::new(40.0, -20.0, 10.0),
            radius: 600.0,
        };
        let mut rng = SimRng::new(1);
        // The board flat on a table, turned round: the field sweeps a cone.
        let dirs: Vec<_> = (0..1000)
            .map(|i| {
                let a = f64::from(i) * 0.02;
                Vector3::new(0.6 * a.cos(), 0.6 * a.sin(), -0.8)
            })
            .collect();
        let result = fit(&readings(&iron, &dirs, 2.6, &mut rng));
        assert!(result.is_err(), "{result:?}");
    }

    #[test]
    fn too_few_and_bad_samples_are_refused_with_the_reason() {
        let few = vec![Vector3::new(1.0, 2.0, 3.0); 50];
        let err = fit(&few).unwrap_err();
        assert_eq!(err, MagFitError::TooFewSamples { got: 50, need: 200 });
        assert!(err.to_string().starts_with("too few samples"), "{err}");
        let mut rng = SimRng::new(2);
        let mut bad: Vec<_> = (0..300).map(|_| direction(&mut rng) * 500.0).collect();
        bad[17].y = f64::NAN;
        assert_eq!(fit(&bad).unwrap_err(), MagFitError::NotFinite { index: 17 });
    }

    #[test]
    fn refusals_read_as_advice() {
        let coverage = MagFitError::PoorCoverage {
            covered: 9,
            bins: 26,
        };
        assert_eq!(
            coverage.to_string(),
            "only 9 of 26 directions covered: turn the board upside down and on each side"
        );
        let residual = MagFitError::Residual {
            residual_pct: 4.1,
            limit_pct: 2.0,
        };
        assert!(
            residual
                .to_string()
                .starts_with("residual 4.1 % > 2.0 %: a magnetic disturbance nearby?")
        );
    }
}
