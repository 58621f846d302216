//! The map polylines a sample sees (paper Sec. III-B): long open lines are cut into pieces of at
//! most `piece_length` metres (outlines stay whole), each piece is resampled to a fixed number of
//! points, and a sample takes the soft and the hard pieces nearest to the ego within the radius,
//! up to the configured limits.

use crate::scene::geometry::{Point, distance, point_polyline_distance, resample};
use crate::scene::{Constraint, Map};

/// One resampled piece of a map polyline, in world coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct Piece {
    pub constraint: Constraint,
    /// A whole outline: its last point joins its first.
    pub closed: bool,
    pub points: Vec<Point>,
}

/// Cuts and resamples the polylines of `map`.
pub fn pieces(map: &Map, piece_length: f64, points: usize) -> Vec<Piece> {
    let mut out = Vec::new();
    for line in &map.polylines {
        if line.closed || line.points.len() < 2 {
            let points = resample(&line.points, line.closed, points);
            out.push(Piece { constraint: line.constraint, closed: line.closed, points });
            continue;
        }
        // Walk the line, starting a new piece whenever the current one reaches the length.
        let mut current = vec![line.points[0]];
        let mut length = 0.0;
        for w in line.points.windows(2) {
            let (mut a, b) = (w[0], w[1]);
            loop {
                let d = distance(a, b);
                if length + d <= piece_length {
                    current.push(b);
                    length += d;
                    break;
                }
                let t = (piece_length - length) / d;
                let cut = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                current.push(cut);
                out.push(Piece { constraint: line.constraint, closed: false, points: resample(&current, false, points) });
                (current, length, a) = (vec![cut], 0.0, cut);
            }
        }
        if length > 1e-6 {
            out.push(Piece { constraint: line.constraint, closed: false, points: resample(&current, false, points) });
        }
    }
    out
}

/// Indices of the pieces of `constraint` within `radius` of `centre`, nearest first, at most
/// `limit`; and how many more were in range but left out by the limit.
pub fn nearest(pieces: &[Piece], constraint: Constraint, centre: Point, radius: f64, limit: usize) -> (Vec<u32>, usize) {
    let mut near: Vec<(f64, u32)> = pieces
        .iter()
        .enumerate()
        .filter(|(_, p)| p.constraint == constraint && box_within(&p.points, centre, radius))
        .map(|(i, p)| (point_polyline_distance(centre, &p.points, p.closed), i as u32))
        .filter(|(d, _)| *d <= radius)
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let dropped = near.len().saturating_sub(limit);
    (near.into_iter().take(limit).map(|(_, i)| i).collect(), dropped)
}

/// Whether the bounding box of `points` comes within `radius` of `centre`: a cheap test that
/// passes every piece the exact distance would keep (with a hair of slack for rounding), so
/// that the exact one runs only on the few pieces near the ego.
fn box_within(points: &[Point], centre: Point, radius: f64) -> bool {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let gap = |k: usize| (lo[k] - centre[k]).max(centre[k] - hi[k]).max(0.0);
    let reach = radius + 1e-6;
    gap(0).powi(2) + gap(1).powi(2) <= reach * reach
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Polyline;

    #[test]
    fn long_lines_are_cut_and_outlines_kept() {
        let map = Map {
            polylines: vec![
                Polyline { constraint: Constraint::Hard, closed: false, points: vec![[0.0, 0.0], [12.0, 0.0]] },
                Polyline {
                    constraint: Constraint::Hard,
                    closed: true,
                    points: vec![[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]],
                },
            ],
        };
        let p = pieces(&map, 5.0, 6);
        assert_eq!(p.len(), 4, "12 m line -> 5 + 5 + 2, plus the outline");
        assert_eq!(p[0].points.len(), 6);
        assert!((p[1].points[0][0] - 5.0).abs() < 1e-9 && (p[2].points[5][0] - 12.0).abs() < 1e-9);
        let (ids, dropped) = nearest(&p, Constraint::Hard, [11.0, 1.0], 3.0, 10);
        assert_eq!((ids, dropped), (vec![2, 1], 0));
        let (ids, dropped) = nearest(&p, Constraint::Hard, [11.0, 1.0], 3.0, 1);
        assert_eq!((ids, dropped), (vec![2], 1));
    }

    #[test]
    fn the_box_test_passes_every_piece_in_range() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut point = |span: f64| [rng.random_range(-span..span), rng.random_range(-span..span)];
        let pieces: Vec<Piece> = (0..300)
            .map(|k| {
                let start = point(40.0);
                let points = (0..5).map(|_| point(3.0)).map(|d| [start[0] + d[0], start[1] + d[1]]).collect();
                Piece { constraint: Constraint::Hard, closed: k % 3 == 0, points }
            })
            .collect();
        for _ in 0..200 {
            let centre = point(45.0);
            for radius in [0.5, 4.0, 12.0] {
                let exact = pieces.iter().filter(|p| point_polyline_distance(centre, &p.points, p.closed) <= radius).count();
                let passed = pieces.iter().filter(|p| box_within(&p.points, centre, radius)).count();
                let (kept, dropped) = nearest(&pieces, Constraint::Hard, centre, radius, usize::MAX);
                assert!(passed >= exact);
                assert_eq!((kept.len(), dropped), (exact, 0), "centre {centre:?}, radius {radius}");
            }
        }
    }
}
