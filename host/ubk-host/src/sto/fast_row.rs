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
    /// `line`, if the fast path reads it (see the module docs).
    pub(super) fn read(&self, line: &[u8]) -> Option<(f64, SegmentMap<Quat>)> {
        let mut t_secs = None;
        let mut parsed = [Quat::identity(); Segment::COUNT];
        let mut fields = 0;
        for field in line.split(|&b| b == b'\t') {
            match self.roles.get(fields) {
                Some(Role::Time) => t_secs = Some(decimal::fast(field)?),
                Some(Role::Quat(slot)) => *parsed.get_mut(*slot)? = quat(field)?,
                // A surplus field: the count below sends the row to the general path.
                Some(Role::Skip) | None => {}
            }
            fields += 1;
        }
        if fields != self.roles.len() {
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

/// A cell `w,x,y,z` of four plain decimals of norm at least [`super::MIN_QUAT_NORM`],
/// normalized.
fn quat(cell: &[u8]) -> Option<Quat> {
    let mut v = [0.0; 4];
    let mut parts = cell.split(|&b| b == b',');
    for x in &mut v {
        *x = decimal::fast(parts.next()?)?;
    }
    if parts.next().is_some() {
        return None;
    }
    quat_from_parts(v)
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
