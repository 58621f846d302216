//! Headings and speeds of a track known only by its positions, the same for every reader that
//! lacks them (plain tables) and for the API's posted and streamed agents: backward differences,
//! so that no state depends on the future, except the first, which takes the step to the second.

use super::State;
use super::geometry::Point;

/// A displacement shorter than this (metres per step) is standing still: the heading is held.
pub const MIN_STEP: f64 = 1e-3;

/// States at `points`, `dt` seconds apart. `given` holds, per point, a heading and a speed where
/// the source knows them (it may be shorter than `points`); where it does not, the heading follows
/// the motion (held while standing, 0 before the first move) and the speed is the displacement
/// along the heading per second: negative when a vehicle moves against a given heading.
pub fn states_from_positions(points: &[Point], given: &[(Option<f64>, Option<f64>)], dt: f64) -> Vec<State> {
    let mut heading = 0.0;
    let mut states: Vec<State> = Vec::with_capacity(points.len());
    for k in 0..points.len() {
        let (from, to) = if k == 0 { (0, 1.min(points.len() - 1)) } else { (k - 1, k) };
        let d = [points[to][0] - points[from][0], points[to][1] - points[from][1]];
        let (given_heading, given_speed) = given.get(k).copied().unwrap_or((None, None));
        let h = match given_heading {
            Some(h) => h,
            None if d[0].hypot(d[1]) > MIN_STEP => d[1].atan2(d[0]),
            None => heading,
        };
        heading = h;
        let speed = given_speed.unwrap_or((d[0] * h.cos() + d[1] * h.sin()) / dt);
        states.push(State { x: points[k][0], y: points[k][1], heading: h, speed, accel: [0.0, 0.0] });
    }
    states
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_follows_the_motion_and_speed_is_the_step_per_second() {
        let s = states_from_positions(&[[0.0, 0.0], [0.0, 1.0], [0.0, 1.0], [1.0, 1.0]], &[], 0.5);
        let headings: Vec<f64> = s.iter().map(|s| s.heading).collect();
        assert_eq!(headings, vec![std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2, 0.0]);
        let speeds: Vec<f64> = s.iter().map(|s| s.speed).collect();
        assert_eq!(speeds, vec![2.0, 2.0, 0.0, 2.0]);
    }

    #[test]
    fn a_given_heading_signs_the_speed() {
        // Facing +x while moving towards −x: reversing.
        let given = [(Some(0.0), None), (Some(0.0), None)];
        let s = states_from_positions(&[[1.0, 0.0], [0.0, 0.0]], &given, 1.0);
        assert_eq!(s[1].speed, -1.0);
        let s = states_from_positions(&[[1.0, 0.0], [0.0, 0.0]], &[(Some(0.0), Some(-0.7))], 1.0);
        assert_eq!(s[0].speed, -0.7);
    }
}
