//! How the plots tell their lines apart: a fixed colour per angle (unticking one never
//! recolours the others), different colours for the right and left wrists, and lines broken
//! where an angle wraps at ±180° instead of a vertical wall across the plot.

use egui::Color32;

/// One colour per clinical angle, in `history::CLINICAL_LABELS` order; right and left of the
/// same joint share a hue family but differ in lightness and hue enough to tell apart.
pub const ANGLE_COLOURS: [Color32; 7] = [
    Color32::from_rgb(240, 200, 80),  // trunk flexion: yellow
    Color32::from_rgb(190, 140, 240), // trunk lateral bending: violet
    Color32::from_rgb(160, 160, 160), // trunk axial rotation: grey
    Color32::from_rgb(235, 80, 70),   // shoulder elevation R: red
    Color32::from_rgb(250, 150, 60),  // elbow flexion R: orange
    Color32::from_rgb(70, 150, 245),  // shoulder elevation L: blue
    Color32::from_rgb(70, 210, 200),  // elbow flexion L: cyan
];

/// Wrist line colours, `[side][axis]`, right first, axes x, y, z: warm for the right wrist,
/// cool for the left, so the legend tells them apart by colour as well as by name.
pub const WRIST_COLOURS: [[Color32; 3]; 2] = [
    [
        Color32::from_rgb(235, 80, 70),
        Color32::from_rgb(250, 160, 60),
        Color32::from_rgb(240, 220, 90),
    ],
    [
        Color32::from_rgb(70, 150, 245),
        Color32::from_rgb(70, 210, 200),
        Color32::from_rgb(170, 130, 245),
    ],
];

/// A jump between neighbouring samples larger than this is a wrap of the angle (±180°),
/// not motion: at 200 Hz no joint turns that far in one sample, degrees.
pub const WRAP_JUMP_DEG: f64 = 180.0;

/// Splits `points` (`[t, value]`) into runs between which the value jumps by more than
/// `max_jump`, so that a wrapping angle is drawn as separate lines and not as a wall.
pub fn split_at_jumps(points: &[[f64; 2]], max_jump: f64) -> Vec<Vec<[f64; 2]>> {
    let mut runs: Vec<Vec<[f64; 2]>> = Vec::new();
    let mut current: Vec<[f64; 2]> = Vec::new();
    for p in points {
        if let Some(last) = current.last()
            && (p[1] - last[1]).abs() > max_jump
        {
            runs.push(std::mem::take(&mut current));
        }
        current.push(*p);
    }
    if !current.is_empty() {
        runs.push(current);
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_line_has_its_own_colour() {
        let mut all: Vec<Color32> = ANGLE_COLOURS.to_vec();
        for (i, a) in all.iter().enumerate() {
            assert!(!all[i + 1..].contains(a), "angle colour {i} repeats");
        }
        all = WRIST_COLOURS.iter().flatten().copied().collect();
        for (i, a) in all.iter().enumerate() {
            assert!(!all[i + 1..].contains(a), "wrist colour {i} repeats");
        }
    }

    #[test]
    fn a_wrap_at_180_breaks_the_line() {
        let pts = [[0.0, 170.0], [0.1, 179.0], [0.2, -178.0], [0.3, -170.0]];
        let runs = split_at_jumps(&pts, WRAP_JUMP_DEG);
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[0].len(), 2);
        assert_eq!(runs[1][0], [0.2, -178.0]);
        let smooth = [[0.0, 10.0], [0.1, 20.0]];
        assert_eq!(split_at_jumps(&smooth, WRAP_JUMP_DEG).len(), 1);
        assert!(split_at_jumps(&[], WRAP_JUMP_DEG).is_empty());
    }
}
