//! The screenshot check of the 3D view's overlaps: the tracker, showing a fixed pose
//! (`--test-pose`), writes what each pixel of the view should show (a CPU rendering of the
//! same scene and camera with a depth buffer, [`crate::raster`]); the screenshot of the real
//! view is then compared against it pixel by pixel (`--compare-view`).
//!
//! Pixels are compared by colour class, not value: the GL view shades every part, but
//! shading scales a part's colour, which keeps its hue and saturation, and each body part
//! has its own hue. Pixels within [`EDGE_PX`] of an edge of the reference are not compared
//! (outlines fall a pixel either way), nor the head, hands and sensors (skin and the boxes'
//! greys and axis colours are not told apart from the limbs by hue).
//!
//! What fails: background or dark pixels inside the body (the old view's black stripes where
//! capsules overlap), a part seen where another should be (a wrong order), and above all the
//! trunk seen where a forearm crosses in front of it.

use crate::raster::{Order, PartImage, rasterise};
use crate::scene::{Part, SceneGeometry, segment_colour};
use glam::Mat4;
use std::path::{Path, PathBuf};
use ubk_core::model::Segment;

/// Pixels this close to a change of label in the reference are not compared.
pub const EDGE_PX: usize = 2;

/// The largest share of the body's pixels that may look like background.
pub const MAX_HOLE_FRACTION: f64 = 0.01;
/// The largest number of compared pixels whose class differs from the reference, as a
/// share of the body's compared pixels.
pub const MAX_MISMATCH_FRACTION: f64 = 0.01;
/// The largest share of the forearms' pixels in front of the trunk that may show another
/// class (the trunk through them, mostly).
pub const MAX_CROSSING_MISS_FRACTION: f64 = 0.03;
/// The fewest forearm-over-trunk pixels a reference must have for the check to mean
/// anything.
pub const MIN_CROSSING_PX: usize = 100;

/// A colour class the check tells apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Class {
    /// Nothing drawn: the background, the floor grid (grey).
    Background,
    /// Pelvis and torso (the shoulder bar too).
    Trunk,
    /// A limb segment.
    Limb(Segment),
}

/// What the reference says one pixel shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Label {
    /// A class, and whether it is a forearm with the trunk right behind it.
    Expect {
        /// The class expected.
        class: Class,
        /// A forearm in front of the trunk (without the forearms, the trunk would show).
        over_trunk: bool,
    },
    /// Not compared: the head, the hands, the sensors.
    Ignore,
}

impl Label {
    /// The byte the label is stored as in the reference PGM: a grey level, so that the
    /// reference can also be looked at.
    pub fn to_byte(self) -> u8 {
        let code: u8 = match self {
            Label::Expect { class, over_trunk } => match (class, over_trunk) {
                (Class::Background, _) => 0,
                (Class::Trunk, _) => 1,
                (Class::Limb(Segment::UpperArmR), _) => 2,
                (Class::Limb(Segment::ForearmR), false) => 3,
                (Class::Limb(Segment::UpperArmL), _) => 4,
                (Class::Limb(Segment::ForearmL), false) => 5,
                (Class::Limb(Segment::ForearmR), true) => 6,
                (Class::Limb(Segment::ForearmL), true) => 7,
                // Not produced by `reference` (the pelvis and torso are the trunk).
                (Class::Limb(_), _) => 1,
            },
            Label::Ignore => 8,
        };
        code * 30
    }

    /// The label a byte of the reference PGM stands for.
    pub fn from_byte(b: u8) -> Option<Self> {
        let e = |class, over_trunk| Some(Label::Expect { class, over_trunk });
        match b {
            0 => e(Class::Background, false),
            30 => e(Class::Trunk, false),
            60 => e(Class::Limb(Segment::UpperArmR), false),
            90 => e(Class::Limb(Segment::ForearmR), false),
            120 => e(Class::Limb(Segment::UpperArmL), false),
            150 => e(Class::Limb(Segment::ForearmL), false),
            180 => e(Class::Limb(Segment::ForearmR), true),
            210 => e(Class::Limb(Segment::ForearmL), true),
            240 => Some(Label::Ignore),
            _ => None,
        }
    }
}

/// An image of labels (row-major, top row first).
#[derive(Debug, Clone, PartialEq)]
pub struct LabelImage {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// One label per pixel.
    pub labels: Vec<Label>,
}

