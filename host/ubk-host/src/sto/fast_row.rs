//! The fast path through a data row: one pass over its bytes, the needed cells parsed as
//! plain decimals ([`super::decimal`]) as they are met, every other cell only counted.
//!
//! It reads only rows that are entirely well formed (the right number of fields, plain
//! decimals without spaces, four parts per quaternion, none of (near) zero norm), and says
//! `None` for anything else; the reader then reads that row the general way, which finds
//! the same numbers or names the fault. So the fast path changes no result and no error.

use super::decimal;
use super::quat_from_parts;
use ubk_core::model::{Segment, SegmentMap};
use ubk_core::types::Quat;

/// What a field of a row is used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    /// Not read (only counted).
    Skip,
    /// The time.
    Time,
    /// The quaternion in this slot of [`FastRows::segments_slot`]'s table.
    Quat(usize),
}

/// Where the cells of a row are, for the fast path.
#[derive(Debug, Clone)]
pub(super) struct FastRows {
    /// Per field of the column line, its role.
    roles: Vec<Role>,
    /// Per segment, the slot its quaternion is parsed into (two segments may read one
    /// column).
    segments_slot: SegmentMap<usize>,
}

impl FastRows {
    /// The layout of rows of `fields` fields with the time in field `time_col` and each
    /// segment's quaternion in field `cols[segment]`; `None` when a field would be both the
    /// time and a quaternion (such a file only ever fails, on the general path).
    pub(super) fn new(
        fields: usize,
        time_col: usize,
        cols: &[usize; Segment::COUNT],
    ) -> Option<Self> {
        let mut roles = vec![Role::Skip; fields];
        *roles.get_mut(time_col)? = Role::Time;
        let mut slots = 0;
        let mut segments_slot = SegmentMap::splat(0);
        for s in Segment::ALL {
            let col = cols[s.index()];
            segments_slot[s] = match *roles.get(col)? {
                Role::Quat(slot) => slot,
                Role::Skip => {
                    roles[col] = Role::Quat(slots);
                    slots += 1;
                    slots - 1
                }
                Role::Time => return None,
            };
        }
        Some(Self {
            roles,
            segments_slot,
        })
    }

    /// The time and every segment's quaternion (normalized, as in the file's frame) of
    /// `line`, if the fast path reads it (see the module docs). One pass over the bytes:
    /// each needed cell is parsed where it starts, every other one skipped to the next tab.
    pub(super) fn read(&self, line: &[u8]) -> Option<(f64, SegmentMap<Quat>)> {
        let mut t_secs = None;
        let mut parsed = [Quat::identity(); Segment::COUNT];
        let mut at = 0;
        for (field, role) in self.roles.iter().enumerate() {
            if field > 0 {
                // Fewer fields than the column line, or a cell that did not end at a tab.
                if line.get(at) != Some(&b'\t') {
                    return None;
                }
                at += 1;
            }
            let rest = line.get(at..)?;
            at += match role {
                Role::Time => {
                    let (t, used) = decimal::fast_prefix(rest)?;
                    t_secs = Some(t);
                    used
                }
                Role::Quat(slot) => {
                    let (q, used) = quat_prefix(rest)?;
                    *parsed.get_mut(*slot)? = q;
                    used
                }
                Role::Skip => rest.iter().position(|&b| b == b'\t').unwrap_or(rest.len()),
            };
        }
        // A surplus field (or anything after the last cell) sends the row to the general
        // path.
        if at != line.len() {
            return None;
        }
        let t_secs = t_secs?;
        let mut quats = SegmentMap::splat(Quat::identity());
        for s in Segment::ALL {
            quats[s] = *parsed.get(self.segments_slot[s])?;
        }
        Some((t_secs, quats))
    }
}

/// The cell `w,x,y,z` at the start of `bytes` (four plain decimals of norm at least
/// [`super::MIN_QUAT_NORM`], ending at a tab or the end), normalized, and the bytes it took.
fn quat_prefix(bytes: &[u8]) -> Option<(Quat, usize)> {
    let mut v = [0.0; 4];
    let mut at = 0;
    for (k, x) in v.iter_mut().enumerate() {
        if k > 0 {
            if bytes.get(at) != Some(&b',') {
                return None;
            }
            at += 1;
        }
        let (value, used) = decimal::fast_prefix(bytes.get(at..)?)?;
        *x = value;
        at += used;
    }
    // A fifth part is not a quaternion.
    if bytes.get(at) == Some(&b',') {
        return None;
    }
    Some((quat_from_parts(v)?, at))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Seven fields: time, then the six segments in order.
    fn layout() -> FastRows {
        FastRows::new(7, 0, &[1, 2, 3, 4, 5, 6]).unwrap()
    }

    #[test]
    fn a_well_formed_row_is_read_by_the_fast_path() {
        let line = format!("0.005{}", "\t0.5,-0.5,0.5,-0.5".repeat(6));
        let (t, quats) = layout().read(line.as_bytes()).unwrap();
        assert_eq!(t, 0.005);
        assert_eq!(
            quats[Segment::ForearmL].coords.as_slice(),
            [-0.5, 0.5, -0.5, 0.5]
        );
    }

    #[test]
    fn anything_else_is_left_to_the_general_path() {
        let good = "\t1,0,0,0".repeat(5);
        for line in [
            format!("0 {good}\t1,0,0,0"),
            format!("0{good}\t 1,0,0,0"),
            format!("0{good}\t1e0,0,0,0"),
            format!("0{good}\t1,0,0"),
            format!("0{good}\t0,0,0,0"),
            format!("0{good}"),
            format!("0{good}\t1,0,0,0\t"),
            format!("0{good}\t1,0,0,0\r"),
        ] {
            assert!(layout().read(line.as_bytes()).is_none(), "{line:?}");
        }
    }

    #[test]
    fn a_field_both_time_and_quaternion_has_no_fast_path() {
        assert!(FastRows::new(7, 0, &[0, 2, 3, 4, 5, 6]).is_none());
        assert!(FastRows::new(7, 9, &[1, 2, 3, 4, 5, 6]).is_none());
    }
}
