//! Kinematic refinement (paper Sec. III-D): the initializer's controls u are integrated into
//! trajectories with Heun's method over the T_f steps of dt.
//! - Vehicles (and cyclists, which also carry momentum) are point masses: p' = v, v' = u, with
//!   ||u|| ≤ μ·g (μ = 0.7, g = 9.81), bounded smoothly: u ← μg · tanh(|u| / μg) · u / |u|.
//!   For a control held over a step Heun is exact: p += v·dt + u·dt²/2, v += u·dt.
//! - Pedestrians follow a first-order neural ODE, p' = f(p, u), f a small MLP.
//! - The denoiser's last steps move the candidates a little, so the final vehicle trajectories are
//!   held to the bound once more by [`clamp_acceleration`] (a no-op wherever they respect it).
//!
//! Positions are relative to the agent's current position, in the ego frame.

use super::blocks::Mlp;
use candle_core::{D, Result, Tensor};
use candle_nn::VarBuilder;

pub const MU: f64 = 0.7;
pub const G: f64 = 9.81;

pub struct Kinematics {
    pedestrian: Mlp,
    dt: f64,
}

/// Scales `u` [.., 2] so that its norm stays below `limit`.
pub fn bound(u: &Tensor, limit: f64) -> Result<Tensor> {
    let norm = (u.sqr()?.sum_keepdim(D::Minus1)? + 1e-12)?.sqrt()?;
    let scale = ((&norm / limit)?.tanh()? * limit)?.broadcast_div(&norm)?;
    u.broadcast_mul(&scale)
}

/// Scales each vector of `a` [.., 2] whose norm exceeds `limit` back to it; the rest stay as they are.
fn clamp(a: &Tensor, limit: f64) -> Result<Tensor> {
    let norm = (a.sqr()?.sum_keepdim(D::Minus1)? + 1e-12)?.sqrt()?;
    a.broadcast_mul(&(norm.recip()? * limit)?.minimum(1.0)?)
}

/// Positions `p` [n, K, T, 2] (relative, starting from velocity `v0` [n, 2]) whose accelerations
/// stay within μg: the first step's (2·(p₁ − v₀dt)/dt², exact for a control held over the step)
/// and every second difference (p₊ − 2p + p₋)/dt² are clamped in turn and the positions rebuilt
/// from them. Exact point-mass trajectories come back unchanged.
pub fn clamp_acceleration(p: &Tensor, v0: &Tensor, dt: f64) -> Result<Tensor> {
    let (n, k, t, _) = p.dims4()?;
    let dt2 = dt * dt;
    let target = |step: usize| p.narrow(2, step, 1)?.squeeze(2);
    let drift = (v0.unsqueeze(1)?.broadcast_as((n, k, 2))? * dt)?;
    let first = (&drift + (clamp(&((target(0)? - &drift)? * (2.0 / dt2))?, MU * G)? * (dt2 / 2.0))?)?;
    let mut before = Tensor::zeros((n, k, 2), p.dtype(), p.device())?;
    let mut out = vec![first];
    for step in 1..t {
        let now = out[step - 1].clone();
        let straight = ((&now * 2.0)? - &before)?;
        let a = ((target(step)? - &straight)? / dt2)?;
        out.push((straight + (clamp(&a, MU * G)? * dt2)?)?);
        before = now;
    }
    Tensor::stack(&out, 2)
}

impl Kinematics {
    pub fn new(hidden: usize, dt: f64, vb: VarBuilder) -> Result<Kinematics> {
        Ok(Kinematics { pedestrian: Mlp::new(4, hidden, 2, vb.pp("pedestrian_ode"))?, dt })
    }

    /// Point-mass trajectories: `u` [n, K, T, 2] (bounded here), `v0` [n, 2] → positions [n, K, T, 2].
    pub fn point_mass(&self, u: &Tensor, v0: &Tensor) -> Result<Tensor> {
        let u = bound(u, MU * G)?;
        let (n, k, t, _) = u.dims4()?;
        let dt = self.dt;
        let mut v = v0.unsqueeze(1)?.broadcast_as((n, k, 2))?.contiguous()?;
        let mut p = Tensor::zeros((n, k, 2), u.dtype(), u.device())?;
        let mut out = Vec::with_capacity(t);
        for step in 0..t {
            let a = u.narrow(2, step, 1)?.squeeze(2)?;
            p = ((p + (&v * dt)?)? + (&a * (0.5 * dt * dt))?)?;
            v = (v + (&a * dt)?)?;
            out.push(p.clone());
        }
        Tensor::stack(&out, 2)
    }

    /// Neural-ODE trajectories: `u` [n, K, T, 2] → positions [n, K, T, 2].
    pub fn pedestrian(&self, u: &Tensor) -> Result<Tensor> {
        let (n, k, t, _) = u.dims4()?;
        let f = |p: &Tensor, a: &Tensor| self.pedestrian.forward(&Tensor::cat(&[&(p * 0.1)?, a], 2)?);
        let mut p = Tensor::zeros((n, k, 2), u.dtype(), u.device())?;
        let mut out = Vec::with_capacity(t);
        for step in 0..t {
            let a = u.narrow(2, step, 1)?.squeeze(2)?;
            let k1 = f(&p, &a)?;
            let k2 = f(&(&p + (&k1 * self.dt)?)?, &a)?;
            p = (p + ((k1 + k2)? * (self.dt / 2.0))?)?;
            out.push(p.clone());
        }
        Tensor::stack(&out, 2)
    }
}