/// An 8-bit RGB image (row-major, top row first).
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// One colour per pixel.
    pub pixels: Vec<[u8; 3]>,
}

/// Why the check could not run.
#[derive(Debug, thiserror::Error)]
pub enum ViewCheckError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A file is not the image it should be.
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        what: String,
    },
    /// The screenshot and the reference differ in size.
    #[error(
        "the screenshot is {shot_w}×{shot_h} pixels but the reference {ref_w}×{ref_h}: crop the \
         screenshot to the UBK_VIEW3D_RECT the tracker printed"
    )]
    SizeMismatch {
        /// Screenshot width.
        shot_w: usize,
        /// Screenshot height.
        shot_h: usize,
        /// Reference width.
        ref_w: usize,
        /// Reference height.
        ref_h: usize,
    },
}

fn is_forearm(s: Segment) -> bool {
    matches!(s, Segment::ForearmR | Segment::ForearmL)
}

/// The part's class, `None` for what is not compared.
fn class_of(part: Part) -> Option<Class> {
    match part {
        Part::Segment(Segment::Pelvis | Segment::Torso) => Some(Class::Trunk),
        Part::Segment(s) => Some(Class::Limb(s)),
        Part::Head | Part::Hand(_) | Part::Sensor(_) | Part::SensorAxis(..) => None,
    }
}

/// What the view should show at each pixel of a `width` × `height` view of `g` through
/// `clip_from_world`: rendered twice with a depth buffer, with and without the forearms
/// (and their sensors), so that forearm pixels with the trunk right behind are known.
pub fn reference(
    g: &SceneGeometry,
    clip_from_world: Mat4,
    width: usize,
    height: usize,
) -> LabelImage {
    let full = rasterise(
        g,
        clip_from_world,
        width,
        height,
        Order::DepthBuffer,
        |_| true,
    );
    let without = rasterise(
        g,
        clip_from_world,
        width,
        height,
        Order::DepthBuffer,
        |p| !matches!(p, Part::Segment(s) | Part::Sensor(s) | Part::SensorAxis(s, _) if is_forearm(s)),
    );
    labels_of(&full, Some(&without))
}

/// The labels of a rendering; `without_forearms` marks the forearms over the trunk.
fn labels_of(full: &PartImage, without_forearms: Option<&PartImage>) -> LabelImage {
    let labels = full
        .parts
        .iter()
        .enumerate()
        .map(|(i, p)| match p {
            None => Label::Expect {
                class: Class::Background,
                over_trunk: false,
            },
            Some(part) => match class_of(*part) {
                None => Label::Ignore,
                Some(class) => {
                    let behind = without_forearms.and_then(|w| w.parts.get(i).copied().flatten());
                    let over_trunk = matches!(class, Class::Limb(s) if is_forearm(s))
                        && behind.and_then(class_of) == Some(Class::Trunk);
                    Label::Expect { class, over_trunk }
                }
            },
        })
        .collect();
    LabelImage {
        width: full.width,
        height: full.height,
        labels,
    }
}

/// Hue (degrees, 0–360) and saturation (chroma / max, 0–1) of a colour.
fn hue_sat(rgb: [u8; 3]) -> (f32, f32) {
    let [r, g, b] = rgb.map(f32::from);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let c = max - min;
    if c <= 0.0 {
        return (0.0, 0.0);
    }
    let h = if max == r {
        ((g - b) / c).rem_euclid(6.0)
    } else if max == g {
        (b - r) / c + 2.0
    } else {
        (r - g) / c + 4.0
    };
    (60.0 * h, c / max)
}

/// Below this chroma (of 255) a pixel is grey: background, grid, or a stripe.
const MIN_CHROMA: u8 = 16;
/// The farthest a pixel's hue may be from its class's, degrees.
const MAX_HUE_DEG: f32 = 10.0;

