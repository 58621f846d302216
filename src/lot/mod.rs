//! The Dragon Lake parking lot (the DLP recordings' lot, 140 m × 80 m) as data: its nine parking
//! areas divided into 364 stalls, the four aisles and two columns that connect them, the entrance,
//! and the map of soft and hard polylines drawn from them.
//!
//! The numbers are transcribed as facts from `parking_map.yml` and `dataset.py` of
//! MPC-Berkeley/dlp-dataset (GPL-3.0); no code of that project is used.

use crate::scene::geometry::Point;
use crate::scene::{AgentType, Constraint, Map, Obstacle, Polyline};
use std::f64::consts::FRAC_PI_2;

pub const SIZE: Point = [140.0, 80.0];

/// A parking area: the rectangle `x` × `y`, divided evenly into `rows` × `cols` stalls.
pub struct Area {
    pub name: char,
    pub x: [f64; 2],
    pub y: [f64; 2],
    pub rows: usize,
    pub cols: usize,
}

pub const AREAS: [Area; 9] = [
    Area { name: 'A', x: [28.53, 138.42], y: [68.51, 73.73], rows: 1, cols: 42 },
    Area { name: 'B', x: [7.71, 76.54], y: [50.4, 61.4], rows: 2, cols: 25 },
    Area { name: 'C', x: [83.82, 138.42], y: [50.4, 61.4], rows: 2, cols: 21 },
    Area { name: 'D', x: [7.71, 76.54], y: [31.93, 43.24], rows: 2, cols: 25 },
    Area { name: 'E', x: [83.82, 138.42], y: [31.93, 43.24], rows: 2, cols: 21 },
    Area { name: 'F', x: [7.71, 76.54], y: [13.51, 24.68], rows: 2, cols: 25 },
    Area { name: 'G', x: [83.82, 138.42], y: [13.51, 24.68], rows: 2, cols: 21 },
    Area { name: 'H', x: [7.71, 76.54], y: [0.95, 6.48], rows: 1, cols: 25 },
    Area { name: 'I', x: [83.82, 138.42], y: [0.95, 6.48], rows: 1, cols: 21 },
];

/// Centre lines of the four east–west aisles R1…R4 (y, from the top).
pub const AISLE_Y: [f64; 4] = [64.95, 46.82, 28.3, 9.99];
/// Centre lines of the two north–south columns C1 (left) and C2 (between the blocks).
pub const COLUMN_X: [f64; 2] = [3.07, 80.18];
/// The east ends of the aisles: dead ends.
pub const AISLE_EAST_END: f64 = 137.12;
/// The entrance road (waypoints EXT) runs north–south at this x from the lot edge to aisle R1.
pub const ENTRANCE_X: f64 = 14.38;
/// The entrance area as `dataset.py` defines it: x ∈ [5, 25], y ∈ [70, 80].
pub const ENTRANCE_BOX: [Point; 2] = [[5.0, 70.0], [25.0, 80.0]];
/// The gap in the north curb through which the entrance road passes.
pub const ENTRANCE_GAP: [f64; 2] = [8.0, 21.0];

impl Area {
    /// [width, depth] of each stall.
    fn stall_size(&self) -> [f64; 2] {
        [(self.x[1] - self.x[0]) / self.cols as f64, (self.y[1] - self.y[0]) / self.rows as f64]
    }

    /// The y of the top edge of `row` (rows counted from the top).
    fn row_top(&self, row: usize) -> f64 {
        self.y[1] - row as f64 * self.stall_size()[1]
    }
}

/// One stall: its centre, the heading that points from its aisle into it, its size and aisle.
#[derive(Clone, Debug, PartialEq)]
pub struct Stall {
    pub area: char,
    pub row: usize,
    pub col: usize,
    pub center: Point,
    pub heading_in: f64,
    pub width: f64,
    pub depth: f64,
    /// Index into [`AISLE_Y`] of the aisle the stall opens onto.
    pub aisle: usize,
}

impl Stall {
    /// The middle of the stall's open side, on the aisle.
    pub fn mouth(&self) -> Point {
        let (s, c) = self.heading_in.sin_cos();
        [self.center[0] - c * self.depth / 2.0, self.center[1] - s * self.depth / 2.0]
    }

