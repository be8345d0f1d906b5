//! The checks every toolpath reader runs on its rows before it builds the
//! table (the readers' `finish`): finite values, unit tool axes
//! (normalised), duplicate consecutive blocks, reversal spikes.
//!
//! Conventions: rows are tool tips C_L (mm) and tool axes u in program
//! order. A block is a duplicate of the one before it when every coordinate
//! of C_L and of the normalised u differs by at most the duplicate
//! tolerance (it moves nothing); duplicates are dropped before the
//! reversal test. A reversal spike is a block where two consecutive moving
//! C_L segments (longer than the duplicate tolerance; pure reorientations
//! are skipped) turn by more than the reversal angle, neither segment
//! ending at a block that is free to reverse (rapids, the feed retracts of
//! tapping and boring cycles).
//!
//! The Python readers map each finding to a `ToolpathError` naming its
//! line; this file only finds them, in one pass over the rows instead of a
//! dozen NumPy passes (which cost about as much as reading an arc file's
//! statements).

/// What the checks found, in the order a reader reports them.
#[derive(Debug, Clone, PartialEq)]
pub struct RowChecks {
    /// The first row with a non-finite coordinate or axis component; when
    /// set, nothing else was checked.
    pub non_finite: Option<usize>,
    /// The first row whose |u| is farther than the unit tolerance from 1,
    /// and that |u|; when set, nothing after it was checked.
    pub non_unit: Option<(usize, f64)>,
    /// The tool axes normalised to |u| = 1, row-major (n, 3).
    pub axes: Vec<[f64; 3]>,
    /// Per row: a duplicate of the row before it.
    pub duplicate: Vec<bool>,
    /// The first reversal spike among the rows that are kept: the row (in
    /// the input's numbering) and the cosine of the turn.
    pub reversal: Option<(usize, f64)>,
}

/// Runs the checks on `xyz` (mm) and `ijk`, row-major (n, 3); `free[r]`: row r may reverse
/// (it is a rapid or a cycle's feed retract); `reversal_cos`: the cosine of
/// the reversal angle, `None` for no reversal check.
pub fn check_rows(
    xyz: &[f64],
    ijk: &[f64],
    free: &[bool],
    unit_tolerance: f64,
    duplicate_tolerance: f64,
    reversal_cos: Option<f64>,
) -> RowChecks {
    let n = (xyz.len() / 3).min(ijk.len() / 3).min(free.len());
    let (xyz, ijk) = (&xyz[..3 * n], &ijk[..3 * n]);
    let mut found =
        RowChecks { non_finite: None, non_unit: None, axes: Vec::new(), duplicate: Vec::new(), reversal: None };
    if let Some(r) =
        (0..n).find(|&r| !xyz[3 * r..3 * r + 3].iter().chain(&ijk[3 * r..3 * r + 3]).all(|v| v.is_finite()))
    {
        found.non_finite = Some(r);
        return found;
    }
    let mut axes = Vec::with_capacity(n);
    for (r, u) in ijk.chunks_exact(3).enumerate() {
        let norm = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        if (norm - 1.0).abs() > unit_tolerance {
            found.non_unit = Some((r, norm));
            return found;
        }
        axes.push([u[0] / norm, u[1] / norm, u[2] / norm]);
    }
    let abs_max = |a: &[f64], b: &[f64]| (a[0] - b[0]).abs().max((a[1] - b[1]).abs()).max((a[2] - b[2]).abs());
    let duplicate: Vec<bool> = (0..n)
        .map(|r| {
            r > 0
                && abs_max(&xyz[3 * r..3 * r + 3], &xyz[3 * r - 3..3 * r]) <= duplicate_tolerance
                && abs_max(&axes[r], &axes[r - 1]) <= duplicate_tolerance
        })
        .collect();
    if let Some(cos_limit) = reversal_cos {
        found.reversal = first_reversal(xyz, free, &duplicate, duplicate_tolerance, cos_limit);
    }
    found.axes = axes;
    found.duplicate = duplicate;
    found
}

