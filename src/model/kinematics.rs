//! Kinematic refinement (paper Sec. III-D): the initializer's controls u are integrated into
//! trajectories with Heun's method over the T_f steps of dt.
//! - Vehicles (and cyclists, which also carry momentum) are point masses: p' = v, v' = u, with
//!   ||u|| ≤ μ·g (μ = 0.7, g = 9.81), bounded smoothly: u ← μg · tanh(|u| / μg) · u / |u|.
//!   For a control held over a step Heun is exact: p += v·dt + u·dt²/2, v += u·dt.
//! - Pedestrians follow a first-order neural ODE, p' = f(p, u) = u + g(p, u), g a small MLP: the
//!   control is a velocity that g corrects (an MLP alone would first have to learn the identity).
//! - The denoiser's last steps move the candidates a little, so the final vehicle trajectories are
//!   held to the bound once more by [`clamp_acceleration`] (a no-op wherever they respect it);
//!   [`held_path`] does the same for one path, which lets `eval` hold any predictor's vehicles.
//!
//! Positions are relative to the agent's current position, in the model's frame ([`super::frame`]).

use super::blocks::{Kernel, Linear, Mlp, wide};
use candle_core::{D, DType, Result, Tensor};
use candle_nn::VarBuilder;

pub const MU: f64 = 0.7;
pub const G: f64 = 9.81;

pub struct Kinematics {
    pedestrian: Mlp,
    /// The ODE's weights as plain values, for a loaded checkpoint ([`Kinematics::pedestrian_loop`]).
    values: Option<OdeValues>,
    dt: f64,
}

/// W₁ᵀ [4][hidden] (so that each input adds one row to the hidden layer), b₁, W₂ [2][hidden], b₂.
struct OdeValues {
    w1: Vec<f32>,
    b1: Vec<f32>,
    w2: Vec<f32>,
    b2: Vec<f32>,
}

impl OdeValues {
    /// The values of `mlp`'s weights where nothing tracks them, `None` otherwise.
    fn of(mlp: &Mlp) -> Result<Option<OdeValues>> {
        let (first, second) = (mlp.first(), mlp.second());
        if first.weight().track_op() || second.weight().track_op() || first.weight().dtype() != DType::F32 {
            return Ok(None);
        }
        let values = |t: &Tensor| t.flatten_all()?.to_vec1::<f32>();
        let bias = |l: &Linear, len: usize| l.bias().map_or(Ok(vec![0.0; len]), values);
        let hidden = first.weight().dim(0)?;
        Ok(Some(OdeValues {
            w1: values(&first.transposed()?)?,
            b1: bias(first, hidden)?,
            w2: values(second.weight())?,
            b2: bias(second, 2)?,
        }))
    }
}

/// Scales `u` [.., 2] so that its norm stays below `limit`.
pub fn bound(u: &Tensor, limit: f64) -> Result<Tensor> {
    let norm = (u.sqr()?.sum_keepdim(D::Minus1)? + 1e-12)?.sqrt()?;
    let scale = (super::blocks::tanh(&(&norm / limit)?)? * limit)?.broadcast_div(&norm)?;
    u.broadcast_mul(&scale)
}

/// Positions `p` [n, K, T, 2] (relative, starting from velocity `v0` [n, 2]) held to μg by
/// [`held_path`], row by row. Inference only (no gradient): each step depends on the last, so it
/// runs as a plain loop over the values, which costs a fraction of the tensor ops a step would take.
pub fn clamp_acceleration(p: &Tensor, v0: &Tensor, dt: f64) -> Result<Tensor> {
    let (n, k, t, _) = p.dims4()?;
    let targets = p.flatten_all()?.to_vec1::<f32>()?;
    let v0 = v0.flatten_all()?.to_vec1::<f32>()?;
    let mut out = Vec::with_capacity(n * k * t);
    for (row, target) in targets.chunks_exact(t * 2).enumerate() {
        held_path(target.as_chunks::<2>().0, [v0[row / k * 2], v0[row / k * 2 + 1]], dt as f32, &mut out);
    }
    Tensor::from_vec(out.into_flattened(), (n, k, t, 2), p.device())
}