    pub fn contains(&self, p: Point) -> bool {
        let (hw, hd) = if self.heading_in.cos().abs() > 0.5 { (self.depth, self.width) } else { (self.width, self.depth) };
        (p[0] - self.center[0]).abs() <= hw / 2.0 && (p[1] - self.center[1]).abs() <= hd / 2.0
    }
}

/// The index of the aisle nearest to `y`, and that distance.
fn nearest_aisle(y: f64) -> (usize, f64) {
    AISLE_Y.iter().enumerate().map(|(i, a)| (i, (a - y).abs())).fold((0, f64::MAX), |b, c| if c.1 < b.1 { c } else { b })
}

/// All 364 stalls, area by area, row by row (top first), west to east.
pub fn stalls() -> Vec<Stall> {
    let mut out = Vec::new();
    for area in &AREAS {
        let [width, depth] = area.stall_size();
        for row in 0..area.rows {
            let top = area.row_top(row);
            let bottom = top - depth;
            // A row opens onto the aisle nearest to one of its long sides.
            let (up_aisle, up) = nearest_aisle(top);
            let (down_aisle, down) = nearest_aisle(bottom);
            let opens_up = if area.rows == 2 { row == 0 } else { up < down };
            let (aisle, heading_in) = if opens_up { (up_aisle, -FRAC_PI_2) } else { (down_aisle, FRAC_PI_2) };
            for col in 0..area.cols {
                let cx = area.x[0] + (col as f64 + 0.5) * width;
                out.push(Stall {
                    area: area.name,
                    row,
                    col,
                    center: [cx, (top + bottom) / 2.0],
                    heading_in,
                    width,
                    depth,
                    aisle,
                });
            }
        }
    }
    out
}

/// The painted lines and curbs of the lot: for every area the stall dividers of each row and its
/// back or middle line (soft), and the outer curb with its gap at the entrance (hard).
pub fn map() -> Map {
    let soft = |points: Vec<Point>| Polyline { constraint: Constraint::Soft, closed: false, points };
    let mut polylines = Vec::new();
    for area in &AREAS {
        let [width, depth] = area.stall_size();
        for row in 0..area.rows {
            let top = area.row_top(row);
            for col in 0..=area.cols {
                let x = area.x[0] + col as f64 * width;
                polylines.push(soft(vec![[x, top], [x, top - depth]]));
            }
        }
        let back_y = if area.rows == 2 {
            (area.y[0] + area.y[1]) / 2.0
        } else if stalls_open_up(area) {
            area.y[0]
        } else {
            area.y[1]
        };
        polylines.push(soft(vec![[area.x[0], back_y], [area.x[1], back_y]]));
    }
    let [w, h] = SIZE;
    polylines.push(Polyline {
        constraint: Constraint::Hard,
        closed: false,
        points: vec![[ENTRANCE_GAP[0], h], [0.0, h], [0.0, 0.0], [w, 0.0], [w, h], [ENTRANCE_GAP[1], h]],
    });
    Map { polylines }
}

fn stalls_open_up(area: &Area) -> bool {
    nearest_aisle(area.y[1]).1 < nearest_aisle(area.y[0]).1
}

/// The 203 parked vehicles of the real recording DJI_0012, the simulator's one real layout.
pub fn dji_0012_obstacles() -> Vec<Obstacle> {
    include_str!("dji_0012_obstacles.csv")
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().expect("embedded obstacle table is well formed");
            Obstacle {
                agent_type: AgentType::from_name(f[0]).expect("embedded obstacle table names known types"),
                size: [num(1), num(2)],
                x: num(3),
                y: num(4),
                heading: num(5),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lot_has_364_stalls_opening_onto_aisles() {
        let stalls = stalls();
        assert_eq!(stalls.len(), 364);
        for s in &stalls {
            let mouth = s.mouth();
            assert!(
                (mouth[1] - AISLE_Y[s.aisle]).abs() < 4.0,
                "{s:?} opens {} m from its aisle",
                (mouth[1] - AISLE_Y[s.aisle]).abs()
            );
        }
        let a = stalls.iter().find(|s| s.area == 'A').unwrap();
        assert_eq!((a.aisle, a.heading_in), (0, FRAC_PI_2));
    }

    #[test]
    fn real_layout_is_embedded() {
        let obstacles = dji_0012_obstacles();
        assert_eq!(obstacles.len(), 203);
        assert_eq!(obstacles.iter().filter(|o| o.agent_type == AgentType::Car).count(), 195);
    }
}
