//! The body panel's model: a height, the segment lengths it suggests (each editable), and
//! the TOML body-model file of `ubk_core::model::file`.

use serde::{Deserialize, Serialize};
use ubk_core::model::file::BodyModelFile;
use ubk_core::model::{BodyModel, ModelError, Side, ratios};
use ubk_core::types::Vec3;

/// Editable body dimensions, metres. Persisted with the settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BodyDims {
    /// Body height.
    pub height_m: f64,
    /// Shoulder (biacromial) width, between the two shoulder joint centres.
    pub shoulder_width_m: f64,
    /// Shoulder joint centres above the waist joint.
    pub torso_len_m: f64,
    /// Waist joint above the hip centres (the pelvis origin).
    pub pelvis_len_m: f64,
    /// Shoulder to elbow.
    pub upper_arm_len_m: f64,
    /// Elbow to wrist.
    pub forearm_len_m: f64,
    /// Wrist to fingertip (drawing only).
    pub hand_len_m: f64,
}

impl Default for BodyDims {
    fn default() -> Self {
        Self::from_height(1.75)
    }
}

/// Why a body file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum BodyFileError {
    /// The TOML did not parse.
    #[error("body-model file: {0}")]
    Parse(#[from] toml::de::Error),
    /// The TOML could not be written.
    #[error("body-model file: {0}")]
    Write(#[from] toml::ser::Error),
    /// The model is not valid.
    #[error("body model: {0}")]
    Model(#[from] ModelError),
}

impl BodyDims {
    /// Every length multiplied by `factor` (the height already being the new one): a height
    /// change carries the user's proportions over. A factor that is not a positive number
    /// changes nothing.
    pub fn scaled_to(&self, factor: f64) -> Self {
        if !(factor.is_finite() && factor > 0.0) {
            return *self;
        }
        Self {
            height_m: self.height_m,
            shoulder_width_m: self.shoulder_width_m * factor,
            torso_len_m: self.torso_len_m * factor,
            pelvis_len_m: self.pelvis_len_m * factor,
            upper_arm_len_m: self.upper_arm_len_m * factor,
            forearm_len_m: self.forearm_len_m * factor,
            hand_len_m: self.hand_len_m * factor,
        }
    }

    /// The lengths `BodyModel::from_height` would use (Drillis & Contini ratios).
    pub fn from_height(height_m: f64) -> Self {
        let h = height_m;
        Self {
            height_m: h,
            shoulder_width_m: ratios::SHOULDER_WIDTH * h,
            torso_len_m: (ratios::SHOULDER_HEIGHT - ratios::HIP_HEIGHT - ratios::WAIST_ABOVE_HIP)
                * h,
            pelvis_len_m: ratios::WAIST_ABOVE_HIP * h,
            upper_arm_len_m: ratios::UPPER_ARM * h,
            forearm_len_m: ratios::FOREARM * h,
            hand_len_m: ratios::HAND * h,
        }
    }

    /// The dimensions of a model (the height is kept from `height_m`).
    pub fn from_model(height_m: f64, model: &BodyModel) -> Self {
        let r = &model.arms[Side::Right];
        let l = &model.arms[Side::Left];
        Self {
            height_m,
            shoulder_width_m: (l.shoulder_in_torso_m - r.shoulder_in_torso_m).norm(),
            torso_len_m: 0.5 * (l.shoulder_in_torso_m.z + r.shoulder_in_torso_m.z),
            pelvis_len_m: model.waist_in_pelvis_m.norm(),
            upper_arm_len_m: r.elbow_in_upper_arm_m.norm(),
            forearm_len_m: r.wrist_in_forearm_m.norm(),
            hand_len_m: (r.hand_tip_in_forearm_m - r.wrist_in_forearm_m).norm(),
        }
    }

    /// The body model: `BodyModel::from_height` with these lengths applied (identity mounts;
    /// the calibration finds the real ones).
    pub fn to_model(&self) -> Result<BodyModel, ModelError> {
        let mut m = BodyModel::from_height(self.height_m)?;
        let lengths = [
            self.shoulder_width_m,
            self.torso_len_m,
            self.pelvis_len_m,
            self.upper_arm_len_m,
            self.forearm_len_m,
            self.hand_len_m,
        ];
        if lengths
            .iter()
            .any(|l| !(l.is_finite() && (0.0..=2.0).contains(l)))
        {
            return Err(ModelError::NotFinite);
        }
        m.waist_in_pelvis_m = Vec3::new(0.0, 0.0, self.pelvis_len_m);
        m.neck_in_torso_m = Vec3::new(0.0, 0.0, self.torso_len_m);
        for side in Side::ALL {
            let a = &mut m.arms[side];
            a.shoulder_in_torso_m = Vec3::new(
                0.0,
                side.lateral_sign() * 0.5 * self.shoulder_width_m,
                self.torso_len_m,
            );
            a.elbow_in_upper_arm_m = Vec3::new(0.0, 0.0, -self.upper_arm_len_m);
            a.wrist_in_forearm_m = Vec3::new(0.0, 0.0, -self.forearm_len_m);
            a.hand_tip_in_forearm_m = Vec3::new(0.0, 0.0, -(self.forearm_len_m + self.hand_len_m));
        }
        m.validate()?;
        Ok(m)
    }

    /// The TOML body-model file for these dimensions.
    pub fn to_toml(&self) -> Result<String, BodyFileError> {
        let model = self.to_model()?;
        Ok(toml::to_string_pretty(&BodyModelFile::from_model(
            self.height_m,
            &model,
        ))?)
    }

    /// Dimensions read from a TOML body-model file.
    pub fn from_toml(text: &str) -> Result<Self, BodyFileError> {
        let file: BodyModelFile = toml::from_str(text)?;
        let model = file.to_model()?;
        Ok(Self::from_model(file.height_m, &model))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn height_gives_the_same_model_as_the_core() {
        let dims = BodyDims::from_height(1.8);
        let ours = dims.to_model().unwrap();
        let core = BodyModel::from_height(1.8).unwrap();
        assert!(
            (ours.arms.left.elbow_in_upper_arm_m - core.arms.left.elbow_in_upper_arm_m).norm()
                < 1e-12
        );
        assert!(
            (ours.arms.right.shoulder_in_torso_m - core.arms.right.shoulder_in_torso_m).norm()
                < 1e-12
        );
        assert!((ours.waist_in_pelvis_m - core.waist_in_pelvis_m).norm() < 1e-12);
    }

    #[test]
    fn toml_round_trip_keeps_edited_lengths() {
        let mut dims = BodyDims::from_height(1.7);
        dims.upper_arm_len_m = 0.35;
        dims.forearm_len_m = 0.27;
        let text = dims.to_toml().unwrap();
        let back = BodyDims::from_toml(&text).unwrap();
        assert!((back.upper_arm_len_m - 0.35).abs() < 1e-9);
        assert!((back.forearm_len_m - 0.27).abs() < 1e-9);
        assert!((back.shoulder_width_m - dims.shoulder_width_m).abs() < 1e-9);
    }

    #[test]
    fn bad_lengths_are_errors() {
        let mut dims = BodyDims::from_height(1.7);
        dims.forearm_len_m = f64::NAN;
        assert!(dims.to_model().is_err());
        assert!(BodyDims::from_toml("height_m = 'tall'").is_err());
    }
}
