//! The measured set-up of §7.5 (initial state, rates, excitation (7.9),
//! sensor noise) and [`PlantConfig`].

use super::truth::{RestitutionLaw, SpringMode};
use crate::excitation::Chapter7Excitation;

/// Measured initial state of §7.5: q(0) = (1.88, −4.19) mm.
pub const CHAPTER7_Q0: [f64; 2] = [1.88e-3, -4.19e-3];
/// u(0) = (0.26, 0.87) m/s.
pub const CHAPTER7_U0: [f64; 2] = [0.26, 0.87];
/// Observer step of §7.5 (s).
pub const CHAPTER7_DT: f64 = 1e-3;
/// Truth steps per observer step: 20 kHz sampling as in §7.5.
pub const CHAPTER7_SUBSTEPS: usize = 20;
/// Mean excitation amplitude A (N), see the module docs.
pub const CHAPTER7_FORCE_AMPLITUDE: f64 = 25.0;

/// The force (7.9) of `ex`; kept as the experiment's name for
/// [`Chapter7Excitation::force`], where the phase is defined once.
pub fn chapter7_force(ex: &Chapter7Excitation, t: f64) -> f64 {
    ex.force(t)
}

/// Position noise σ (m). Laser-vibrometer positions are much finer than
/// the mm amplitudes; 2 µm is a conservative figure.
pub const CHAPTER7_SIGMA_Q: f64 = 2e-6;
/// Force-sensor noise σ (N), 0.2 % of the excitation amplitude.
pub const CHAPTER7_SIGMA_F: f64 = 5e-2;

/// How the true plant is simulated and measured.
#[derive(Clone, Debug)]
pub struct PlantConfig {
    /// Simulated time (s).
    pub duration: f64,
    /// Observer step = sampling period of the observer stream (s).
    pub dt: f64,
    /// Truth steps per observer step (truth step dt / substeps).
    pub substeps: usize,
    /// True initial positions q(0).
    pub q0: Vec<f64>,
    /// True initial velocities u(0).
    pub u0: Vec<f64>,
    /// Force on input 1 (the shaker); other inputs are zero.
    pub excitation: Chapter7Excitation,
    /// Restitution law of the truth.
    pub restitution: RestitutionLaw,
    /// Output noise σ (unit of y).
    pub sigma_y: f64,
    /// Force noise σ (N).
    pub sigma_f: f64,
    /// Seed of the sensor-noise stream (ChaCha8).
    pub seed: u64,
    /// Contact intervals longer than this (s) are left out of the
    /// restitution estimate (sustained contact, not an impact).
    pub max_impact_duration: f64,
    /// Unmodelled spring-internal mode of the truth (None: off).
    pub spring_mode: Option<SpringMode>,
    /// Factor on the truth's restitution law (1: the law as it is).
    pub restitution_scale: f64,
}

impl PlantConfig {
    /// The virtual §7.5 experiment for the chapter-7 oscillator.
    pub fn chapter7(duration: f64, seed: u64) -> PlantConfig {
        PlantConfig {
            duration,
            dt: CHAPTER7_DT,
            substeps: CHAPTER7_SUBSTEPS,
            q0: CHAPTER7_Q0.to_vec(),
            u0: CHAPTER7_U0.to_vec(),
            excitation: Chapter7Excitation { amplitude: CHAPTER7_FORCE_AMPLITUDE, ..Chapter7Excitation::default() },
            restitution: RestitutionLaw::Chapter7,
            sigma_y: CHAPTER7_SIGMA_Q,
            sigma_f: CHAPTER7_SIGMA_F,
            seed,
            max_impact_duration: 2e-3,
            spring_mode: None,
            restitution_scale: 1.0,
        }
    }

    /// The same truth (same truth step dt/substeps, excitation, initial
    /// state) sampled every `dt` instead: for observers that run at a finer
    /// Δt than the chapter-5 ones. `dt` must be a whole number of truth
    /// steps. The sensor noise of the new stream has the same σ but its own
    /// draws (seed mixed with the stride), so the original stream — and
    /// every number computed from it — is unchanged.
    pub fn resampled(&self, dt: f64) -> Result<PlantConfig, String> {
        let steps = self.stride(dt)? as f64;
        Ok(PlantConfig {
            dt,
            substeps: steps as usize,
            seed: stream_seed(self.seed, steps as usize, self.substeps),
            ..self.clone()
        })
    }

    /// Truth steps per sample of a stream sampled every `dt` (s), if `dt`
    /// is a whole number of truth steps.
    pub fn stride(&self, dt: f64) -> Result<usize, String> {
        let h = self.dt / self.substeps as f64;
        let steps = (dt / h).round();
        if !(dt.is_finite() && dt > 0.0 && steps >= 1.0 && steps < 1e12 && (steps * h - dt).abs() <= 1e-9 * dt) {
            return Err(format!("a sampling period of {:e} s is not a whole number of truth steps ({:e} s)", dt, h));
        }
        Ok(steps as usize)
    }

    /// The same plant without model error or noise: nominal restitution,
    /// exact sensors (truth still 20× finer than `dt`).
    pub fn noise_free(duration: f64, dt: f64) -> PlantConfig {
        PlantConfig {
            dt,
            restitution: RestitutionLaw::Nominal,
            sigma_y: 0.0,
            sigma_f: 0.0,
            ..PlantConfig::chapter7(duration, 0)
        }
    }
}

/// Seed of the sensor noise of a stream sampled every `stride` truth steps:
/// the configuration's own seed for its own rate (`base_stride`), a mix of
/// seed and stride for any other, so that each stream has its own draws and
/// adding a stream changes none of the others.
pub fn stream_seed(seed: u64, stride: usize, base_stride: usize) -> u64 {
    if stride == base_stride {
        seed
    } else {
        seed ^ 0x9e37_79b9_7f4a_7c15u64.wrapping_mul(stride as u64)
    }
}