/// `path` (positions relative to the start, `dt` apart, leaving with velocity `v0`) with its
/// accelerations held within μg, appended to `out`: the first step's (2·(p₁ − v₀dt)/dt², exact
/// for a control held over the step) and every second difference (p₊ − 2p + p₋)/dt² are clamped
/// in turn and the positions rebuilt from them. Exact point-mass paths come back unchanged.
pub fn held_path(path: &[[f32; 2]], v0: [f32; 2], dt: f32, out: &mut Vec<[f32; 2]>) {
    let (limit, dt2) = ((MU * G) as f32, dt * dt);
    // Scales `a` back to the limit when its norm exceeds it.
    let clamp = |a: [f32; 2]| {
        let scale = (limit / (a[0] * a[0] + a[1] * a[1] + 1e-12).sqrt()).min(1.0);
        [a[0] * scale, a[1] * scale]
    };
    let Some(first) = path.first() else { return };
    let drift = [v0[0] * dt, v0[1] * dt];
    let a = clamp([(first[0] - drift[0]) * 2.0 / dt2, (first[1] - drift[1]) * 2.0 / dt2]);
    let (mut before, mut now) = ([0f32; 2], [drift[0] + a[0] * dt2 / 2.0, drift[1] + a[1] * dt2 / 2.0]);
    out.push(now);
    for want in &path[1..] {
        let straight = [2.0 * now[0] - before[0], 2.0 * now[1] - before[1]];
        let a = clamp([(want[0] - straight[0]) / dt2, (want[1] - straight[1]) / dt2]);
        (before, now) = (now, [straight[0] + a[0] * dt2, straight[1] + a[1] * dt2]);
        out.push(now);
    }
}

impl Kinematics {
    pub fn new(hidden: usize, dt: f64, vb: VarBuilder) -> Result<Kinematics> {
        let pedestrian = Mlp::new(4, hidden, 2, vb.pp("pedestrian_ode"))?;
        Ok(Kinematics { values: OdeValues::of(&pedestrian)?, pedestrian, dt })
    }

    /// Point-mass trajectories: `u` [n, K, T, 2] (bounded here), `v0` [n, 2] → positions [n, K, T, 2].
    /// Unrolled, the steps above are linear in the controls,
    /// p_t = (t + 1)·dt·v₀ + Σ_{s ≤ t} (t − s + ½)·dt²·u_s, so all T steps are one matmul.
    pub fn point_mass(&self, u: &Tensor, v0: &Tensor) -> Result<Tensor> {
        let u = bound(u, MU * G)?;
        let (n, k, t, _) = u.dims4()?;
        let (dt, device) = (self.dt, u.device());
        // Row s, column t of the step weights: the effect of u_s on p_t.
        let weights: Vec<f32> = (0..t)
            .flat_map(|s| (0..t).map(move |i| if s <= i { ((i - s) as f64 + 0.5) * dt * dt } else { 0.0 } as f32))
            .collect();
        let weights = Tensor::from_vec(weights, (t, t), device)?;
        let per_axis = u.transpose(2, 3)?.contiguous()?.reshape((n * k * 2, t))?;
        let moved = per_axis.matmul(&weights)?.reshape((n, k, 2, t))?.transpose(2, 3)?;
        let times: Vec<f32> = (1..=t).map(|i| (i as f64 * dt) as f32).collect();
        let drift = Tensor::from_vec(times, (1, 1, t, 1), device)?.broadcast_mul(&v0.reshape((n, 1, 1, 2))?)?;
        moved.broadcast_add(&drift)
    }