/// The class a screenshot pixel's colour is, `None` when it is none of them (skin, a
/// sensor's axis, something unexpected).
pub fn classify(rgb: [u8; 3]) -> Option<Class> {
    let chroma = rgb.iter().max().copied().unwrap_or(0) - rgb.iter().min().copied().unwrap_or(0);
    if chroma < MIN_CHROMA {
        return Some(Class::Background);
    }
    let (h, s) = hue_sat(rgb);
    let candidates = Segment::ALL.map(|seg| {
        let class = class_of(Part::Segment(seg)).unwrap_or(Class::Trunk);
        let c = segment_colour(seg);
        (class, hue_sat([c.r(), c.g(), c.b()]))
    });
    let mut best: Option<(Class, f32)> = None;
    for (class, (ch, cs)) in candidates {
        let d = (h - ch).abs();
        let d = d.min(360.0 - d);
        // Shading keeps the saturation; skin has the forearm's hue but not its saturation.
        if d <= MAX_HUE_DEG && s >= 0.6 * cs && best.is_none_or(|(_, bd)| d < bd) {
            best = Some((class, d));
        }
    }
    best.map(|(c, _)| c)
}

/// What the comparison found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ViewCheckReport {
    /// Pixels compared (away from edges, not ignored).
    pub compared_px: usize,
    /// Compared pixels whose class differs from the reference.
    pub mismatched_px: usize,
    /// Compared pixels where the reference shows the body.
    pub body_px: usize,
    /// Body pixels that look like background (holes, dark stripes).
    pub hole_px: usize,
    /// Compared pixels where the reference shows a forearm in front of the trunk.
    pub crossing_px: usize,
    /// Crossing pixels that show something else (the trunk through the forearm, mostly).
    pub crossing_miss_px: usize,
}

fn fraction(n: usize, of: usize) -> f64 {
    if of == 0 { 1.0 } else { n as f64 / of as f64 }
}

impl ViewCheckReport {
    /// What failed, one sentence each; empty when the view passed.
    pub fn failures(&self) -> Vec<String> {
        let mut f = Vec::new();
        if self.crossing_px < MIN_CROSSING_PX {
            f.push(format!(
                "the reference has only {} pixels of forearm in front of the trunk (at least \
                 {MIN_CROSSING_PX} needed): the pose or camera does not test the overlap",
                self.crossing_px
            ));
        }
        let holes = fraction(self.hole_px, self.body_px);
        if holes > MAX_HOLE_FRACTION {
            f.push(format!(
                "{:.1} % of the body's pixels look like background (holes or dark stripes; at \
                 most {:.1} %)",
                100.0 * holes,
                100.0 * MAX_HOLE_FRACTION
            ));
        }
        let miss = fraction(self.crossing_miss_px, self.crossing_px);
        if miss > MAX_CROSSING_MISS_FRACTION {
            f.push(format!(
                "{:.1} % of the forearms in front of the trunk show something else (the trunk \
                 drawn over them?; at most {:.1} %)",
                100.0 * miss,
                100.0 * MAX_CROSSING_MISS_FRACTION
            ));
        }
        let mismatched = fraction(self.mismatched_px, self.body_px);
        if mismatched > MAX_MISMATCH_FRACTION {
            f.push(format!(
                "pixels showing another part than the depth-buffered reference: {:.1} % of \
                 the body's (at most {:.1} %)",
                100.0 * mismatched,
                100.0 * MAX_MISMATCH_FRACTION
            ));
        }
        f
    }

    /// One line of figures, for the log.
    pub fn summary(&self) -> String {
        format!(
            "compared {} px, body {} px: {:.2} % of that differ, {:.2} % holes; forearms over \
             the trunk {} px, {:.2} % not forearm",
            self.compared_px,
            self.body_px,
            100.0 * fraction(self.mismatched_px, self.body_px),
            100.0 * fraction(self.hole_px, self.body_px),
            self.crossing_px,
            100.0 * fraction(self.crossing_miss_px, self.crossing_px),
        )
    }
}

/// Compares a screenshot of the view against the reference of the same size.
pub fn compare(reference: &LabelImage, shot: &RgbImage) -> Result<ViewCheckReport, ViewCheckError> {
    let (w, h) = (reference.width, reference.height);
    if (shot.width, shot.height) != (w, h)
        || reference.labels.len() != w * h
        || shot.pixels.len() != w * h
    {
        return Err(ViewCheckError::SizeMismatch {
            shot_w: shot.width,
            shot_h: shot.height,
            ref_w: w,
            ref_h: h,
        });
    }
    let mut r = ViewCheckReport::default();
    let e = EDGE_PX;
    for y in e..h.saturating_sub(e) {
        'pixel: for x in e..w.saturating_sub(e) {
            let label = reference.labels[y * w + x];
            let Label::Expect { class, over_trunk } = label else {
                continue;
            };
            for yy in y - e..=y + e {
                for xx in x - e..=x + e {
                    if reference.labels[yy * w + xx] != label {
                        continue 'pixel;
                    }
                }
            }
            let seen = classify(shot.pixels[y * w + x]);
            r.compared_px += 1;
            if seen != Some(class) {
                r.mismatched_px += 1;
            }
            if class != Class::Background {
                r.body_px += 1;
                if seen == Some(Class::Background) {
                    r.hole_px += 1;
                }
            }
            if over_trunk {
                r.crossing_px += 1;
                if seen != Some(class) {
                    r.crossing_miss_px += 1;
                }
            }
        }
    }
    Ok(r)
}

