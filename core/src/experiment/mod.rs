//! The virtual chapter-7 experiment (§7.5): a "true" impact oscillator
//! simulated finer than the observers, measured at the seed's 20 kHz with
//! noisy sensors, and the observers of chapter 5 (and 6) run on every 20th
//! sample with the NOMINAL model.
//!
//! What differs between truth and observer model (the model error):
//! - restitution: the truth's coefficient depends on the pre-impact
//!   velocity with the shape of Fig. 7.5 ([`restitution_chapter7`]), the
//!   observers use the constant ε = 0.056 of §7.2;
//! - time step: truth Δt/20 (20 kHz), observers Δt = 1 ms;
//! - sensors: Gaussian noise on every output (σ_y) and on the measured
//!   force (σ_f), seeded (ChaCha8), added to the 1 kHz samples the
//!   observers see; the contact signal is exact (an electrical contact);
//! - the truth's friction is the model's (7.2), non-opening with the
//!   normal forces m_i g.
//!
//! The excitation is (7.9) with ω(t) = 17π + sin(0.2πt) read as the
//! instantaneous angular frequency, F = a(t) sin φ(t) with φ = ∫ω dt
//! ([`chapter7_force`]): so the frequency stays in 17π ± 1 rad/s, centred
//! at 8.5 Hz as §7.5 describes. (Taken literally, sin(ω(t)·t) has the
//! instantaneous frequency ω + t ω̇, whose swing grows with t to ±63 rad/s
//! at 100 s — a sweep, not the seed's narrow modulation.) The amplitude
//! a(t) = A (1 + 0.3 sin(2πt/40 s)) spans the seed's ±30 %; A = 25 N puts
//! every primary impact of the default oscillator (one per cycle) at
//! |γ⁻| in [0.2, 0.5] m/s, the range of §7.2 (the `compare` report and a
//! test check this); the mm/s re-contacts after each impact come on top.
//!
//! The truth is Moreau's midpoint scheme (3.59)–(3.62) with its own gaps;
//! the one change is the restitution law, ξ = γ_{k+1} + ε(|γ_k|) min(γ_k, 0):
//! velocity dependent, and applied to approach velocities only.
//!
//! Optionally ([`PlantConfig::spring_mode`], `compare --spring-mode`) the
//! truth carries one more unmodelled effect §7.5 names for the real setup:
//! a spring-internal vibration near 100 Hz excited by the impacts
//! ([`SpringMode`]). The observers never see it. It raises both Tanwani
//! velocity errors about fivefold but leaves them equal to < 0.1 %: it
//! does not explain the seed's 1.8 % vs 2.0 % split.

mod config;
mod daq;
mod recording;
mod evaluate;
mod run;
mod stream;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_stream;
#[cfg(test)]
mod tests_daq;
mod truth;

pub use config::{
    chapter7_force, stream_seed, PlantConfig, CHAPTER7_DT, CHAPTER7_FORCE_AMPLITUDE, CHAPTER7_Q0, CHAPTER7_SIGMA_F, CHAPTER7_SIGMA_Q,
    CHAPTER7_SUBSTEPS, CHAPTER7_U0,
};
pub use daq::{daq_factor, DaqSink};
pub use evaluate::{Evaluated, StreamingRun};
pub use recording::{run_plant, run_plant_with_progress, Recording};
pub use stream::{run_streams, stream_samples, ImpactEstimate, PlantSink, StreamSample};
pub use run::{run_built_observer, run_observer, ObserverRun};
pub use truth::{restitution_chapter7, RestitutionLaw, SpringMode, TruthStepper};