/// The first block among the rows that are not duplicates where
/// consecutive moving segments turn by more than the reversal angle (cosine
/// below `cos_limit`); `xyz` row-major (n, 3).
fn first_reversal(
    xyz: &[f64],
    free: &[bool],
    duplicate: &[bool],
    duplicate_tolerance: f64,
    cos_limit: f64,
) -> Option<(usize, f64)> {
    let mut kept = (0..duplicate.len()).filter(|&r| !duplicate[r]);
    let mut from = kept.next()?;
    // the previous moving segment: its vector, length and whether it may reverse
    let mut previous: Option<([f64; 3], f64, bool)> = None;
    for to in kept {
        let (a, b) = (&xyz[3 * from..3 * from + 3], &xyz[3 * to..3 * to + 3]);
        let seg = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let length = (seg[0] * seg[0] + seg[1] * seg[1] + seg[2] * seg[2]).sqrt();
        let start = from;
        from = to;
        if length <= duplicate_tolerance {
            continue;
        }
        let feed = !free[to]; // a segment carries the motion mode of the block it ends at
        if let Some((p, p_len, p_feed)) = previous {
            if p_feed && feed {
                let c = (p[0] * seg[0] + p[1] * seg[1] + p[2] * seg[2]) / (p_len * length);
                if c < cos_limit {
                    return Some((start, c));
                }
            }
        }
        previous = Some((seg, length, feed));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    const UNIT: f64 = 1e-3;
    const DUP: f64 = 1e-9;

    fn z_axes(n: usize) -> Vec<[f64; 3]> {
        vec![[0.0, 0.0, 1.0]; n]
    }

    #[test]
    fn a_clean_path_passes_and_its_axes_are_normalised() {
        let xyz = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 1.0, 0.0]];
        let ijk = [[0.0, 0.0, 1.0002], [0.0, 0.6, 0.8], [0.0, 0.0, 1.0]];
        let c = check_rows(xyz.as_flattened(), ijk.as_flattened(), &[false; 3], UNIT, DUP, Some(-0.98));
        assert_eq!((c.non_finite, c.non_unit, c.reversal), (None, None, None));
        assert_eq!(c.axes[0], [0.0, 0.0, 1.0]);
        assert_eq!(c.duplicate, vec![false; 3]);
    }

    #[test]
    fn the_first_bad_row_is_named() {
        let xyz = [[0.0; 3], [f64::NAN, 0.0, 0.0], [f64::INFINITY, 0.0, 0.0]];
        assert_eq!(
            check_rows(xyz.as_flattened(), z_axes(3).as_flattened(), &[false; 3], UNIT, DUP, None).non_finite,
            Some(1)
        );
        let ijk = [[0.0, 0.0, 1.0], [0.0, 0.0, 1.1], [0.0, 0.0, 0.5]];
        let c = check_rows([[0.0; 3]; 3].as_flattened(), ijk.as_flattened(), &[false; 3], UNIT, DUP, None);
        assert_eq!(c.non_unit.map(|(r, _)| r), Some(1));
        assert!((c.non_unit.unwrap().1 - 1.1).abs() < 1e-15);
    }

    #[test]
    fn duplicates_are_dropped_before_the_reversal_test() {
        // out along X, a repeated block, then back along X: the turn (180°) is
        // found at the block where it happens, across the duplicate
        let xyz = [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [5.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        let c = check_rows(xyz.as_flattened(), z_axes(4).as_flattened(), &[false; 4], UNIT, DUP, Some(-0.98));
        assert_eq!(c.duplicate, vec![false, false, true, false]);
        assert_eq!(c.reversal.map(|(r, _)| r), Some(1));
        assert!((c.reversal.unwrap().1 + 1.0).abs() < 1e-15);
        // a rapid back is free to reverse
        let free = [false, false, false, true];
        assert_eq!(
            check_rows(xyz.as_flattened(), z_axes(4).as_flattened(), &free, UNIT, DUP, Some(-0.98)).reversal,
            None
        );
        // no reversal test asked for
        assert_eq!(
            check_rows(xyz.as_flattened(), z_axes(4).as_flattened(), &[false; 4], UNIT, DUP, None).reversal,
            None
        );
    }

    #[test]
    fn a_pure_reorientation_does_not_hide_a_reversal() {
        let xyz = [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [5.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        let ijk = [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.6, 0.8], [0.0, 0.6, 0.8]];
        let c = check_rows(xyz.as_flattened(), ijk.as_flattened(), &[false; 4], UNIT, DUP, Some(-0.98));
        assert_eq!(c.duplicate, vec![false; 4]);
        assert_eq!(c.reversal.map(|(r, _)| r), Some(2), "the turn is at the block after the reorientation");
    }
}
