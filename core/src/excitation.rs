//! The modulated excitation of the seed's §7.5, eq. (7.9):
//! F(t) = a(t) sin(ω(t) t) with ω(t) = 17π + sin(0.2π t) rad/s.
//!
//! Phase. Read literally, sin(ω(t) t) has the instantaneous frequency
//! d(ω t)/dt = ω(t) + t ω'(t), which drifts by up to ±0.2π t rad/s
//! (±10 Hz at t = 100 s) — at odds with the seed's "centered at 8.5 Hz,
//! modulated with a cycle duration of 10 s". A function generator's
//! frequency modulation integrates ω, so by default the phase is
//! φ(t) = ∫₀ᵗ ω = 17π t + (1 − cos(0.2π t)) / (0.2π), whose instantaneous
//! frequency is ω(t) itself; `literal_phase` selects ω(t)·t instead.
//!
//! Amplitude. The seed modulated a(t) "manually" in [0.7, 1.3] V and does
//! not give the shaker's volt-to-newton gain. Here
//! a(t) = A (1 + δ sin(2π t / T_a)) with δ = 0.3 (the seed's ±30 %),
//! T_a = 40 s and A = 25 N, chosen so that the default oscillator hits its stop
//! with pre-impact velocities |γ⁻| mostly in [0.2, 0.5] m/s, the range
//! of the seed's experiments (§7.2), once per forcing period (A = 20 N
//! gives some below 0.2 m/s, 30 N a third above 0.5); core/tests/excitation.rs
//! checks it.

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
    /// Use sin(ω(t)·t) literally instead of the integrated phase.
    pub literal_phase: bool,
}

impl Default for Chapter7Excitation {
    fn default() -> Self {
        Chapter7Excitation { amplitude: 25.0, depth: 0.3, period: 40.0, literal_phase: false }
    }
}

impl Chapter7Excitation {
    /// ω(t) = 17π + sin(0.2π t) rad/s of (7.9).
    pub fn omega(t: f64) -> f64 {
        17.0 * PI + (0.2 * PI * t).sin()
    }

    /// The phase: ∫₀ᵗ ω(τ) dτ, or ω(t)·t with `literal_phase`.
    pub fn phase(&self, t: f64) -> f64 {
        if self.literal_phase {
            Self::omega(t) * t
        } else {
            17.0 * PI * t + (1.0 - (0.2 * PI * t).cos()) / (0.2 * PI)
        }
    }

    /// a(t) = A (1 + δ sin(2π t / T_a)).
    pub fn amplitude_at(&self, t: f64) -> f64 {
        self.amplitude * (1.0 + self.depth * (2.0 * PI * t / self.period).sin())
    }

    /// F(t) = a(t) sin(φ(t)), eq. (7.9).
    pub fn force(&self, t: f64) -> f64 {
        self.amplitude_at(t) * self.phase(t).sin()
    }
}
