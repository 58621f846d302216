//! An extended Kalman filter over each agent's history, state (x, y, v, θ, ω): the constant turn
//! rate and velocity (CTRV) model for vehicles, constant velocity (ω held at 0) for pedestrians.
//! It measures position, heading and signed speed at every valid history step, then rolls the
//! state out open loop over the horizon. One mode.

use crate::predict::{AgentPrediction, Predictor};
use crate::sample::{AgentSample, Sample, SampleSet};
use crate::scene::Class;
use crate::scene::geometry::wrap_angle;

const N: usize = 5;
const M: usize = 4;
type Vector = [f64; N];
type Matrix = [[f64; N]; N];

pub struct Ekf;

/// CTRV motion over `dt`.
fn motion(s: &Vector, dt: f64) -> Vector {
    let [x, y, v, th, w] = *s;
    let (nx, ny) = if w.abs() > 1e-4 {
        (x + v / w * ((th + w * dt).sin() - th.sin()), y + v / w * (th.cos() - (th + w * dt).cos()))
    } else {
        (x + v * th.cos() * dt, y + v * th.sin() * dt)
    };
    [nx, ny, v, th + w * dt, w]
}

/// The Jacobian of [`motion`], by central differences.
fn jacobian(s: &Vector, dt: f64) -> Matrix {
    let mut j = [[0.0; N]; N];
    for c in 0..N {
        let h = 1e-5 * s[c].abs().max(1.0);
        let (mut up, mut down) = (*s, *s);
        up[c] += h;
        down[c] -= h;
        let (fu, fd) = (motion(&up, dt), motion(&down, dt));
        for r in 0..N {
            j[r][c] = (fu[r] - fd[r]) / (2.0 * h);
        }
    }
    j
}

fn mul(a: &Matrix, b: &Matrix) -> Matrix {
    let mut o = [[0.0; N]; N];
    for r in 0..N {
        for c in 0..N {
            o[r][c] = (0..N).map(|k| a[r][k] * b[k][c]).sum();
        }
    }
    o
}

fn transpose(a: &Matrix) -> Matrix {
    let mut o = [[0.0; N]; N];
    for r in 0..N {
        for c in 0..N {
            o[r][c] = a[c][r];
        }
    }
    o
}

/// Inverse of a symmetric positive definite 4 × 4 matrix (Gauss–Jordan with partial pivoting).
fn inverse4(a: [[f64; M]; M]) -> Option<[[f64; M]; M]> {
    let mut m = a;
    let mut inv = [[0.0; M]; M];
    (0..M).for_each(|i| inv[i][i] = 1.0);
    for col in 0..M {
        let pivot = (col..M).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if m[pivot][col].abs() < 1e-12 {
            return None;
        }
        m.swap(col, pivot);
        inv.swap(col, pivot);
        let p = m[col][col];
        for k in 0..M {
            m[col][k] /= p;
            inv[col][k] /= p;
        }
        for r in (0..M).filter(|&r| r != col) {
            let f = m[r][col];
            for k in 0..M {
                m[r][k] -= f * m[col][k];
                inv[r][k] -= f * inv[col][k];
            }
        }
    }
    Some(inv)
}

/// Process noise: vehicles accelerate and turn harder than pedestrians.
fn process_noise(class: Class, dt: f64) -> Matrix {
    let (accel, yaw_accel) = if class == Class::Vehicle { (1.5, 0.6) } else { (0.8, 0.0) };
    let mut q = [[0.0; N]; N];
    let d = [0.02, 0.02, (accel * dt).powi(2), 0.01, (yaw_accel * dt).powi(2)];
    (0..N).for_each(|i| q[i][i] = d[i]);
    q
}

/// Measurement noise (standard deviations of x, y, θ, v): a pedestrian's heading says little about
/// where it goes next.
fn measurement_noise(class: Class) -> [f64; M] {
    let sd = if class == Class::Vehicle { [0.05, 0.05, 0.1, 0.2] } else { [0.05, 0.05, 0.15, 0.1] };
    sd.map(|v| v * v)
}