impl LabelImage {
    /// The image as a binary PGM (each label's grey level, [`Label::to_byte`]).
    pub fn to_pgm(&self) -> Vec<u8> {
        let mut out = format!("P5\n{} {}\n255\n", self.width, self.height).into_bytes();
        out.extend(self.labels.iter().map(|l| l.to_byte()));
        out
    }

    /// Reads a PGM written by [`Self::to_pgm`]; `path` names the file in errors.
    pub fn from_pgm(bytes: &[u8], path: &Path) -> Result<Self, ViewCheckError> {
        let (w, h, data) = netpbm(bytes, b"P5", 1, path)?;
        let labels = data
            .iter()
            .map(|b| Label::from_byte(*b))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| {
                format_error(
                    path,
                    "a grey level that is no label: not a reference written by --view-reference",
                )
            })?;
        Ok(Self {
            width: w,
            height: h,
            labels,
        })
    }
}

impl RgbImage {
    /// Reads a binary PPM with 8-bit samples (`convert shot.png ppm:-`); `path` names the
    /// file in errors.
    pub fn from_ppm(bytes: &[u8], path: &Path) -> Result<Self, ViewCheckError> {
        let (w, h, data) = netpbm(bytes, b"P6", 3, path)?;
        let pixels = data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        Ok(Self {
            width: w,
            height: h,
            pixels,
        })
    }
}

fn format_error(path: &Path, what: &str) -> ViewCheckError {
    ViewCheckError::Format {
        path: path.to_path_buf(),
        what: what.to_string(),
    }
}

/// Parses a binary netpbm header (`magic`, width, height, maxval 255; `#` comments) and
/// returns the size and exactly `width × height × channels` bytes of data.
fn netpbm<'a>(
    bytes: &'a [u8],
    magic: &[u8],
    channels: usize,
    path: &Path,
) -> Result<(usize, usize, &'a [u8]), ViewCheckError> {
    let kind = if channels == 1 {
        "PGM (P5)"
    } else {
        "PPM (P6)"
    };
    if !bytes.starts_with(magic) {
        return Err(format_error(path, &format!("not a binary {kind} image")));
    }
    let mut pos = magic.len();
    let mut fields = [0usize; 3];
    for field in &mut fields {
        loop {
            match bytes.get(pos) {
                Some(b'#') => {
                    while bytes.get(pos).is_some_and(|b| *b != b'\n') {
                        pos += 1;
                    }
                }
                Some(b) if b.is_ascii_whitespace() => pos += 1,
                _ => break,
            }
        }
        let start = pos;
        while bytes.get(pos).is_some_and(u8::is_ascii_digit) {
            pos += 1;
        }
        *field = std::str::from_utf8(&bytes[start..pos])
            .ok()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| format_error(path, &format!("a broken {kind} header")))?;
    }
    let [w, h, maxval] = fields;
    if maxval != 255 {
        return Err(format_error(
            path,
            &format!("{kind} with maximum value {maxval}; write 8-bit samples (-depth 8)"),
        ));
    }
    // One whitespace byte ends the header.
    pos += 1;
    let len = w
        .checked_mul(h)
        .and_then(|n| n.checked_mul(channels))
        .ok_or_else(|| format_error(path, "an image too large"))?;
    let data = bytes
        .get(pos..)
        .filter(|d| d.len() == len)
        .ok_or_else(|| format_error(path, &format!("{kind} data is not {w}×{h} pixels long")))?;
    Ok((w, h, data))
}

