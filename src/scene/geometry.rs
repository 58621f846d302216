//! Plane geometry shared by the lot, the simulator and the sample builder: oriented rectangles
//! (vehicle footprints), their overlap test, distances and polyline resampling.

pub type Point = [f64; 2];

/// Corners of a `length` × `width` rectangle centred at (x, y) and turned by `heading`,
/// counter-clockwise from the rear right corner.
pub fn rectangle(x: f64, y: f64, heading: f64, length: f64, width: f64) -> [Point; 4] {
    let (s, c) = heading.sin_cos();
    let (hl, hw) = (length / 2.0, width / 2.0);
    [(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)].map(|(dx, dy)| [x + dx * c - dy * s, y + dx * s + dy * c])
}

/// Whether two convex quadrilaterals overlap (separating-axis test; touching counts as overlap).
pub fn rectangles_overlap(a: &[Point; 4], b: &[Point; 4]) -> bool {
    !(separated_along_edges(a, b) || separated_along_edges(b, a))
}

fn separated_along_edges(a: &[Point; 4], b: &[Point; 4]) -> bool {
    (0..4).any(|i| {
        let (p, q) = (a[i], a[(i + 1) % 4]);
        let axis = [q[1] - p[1], p[0] - q[0]];
        let project = |r: &[Point; 4]| {
            r.iter().map(|v| v[0] * axis[0] + v[1] * axis[1]).fold((f64::MAX, f64::MIN), |(lo, hi), d| (lo.min(d), hi.max(d)))
        };
        let ((a_lo, a_hi), (b_lo, b_hi)) = (project(a), project(b));
        a_hi < b_lo || b_hi < a_lo
    })
}

pub fn distance(a: Point, b: Point) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Distance from `p` to the segment `a`–`b`.
pub fn point_segment_distance(p: Point, a: Point, b: Point) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    let t = if len2 > 0.0 { (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0) } else { 0.0 };
    distance(p, [a[0] + t * d[0], a[1] + t * d[1]])
}

/// Distance from `p` to the nearest point of a polyline (closed: the last point joins the first).
pub fn point_polyline_distance(p: Point, points: &[Point], closed: bool) -> f64 {
    match points {
        [] => f64::INFINITY,
        [only] => distance(p, *only),
        _ => {
            let joins = points.windows(2).map(|w| (w[0], w[1]));
            let closing = closed.then(|| (points[points.len() - 1], points[0]));
            joins.chain(closing).map(|(a, b)| point_segment_distance(p, a, b)).fold(f64::INFINITY, f64::min)
        }
    }
}

/// Total length of a polyline (closed: including the closing segment).
pub fn polyline_length(points: &[Point], closed: bool) -> f64 {
    let open: f64 = points.windows(2).map(|w| distance(w[0], w[1])).sum();
    match (closed, points.first(), points.last()) {
        (true, Some(first), Some(last)) => open + distance(*last, *first),
        _ => open,
    }
}

/// `n` points evenly spaced by arc length along a polyline, both ends included (closed outlines
/// go once around and do not repeat the start).
pub fn resample(points: &[Point], closed: bool, n: usize) -> Vec<Point> {
    let mut path = points.to_vec();
    if closed && let Some(first) = points.first() {
        path.push(*first);
    }
    let total = polyline_length(&path, false);
    if path.len() < 2 || total <= 0.0 || n < 2 {
        return vec![points.first().copied().unwrap_or([0.0, 0.0]); n];
    }
    let spacing = if closed { total / n as f64 } else { total / (n - 1) as f64 };
    let mut out = Vec::with_capacity(n);
    let (mut seg, mut seg_start) = (0, 0.0);
    for i in 0..n {
        let target = (i as f64 * spacing).min(total);
        while seg + 2 < path.len() && seg_start + distance(path[seg], path[seg + 1]) < target {
            seg_start += distance(path[seg], path[seg + 1]);
            seg += 1;
        }
        let len = distance(path[seg], path[seg + 1]);
        let t = if len > 0.0 { ((target - seg_start) / len).clamp(0.0, 1.0) } else { 0.0 };
        let (a, b) = (path[seg], path[seg + 1]);
        out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
    }
    out
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let r = a.rem_euclid(std::f64::consts::TAU);
    if r > std::f64::consts::PI { r - std::f64::consts::TAU } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlap_of_turned_rectangles() {
        let a = rectangle(0.0, 0.0, 0.0, 4.0, 2.0);
        assert!(rectangles_overlap(&a, &rectangle(3.9, 0.0, 0.0, 4.0, 2.0)));
        assert!(!rectangles_overlap(&a, &rectangle(4.1, 0.0, 0.0, 4.0, 2.0)));
        // A diamond whose bounding box touches `a` but whose edges do not.
        assert!(!rectangles_overlap(&a, &rectangle(3.3, 1.9, std::f64::consts::FRAC_PI_4, 1.0, 1.0)));
    }

    #[test]
    fn resample_spacing() {
        let line = resample(&[[0.0, 0.0], [10.0, 0.0]], false, 6);
        assert_eq!(line[5], [10.0, 0.0]);
        assert!((line[1][0] - 2.0).abs() < 1e-12);
        let square = resample(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], true, 8);
        assert!((square[2][0] - 1.0).abs() < 1e-12 && square[2][1].abs() < 1e-12);
        assert!((square[7][0]).abs() < 1e-12 && (square[7][1] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn angles_wrap() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-12);
    }
}
