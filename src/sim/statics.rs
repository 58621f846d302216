//! Everything that does not move during a recording — parked vehicles and the lot's curbs — in a
//! coarse grid, so that collision queries look only at nearby outlines.

use crate::lot::{ENTRANCE_GAP, SIZE};
use crate::scene::Obstacle;
use crate::scene::geometry::{Point, rectangle, rectangles_overlap};

const CELL: f64 = 5.0;

pub struct Statics {
    pub outlines: Vec<[Point; 4]>,
    cells: Vec<Vec<usize>>,
    cols: usize,
    rows: usize,
}

/// Bounding box of an outline: [min, max].
pub fn bounds(r: &[Point; 4]) -> [Point; 2] {
    let mut b = [[f64::MAX; 2], [f64::MIN; 2]];
    for p in r {
        for k in 0..2 {
            b[0][k] = b[0][k].min(p[k]);
            b[1][k] = b[1][k].max(p[k]);
        }
    }
    b
}

impl Statics {
    /// The obstacles' outlines and the lot's outer curb (0.4 m thick walls), with the entrance gap.
    pub fn new(obstacles: &[Obstacle]) -> Statics {
        let [w, h] = SIZE;
        let wall = |x0: f64, y0: f64, x1: f64, y1: f64| {
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            rectangle(cx, cy, 0.0, (x1 - x0).abs() + 0.4, (y1 - y0).abs() + 0.4)
        };
        let mut outlines: Vec<[Point; 4]> = obstacles.iter().map(Obstacle::outline).collect();
        outlines.extend([
            wall(-0.2, 0.0, -0.2, h),
            wall(w + 0.2, 0.0, w + 0.2, h),
            wall(0.0, -0.2, w, -0.2),
            wall(0.0, h + 0.2, ENTRANCE_GAP[0], h + 0.2),
            wall(ENTRANCE_GAP[1], h + 0.2, w, h + 0.2),
        ]);
        let (cols, rows) = ((w / CELL).ceil() as usize + 2, (h / CELL).ceil() as usize + 4);
        let mut grid = Statics { outlines, cells: vec![Vec::new(); cols * rows], cols, rows };
        for i in 0..grid.outlines.len() {
            let b = bounds(&grid.outlines[i]);
            for c in grid.cells_of(b) {
                grid.cells[c].push(i);
            }
        }
        grid
    }

    fn cells_of(&self, b: [Point; 2]) -> Vec<usize> {
        let cell = |v: f64, n: usize| ((v / CELL).floor() + 1.0).clamp(0.0, n as f64 - 1.0) as usize;
        let (c0, c1) = (cell(b[0][0], self.cols), cell(b[1][0], self.cols));
        let (r0, r1) = (cell(b[0][1], self.rows), cell(b[1][1], self.rows));
        (r0..=r1).flat_map(|r| (c0..=c1).map(move |c| r * self.cols + c)).collect()
    }

    /// Whether `r` overlaps any static outline.
    pub fn hits(&self, r: &[Point; 4]) -> bool {
        self.cells_of(bounds(r)).into_iter().any(|c| self.cells[c].iter().any(|&i| rectangles_overlap(r, &self.outlines[i])))
    }
}