fn read(path: &Path) -> Result<Vec<u8>, ViewCheckError> {
    std::fs::read(path).map_err(|source| ViewCheckError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `reference` to `path` as a PGM.
pub fn write_reference(reference: &LabelImage, path: &Path) -> Result<(), ViewCheckError> {
    std::fs::write(path, reference.to_pgm()).map_err(|source| ViewCheckError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Compares the screenshot PPM at `shot` against the reference PGM at `reference`.
pub fn compare_files(shot: &Path, reference: &Path) -> Result<ViewCheckReport, ViewCheckError> {
    let r = LabelImage::from_pgm(&read(reference)?, reference)?;
    let s = RgbImage::from_ppm(&read(shot)?, shot)?;
    compare(&r, &s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::build_scene;
    use crate::test_pose::TestPose;
    use crate::ui::VIEW_BACKGROUND;
    use egui::Color32;
    use ubk_core::model::BodyModel;

    // The size of the view in the tracker's 1280 × 800 window.
    const W: usize = 888;
    const H: usize = 364;

    fn scene_and_clip() -> (SceneGeometry, Mat4) {
        let model = BodyModel::from_height(1.75).unwrap();
        let pose = TestPose::ArmsCrossed;
        let g = build_scene(&pose.frame(&model), &model, -0.9);
        (g, pose.camera().clip_from_world(W as f32 / H as f32))
    }

    fn colour_of(part: Option<Part>) -> Color32 {
        match part {
            None => VIEW_BACKGROUND,
            Some(Part::Segment(s)) => segment_colour(s),
            Some(Part::Head | Part::Hand(_)) => Color32::from_rgb(225, 200, 175),
            Some(Part::Sensor(_)) => Color32::from_rgb(60, 60, 70),
            Some(Part::SensorAxis(_, 0)) => Color32::from_rgb(230, 50, 50),
            Some(Part::SensorAxis(_, 1)) => Color32::from_rgb(50, 200, 50),
            Some(Part::SensorAxis(..)) => Color32::from_rgb(60, 110, 240),
        }
    }

    /// A "screenshot" of a rendering: each part's colour, shaded darker to the right and
    /// down (as the view's lighting scales colours), the background as the view's.
    fn shaded(img: &PartImage) -> RgbImage {
        let pixels = (0..img.width * img.height)
            .map(|i| {
                let (x, y) = (i % img.width, i / img.width);
                let c = colour_of(img.parts[i]);
                let k = if img.parts[i].is_some() {
                    1.0 - 0.6 * ((x + y) as f32 / (img.width + img.height) as f32)
                } else {
                    1.0
                };
                [c.r(), c.g(), c.b()].map(|v| (f32::from(v) * k).round() as u8)
            })
            .collect();
        RgbImage {
            width: img.width,
            height: img.height,
            pixels,
        }
    }

    #[test]
    fn each_part_colour_is_its_class_at_any_shade_and_skin_and_grey_are_not() {
        for s in Segment::ALL {
            let c = segment_colour(s);
            for k in [0.3f32, 0.6, 1.0] {
                let rgb = [c.r(), c.g(), c.b()].map(|v| (f32::from(v) * k).round() as u8);
                let want = class_of(Part::Segment(s));
                assert_eq!(classify(rgb), want, "{s:?} at {k}");
            }
        }
        assert_eq!(classify([225, 200, 175]), None, "skin");
        assert_eq!(classify([24, 26, 32]), Some(Class::Background));
        assert_eq!(classify([110, 110, 110]), Some(Class::Background), "grid");
        assert_eq!(
            classify([0, 0, 0]),
            Some(Class::Background),
            "a black stripe"
        );
    }

    #[test]
    fn a_depth_buffered_rendering_passes() {
        let (g, clip) = scene_and_clip();
        let reference = reference(&g, clip, W, H);
        let img = rasterise(&g, clip, W, H, Order::DepthBuffer, |_| true);
        let r = compare(&reference, &shaded(&img)).unwrap();
        assert!(
            r.failures().is_empty(),
            "{:?} {}",
            r.failures(),
            r.summary()
        );
        assert!(r.crossing_px >= MIN_CROSSING_PX, "{}", r.summary());
        assert_eq!(r.mismatched_px, 0, "{}", r.summary());
    }

    /// The old view's faults fail the check: the painter's algorithm (whole triangles back
    /// to front, no depth buffer) on the crossed arms, and dark stripes inside the body.
    #[test]
    fn the_painter_and_stripes_fail() {
        let (g, clip) = scene_and_clip();
        let reference = reference(&g, clip, W, H);
        let painter = rasterise(&g, clip, W, H, Order::BackToFront, |_| true);
        let r = compare(&reference, &shaded(&painter)).unwrap();
        println!("painter: {}", r.summary());
        assert!(
            !r.failures().is_empty(),
            "the painter passed: {}",
            r.summary()
        );

        let depth = rasterise(&g, clip, W, H, Order::DepthBuffer, |_| true);
        let mut striped = shaded(&depth);
        for (i, px) in striped.pixels.iter_mut().enumerate() {
            let (x, y) = (i % W, i / W);
            if depth.parts[i] == Some(Part::Segment(Segment::Torso)) && (x + y) % 12 < 2 {
                *px = [8, 8, 8];
            }
        }
        let r = compare(&reference, &striped).unwrap();
        assert!(
            r.failures().iter().any(|f| f.contains("holes")),
            "{:?} {}",
            r.failures(),
            r.summary()
        );
    }

    #[test]
    fn the_trunk_over_the_forearms_fails() {
        let (g, clip) = scene_and_clip();
        let reference = reference(&g, clip, W, H);
        let depth = rasterise(&g, clip, W, H, Order::DepthBuffer, |_| true);
        let trunk_on_top = PartImage {
            parts: reference
                .labels
                .iter()
                .zip(&depth.parts)
                .map(|(l, p)| match l {
                    Label::Expect {
                        over_trunk: true, ..
                    } => Some(Part::Segment(Segment::Torso)),
                    _ => *p,
                })
                .collect(),
            ..depth
        };
        let r = compare(&reference, &shaded(&trunk_on_top)).unwrap();
        assert!(
            r.failures()
                .iter()
                .any(|f| f.contains("in front of the trunk")),
            "{:?}",
            r.failures()
        );
    }

    #[test]
    fn a_pose_without_a_crossing_is_not_a_test() {
        let model = BodyModel::from_height(1.75).unwrap();
        let f = TestPose::ArmsCrossed.frame(&model);
        let mut straight = f;
        straight.pose = ubk_core::kinematics::forward(
            &model,
            &ubk_core::types::Quat::identity(),
            &ubk_core::kinematics::JointVariables::ZERO,
        );
        let g = build_scene(&straight, &model, -0.9);
        let (_, clip) = scene_and_clip();
        let reference = reference(&g, clip, W, H);
        let img = rasterise(&g, clip, W, H, Order::DepthBuffer, |_| true);
        let r = compare(&reference, &shaded(&img)).unwrap();
        assert!(
            r.failures().iter().any(|f| f.contains("does not test")),
            "{:?}",
            r.failures()
        );
    }

    #[test]
    fn files_round_trip_and_bad_files_name_themselves() {
        let (g, clip) = scene_and_clip();
        let reference = reference(&g, clip, 40, 30);
        let p = Path::new("ref.pgm");
        assert_eq!(
            LabelImage::from_pgm(&reference.to_pgm(), p).unwrap(),
            reference
        );
        let ppm = b"P6\n# made by hand\n2 1\n255\n\x01\x02\x03\x04\x05\x06";
        let img = RgbImage::from_ppm(ppm, Path::new("a.ppm")).unwrap();
        assert_eq!(img.pixels, vec![[1, 2, 3], [4, 5, 6]]);
        for (bytes, what) in [
            (&b"P3\n2 1\n255\n1 2 3 4 5 6"[..], "not a binary"),
            (&b"P6\n2 1\n65535\n"[..], "maximum value"),
            (&b"P6\n2 1\n255\n\x01\x02"[..], "pixels long"),
            (&b"P6\nx 1\n255\n"[..], "broken"),
        ] {
            let e = RgbImage::from_ppm(bytes, Path::new("shot.ppm"))
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("shot.ppm: ") && e.contains(what), "{e}");
        }
        let e = LabelImage::from_pgm(b"P5\n1 1\n255\n\x07", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("ref.pgm") && e.contains("no label"), "{e}");
        let small = RgbImage {
            width: 1,
            height: 1,
            pixels: vec![[0; 3]],
        };
        let e = compare(&reference, &small).unwrap_err().to_string();
        assert!(e.contains("UBK_VIEW3D_RECT"), "{e}");
        let e = compare_files(
            Path::new("/nonexistent/shot.ppm"),
            Path::new("/nonexistent/ref.pgm"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("/nonexistent/ref.pgm: "), "{e}");
    }
}
