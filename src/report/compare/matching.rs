//! Matching the rows of two tables by position.

use super::table::Table;

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum()
}

fn normals_agree(a: Option<[f64; 3]>, b: Option<[f64; 3]>) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => {
            let dot: f64 = (0..3).map(|k| a[k] * b[k]).sum();
            let na = dist2(a, [0.0; 3]).sqrt();
            let nb = dist2(b, [0.0; 3]).sqrt();
            dot > 0.999 * na * nb
        }
        _ => true,
    }
}

/// The rows of two tables matched by position ([`match_rows`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Matching {
    /// (reference row, candidate row) indices, in reference order.
    pub pairs: Vec<(usize, usize)>,
    pub unmatched_reference: Vec<usize>,
    pub unmatched_candidate: Vec<usize>,
    /// Distances computed: about one per row with well separated rows (a measure of the
    /// work, for tests; every pair of rows would be `|r| · |c|`).
    pub distance_tests: u64,
}

/// Slack on the search radius of [`match_rows`]' grid over `pos_tol`: more than the
/// rounding of a distance (a few units of 2^-53), so that no pair the distance test
/// accepts lies outside the cells searched.
const GRID_SLACK: f64 = 1e-6;

/// Below this search radius squares of coordinate differences underflow (a difference
/// of 1e-170 squares to 0 and passes any tolerance): the grid searches at least this far.
const GRID_MIN_RADIUS: f64 = 1e-150;

/// Matches rows by position: each reference row, in order, takes the nearest unused
/// candidate row within `pos_tol` whose normal, when both give one, agrees (the lowest
/// candidate index among equally near ones). The candidates are hashed into a grid of
/// cubic cells of at least the search radius, so that a reference row looks only at the
/// rows of the cells its tolerance sphere touches: about linear time for rows further
/// apart than `pos_tol` (the pairs are those of comparing every pair, which was quadratic:
/// 48 s for 160 000 rows). Tables with a non-finite position are matched pair by pair.
pub fn match_rows(r: &Table, c: &Table, pos_tol: f64) -> Matching {
    let tol2 = pos_tol * pos_tol;
    let mut tests = 0u64;
    let mut used = vec![false; c.rows.len()];
    let mut pairs = Vec::new();
    let mut unmatched_reference = Vec::new();
    let finite = |t: &Table| t.rows.iter().all(|x| x.pos.iter().all(|v| v.is_finite()));
    if !(finite(r) && finite(c) && pos_tol.is_finite()) {
        for (i, rr) in r.rows.iter().enumerate() {
            let mut best: Option<(f64, usize)> = None;
            for (j, cr) in c.rows.iter().enumerate() {
                if used[j] || !normals_agree(rr.normal, cr.normal) {
                    continue;
                }
                tests += 1;
                let d = dist2(rr.pos, cr.pos);
                if d <= tol2 && best.is_none_or(|(bd, _)| d.total_cmp(&bd).is_lt()) {
                    best = Some((d, j));
                }
            }
            match best {
                Some((_, j)) => {
                    used[j] = true;
                    pairs.push((i, j));
                }
                None => unmatched_reference.push(i),
            }
        }
    } else {
        let radius = pos_tol.max(GRID_MIN_RADIUS) * (1.0 + GRID_SLACK);
        let extent = r
            .rows
            .iter()
            .chain(&c.rows)
            .flat_map(|x| x.pos)
            .fold(0.0f64, |m, v| m.max(v.abs()));
        // Cells no smaller than 2^-40 of the extent keep every index well inside i64.
        let h = radius.max(extent * 2f64.powi(-40));
        let cell = |v: f64| -> i64 { (v / h).floor() as i64 };
        let key = |p: [f64; 3]| [cell(p[0]), cell(p[1]), cell(p[2])];
        let mut grid: std::collections::HashMap<[i64; 3], Vec<usize>> =
            std::collections::HashMap::new();
        let (mut lo, mut hi) = ([i64::MAX; 3], [i64::MIN; 3]);
        for (j, cr) in c.rows.iter().enumerate() {
            let k = key(cr.pos);
            for a in 0..3 {
                lo[a] = lo[a].min(k[a]);
                hi[a] = hi[a].max(k[a]);
            }
            grid.entry(k).or_default().push(j);
        }
        for (i, rr) in r.rows.iter().enumerate() {
            // The cells of [p - radius, p + radius] on each axis, within the occupied ones.
            let span = |a: usize| {
                let from = cell(rr.pos[a] - radius).max(lo[a]);
                let to = cell(rr.pos[a] + radius).min(hi[a]);
                from..=to
            };
            let mut best: Option<(f64, usize)> = None;
            for x in span(0) {
                for y in span(1) {
                    for z in span(2) {
                        let Some(list) = grid.get(&[x, y, z]) else {
                            continue;
                        };
                        for &j in list {
                            let cr = &c.rows[j];
                            if !normals_agree(rr.normal, cr.normal) {
                                continue;
                            }
                            tests += 1;
                            let d = dist2(rr.pos, cr.pos);
                            let better = best
                                .is_none_or(|(bd, bj)| d.total_cmp(&bd).then(j.cmp(&bj)).is_lt());
                            if d <= tol2 && better {
                                best = Some((d, j));
                            }
                        }
                    }
                }
            }
            match best {
                Some((_, j)) => {
                    used[j] = true;
                    // Used rows leave the grid, so that repeated positions stay cheap.
                    if let Some(list) = grid.get_mut(&key(c.rows[j].pos)) {
                        list.retain(|&x| x != j);
                    }
                    pairs.push((i, j));
                }
                None => unmatched_reference.push(i),
            }
        }
    }
    Matching {
        pairs,
        unmatched_reference,
        unmatched_candidate: (0..c.rows.len()).filter(|&j| !used[j]).collect(),
        distance_tests: tests,
    }
}
