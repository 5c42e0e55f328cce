//! The modulated excitation of the seed's §7.5, eq. (7.9):
//! F(t) = a(t) sin(ω(t) t) with ω(t) = 17π + sin(0.2π t) rad/s.
//!
//! The seed modulated the amplitude "manually" in a(t) ∈ [0.7, 1.3] V and
//! does not give the shaker's volt-to-newton gain. Here
//! a(t) = A (1 + δ sin(2π t / T_a)) with δ = 0.3 (the seed's ±30 %),
//! and A, T_a chosen so that the default oscillator hits its stop with
//! pre-impact velocities |γ⁻| mostly in [0.2, 0.5] m/s, the range §7.2
//! says the experiments had (see the `impact_velocities` test).

use std::f64::consts::PI;

/// Parameters of (7.9) with the documented amplitude modulation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chapter7Excitation {
    /// Mean force amplitude A (N).
    pub amplitude: f64,
    /// Relative modulation depth δ (a(t) ∈ [(1−δ)A, (1+δ)A]).
    pub depth: f64,
    /// Period T_a of the amplitude modulation (s).
    pub period: f64,
}

impl Default for Chapter7Excitation {
    fn default() -> Self {
        Chapter7Excitation { amplitude: 1.0, depth: 0.3, period: 40.0 }
    }
}

impl Chapter7Excitation {
    /// ω(t) = 17π + sin(0.2π t) rad/s of (7.9).
    pub fn omega(t: f64) -> f64 {
        17.0 * PI + (0.2 * PI * t).sin()
    }

    /// a(t) = A (1 + δ sin(2π t / T_a)).
    pub fn amplitude_at(&self, t: f64) -> f64 {
        self.amplitude * (1.0 + self.depth * (2.0 * PI * t / self.period).sin())
    }

    /// F(t) = a(t) sin(ω(t) t), eq. (7.9).
    pub fn force(&self, t: f64) -> f64 {
        self.amplitude_at(t) * (Self::omega(t) * t).sin()
    }
}