    /// Neural-ODE trajectories: `u` [n, K, T, 2] → positions [n, K, T, 2]. Where no gradient is
    /// needed (a loaded checkpoint) the steps run as a plain loop over the values
    /// ([`Kinematics::pedestrian_loop`]): as tensor ops each step is about twenty small ops.
    pub fn pedestrian(&self, u: &Tensor) -> Result<Tensor> {
        if let Some(values) = self.values.as_ref().filter(|_| !u.track_op() && u.device().is_cpu() && u.dtype() == DType::F32) {
            return self.pedestrian_loop(values, u);
        }
        let (n, k, t, _) = u.dims4()?;
        let f = |p: &Tensor, a: &Tensor| a + self.pedestrian.forward(&Tensor::cat(&[&(p * 0.1)?, a], 2)?)?;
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

    /// [`Kinematics::pedestrian`]'s Heun steps, value by value: f(p, a) = a + W₂·ReLU(W₁·[0.1·p, a]
    /// + b₁) + b₂ for each row of `u` [n, K, T, 2].
    fn pedestrian_loop(&self, v: &OdeValues, u: &Tensor) -> Result<Tensor> {
        let (n, k, t, _) = u.dims4()?;
        let controls = u.flatten_all()?.to_vec1::<f32>()?;
        let out = wide(OdeRows { values: v, controls: &controls, steps: t, dt: self.dt as f32 });
        Tensor::from_vec(out, (n, k, t, 2), u.device())
    }
}

/// [`Kinematics::pedestrian_loop`] over the rows of controls, each `steps` (a_x, a_y) pairs.
struct OdeRows<'a> {
    values: &'a OdeValues,
    controls: &'a [f32],
    steps: usize,
    dt: f32,
}

impl Kernel for OdeRows<'_> {
    type Output = Vec<f32>;

    #[inline(always)]
    fn run(self) -> Vec<f32> {
        let (v, dt) = (self.values, self.dt);
        let hidden = v.b1.len();
        let f = |p: [f32; 2], a: [f32; 2], h: &mut [f32]| {
            h.copy_from_slice(&v.b1);
            for (x, row) in [0.1 * p[0], 0.1 * p[1], a[0], a[1]].into_iter().zip(v.w1.chunks_exact(hidden)) {
                h.iter_mut().zip(row).for_each(|(h, w)| *h += x * w);
            }
            let out = |o: usize| v.b2[o] + dot_relu(h, &v.w2[o * hidden..(o + 1) * hidden]);
            [a[0] + out(0), a[1] + out(1)]
        };
        let mut h = vec![0f32; hidden];
        let mut out = Vec::with_capacity(self.controls.len());
        for row in self.controls.chunks_exact(self.steps * 2) {
            let mut p = [0f32; 2];
            for a in row.chunks_exact(2) {
                let a = [a[0], a[1]];
                let k1 = f(p, a, &mut h);
                let k2 = f([p[0] + k1[0] * dt, p[1] + k1[1] * dt], a, &mut h);
                p = [p[0] + (k1[0] + k2[0]) * (dt / 2.0), p[1] + (k1[1] + k2[1]) * (dt / 2.0)];
                out.extend(p);
            }
        }
        out
    }
}

/// Σ ReLU(hᵢ)·wᵢ in eight running sums (one sum would wait on each addition in turn; eight are
/// one vector register's worth, added side by side).
#[inline(always)]
fn dot_relu(h: &[f32], w: &[f32]) -> f32 {
    let mut sums = [0f32; 8];
    let (hs, ws) = (h.chunks_exact(8), w.chunks_exact(8));
    let rest: f32 = hs.remainder().iter().zip(ws.remainder()).map(|(h, w)| h.max(0.0) * w).sum();
    for (h, w) in hs.zip(ws) {
        for i in 0..8 {
            sums[i] += h[i].max(0.0) * w[i];
        }
    }
    sums.iter().sum::<f32>() + rest
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use candle_nn::VarMap;

    #[test]
    fn the_pedestrian_loop_computes_what_the_tensor_ops_do() {
        let varmap = VarMap::new();
        let trained = Kinematics::new(8, 0.4, VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu)).unwrap();
        let served = Kinematics::new(8, 0.4, super::super::blocks::served(&varmap)).unwrap();
        let u = Tensor::randn(0f32, 1.0, (3, 2, 10, 2), &Device::Cpu).unwrap();
        let (ops, looped) =
            (trained.pedestrian(&u).unwrap(), served.pedestrian_loop(served.values.as_ref().unwrap(), &u).unwrap());
        let gap = (ops - looped).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(gap < 1e-5, "{gap}");
    }
}