/// Filters an agent's history; returns the state at the current step.
pub fn filter(agent: &AgentSample, dt: f64) -> Option<Vector> {
    let measure = |row: &[f32; 12]| [row[0] as f64, row[1] as f64, row[2] as f64, row[3] as f64];
    let first = agent.history_valid.iter().position(|v| *v)?;
    let z0 = measure(&agent.history[first]);
    let mut s: Vector = [z0[0], z0[1], z0[3], z0[2], 0.0];
    let mut p: Matrix = [[0.0; N]; N];
    // Pedestrians walk straight between the turns of their way: for them ω stays 0 (a constant
    // velocity filter), since extrapolating a turn only sends them in circles.
    let turn = if agent.agent_type.class() == Class::Vehicle { 0.5 } else { 0.0 };
    [0.1, 0.1, 1.0, 0.1, turn].iter().enumerate().for_each(|(i, v)| p[i][i] = *v);
    let q = process_noise(agent.agent_type.class(), dt);
    let noise = measurement_noise(agent.agent_type.class());
    for k in first + 1..agent.history.len() {
        let f = jacobian(&s, dt);
        s = motion(&s, dt);
        let fp = mul(&mul(&f, &p), &transpose(&f));
        (0..N).for_each(|r| (0..N).for_each(|c| p[r][c] = fp[r][c] + q[r][c]));
        if !agent.history_valid[k] {
            continue;
        }
        // Measurement: x, y, θ, v (H selects state components 0, 1, 3, 2).
        let z = measure(&agent.history[k]);
        let sel = [0, 1, 3, 2];
        let innovation = [z[0] - s[0], z[1] - s[1], wrap_angle(z[2] - s[3]), z[3] - s[2]];
        let mut sm = [[0.0; M]; M];
        for r in 0..M {
            for c in 0..M {
                sm[r][c] = p[sel[r]][sel[c]] + if r == c { noise[r] } else { 0.0 };
            }
        }
        let s_inv = inverse4(sm)?;
        // K = P Hᵀ S⁻¹ (N × M).
        let mut gain = [[0.0; M]; N];
        for r in 0..N {
            for c in 0..M {
                gain[r][c] = (0..M).map(|k| p[r][sel[k]] * s_inv[k][c]).sum();
            }
        }
        for r in 0..N {
            s[r] += (0..M).map(|c| gain[r][c] * innovation[c]).sum::<f64>();
        }
        // P = (I − K H) P.
        let mut np = p;
        for r in 0..N {
            for c in 0..N {
                np[r][c] -= (0..M).map(|k| gain[r][k] * p[sel[k]][c]).sum::<f64>();
            }
        }
        p = np;
    }
    Some(s)
}

impl Predictor for Ekf {
    fn name(&self) -> String {
        "ekf".into()
    }

    fn predict(&self, set: &SampleSet, sample: &Sample) -> crate::Result<Vec<AgentPrediction>> {
        let (dt, future) = (set.config.dt, set.config.future);
        Ok(sample
            .agents
            .iter()
            .map(|a| {
                let mut s = filter(a, dt).unwrap_or([0.0; N]);
                AgentPrediction::single(
                    (0..future)
                        .map(|_| {
                            s = motion(&s, dt);
                            [s[0] as f32, s[1] as f32]
                        })
                        .collect(),
                )
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::AgentType;

    fn agent(states: impl Fn(usize) -> [f32; 4]) -> AgentSample {
        let history = (0..10)
            .map(|k| {
                let [x, y, h, v] = states(k);
                let mut row = [0.0; 12];
                row[..4].copy_from_slice(&[x, y, h, v]);
                row
            })
            .collect();
        AgentSample {
            track: 0,
            agent_type: AgentType::Car,
            size: [4.0, 2.0],
            history,
            history_valid: vec![true; 10],
            future: vec![[0.0; 2]; 10],
            future_valid: vec![true; 10],
        }
    }

    #[test]
    fn straight_motion_is_recovered() {
        let s = filter(&agent(|k| [k as f32 * 0.8, 1.0, 0.0, 2.0]), 0.4).unwrap();
        assert!((s[0] - 7.2).abs() < 0.05 && (s[2] - 2.0).abs() < 0.05 && s[4].abs() < 0.05, "{s:?}");
    }

    #[test]
    fn reversing_keeps_its_sign() {
        let s = filter(&agent(|k| [-(k as f32) * 0.4, 0.0, 0.0, -1.0]), 0.4).unwrap();
        assert!((s[2] + 1.0).abs() < 0.05 && (s[0] + 3.6).abs() < 0.05, "{s:?}");
    }

    #[test]
    fn a_turn_is_followed() {
        // A circle of radius 5 m at 2 m/s: ω = 0.4 rad/s.
        let circle = |k: usize| {
            let th = 0.4 * 0.4 * k as f32;
            [5.0 * th.sin(), 5.0 * (1.0 - th.cos()), th, 2.0]
        };
        let s = filter(&agent(circle), 0.4).unwrap();
        assert!((s[4] - 0.4).abs() < 0.05, "{s:?}");
    }
}
