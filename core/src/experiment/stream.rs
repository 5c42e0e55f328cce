//! The true plant simulated once and measured at several rates at the same
//! time, one sample at a time: nothing of the trajectory is kept, so the
//! memory does not grow with the duration.

use super::config::{stream_seed, PlantConfig};
use super::truth::TruthStepper;
use crate::model::Model;
use crate::observer::Sample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// One impact seen in the 20 kHz contact signal, with the restitution
/// estimated the way §7.2 does: post- over negative pre-impact normal
/// velocity, measured just before and just after the contact interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpactEstimate {
    /// Index of the constraint that closed.
    pub constraint: usize,
    /// Start of the contact interval (s).
    pub t: f64,
    /// Pre-impact normal velocity γ⁻ (< 0).
    pub gamma_pre: f64,
    /// Normal velocity after the contact interval.
    pub gamma_post: f64,
    /// −γ⁺/γ⁻.
    pub restitution: f64,
    /// Duration of the contact interval (s).
    pub duration: f64,
}

/// One measured sample of one stream with the true state at its instant.
pub struct StreamSample<'a> {
    /// Index of the stream (order of the `dts` given to [`run_streams`]).
    pub stream: usize,
    /// Sample index k of that stream, t_k = k·dt.
    pub k: usize,
    /// t_k (s).
    pub t: f64,
    /// True positions q(t_k).
    pub q: &'a [f64],
    /// True velocities u(t_k).
    pub u: &'a [f64],
    /// What the sensors read at t_k (noise included).
    pub sample: Sample<'a>,
}

/// Receives the streams' samples in time order (streams sampled at the same
/// instant in the order of their index), the impacts, and progress.
pub trait PlantSink {
    /// One sample; an error stops the run.
    fn sample(&mut self, s: &StreamSample) -> Result<(), String>;
    /// One sample of an undecimated DAQ stream, before the decimated
    /// samples it completes (only under a [`super::DaqSink`], which hands
    /// this sink the decimated streams through [`PlantSink::sample`]).
    fn daq_sample(&mut self, _s: &StreamSample) -> Result<(), String> {
        Ok(())
    }
    /// One impact of the fine contact signal, when its contact interval ends.
    fn impact(&mut self, _impact: &ImpactEstimate) {}
    /// Fraction of the truth simulated so far.
    fn progress(&mut self, _fraction: f64) {}
}

struct Stream {
    dt: f64,
    stride: usize,
    samples: usize,
    k: usize,
    rng: ChaCha8Rng,
    flags: Vec<bool>,
    y: Vec<f64>,
    f: Vec<f64>,
}

/// Samples per stream of `dt` over `cfg.duration`: k = 0 ..= round(duration/dt).
pub fn stream_samples(cfg: &PlantConfig, dt: f64) -> usize {
    (cfg.duration / dt).round() as usize + 1
}

/// Simulates the truth of `cfg` with `truth` (its own masses, stiffness,
/// friction, ...) and measures it every `dts[i]` through the outputs of
/// `sensor` (the observers' model: y = G x with their G), each stream with
/// its own noise draws ([`stream_seed`]). Every `dts[i]` must be a whole
/// number of truth steps.
pub fn run_streams(truth: &Model, sensor: &Model, cfg: &PlantConfig, dts: &[f64], sink: &mut dyn PlantSink) -> Result<(), String> {
    let (n, m, s, p) = (truth.dof(), truth.num_constraints(), truth.num_inputs(), sensor.num_outputs());
    if (sensor.dof(), sensor.num_constraints(), sensor.num_inputs()) != (n, m, s) {
        return Err(format!(
            "the truth model has {} DOF, {} constraints and {} inputs, the observers' model {}, {} and {}: they must agree",
            n,
            m,
            s,
            sensor.dof(),
            sensor.num_constraints(),
            sensor.num_inputs()
        ));
    }
    if !(cfg.dt > 0.0 && cfg.dt.is_finite()) || cfg.substeps == 0 {
        return Err("the observer step must be positive and the truth needs at least one step per sample".into());
    }
    if !(cfg.duration >= 0.0 && cfg.duration.is_finite()) {
        return Err(format!("duration must be a non-negative number of seconds, got {}", crate::model::num(cfg.duration)));
    }
    if !(cfg.sigma_y >= 0.0 && cfg.sigma_f >= 0.0) {
        return Err("noise levels must be >= 0".into());
    }
    let h = cfg.dt / cfg.substeps as f64;
    let mut streams = Vec::with_capacity(dts.len());
    for &dt in dts {
        let stride = cfg.stride(dt)?;
        streams.push(Stream {
            dt,
            stride,
            samples: stream_samples(cfg, dt),
            k: 0,
            rng: ChaCha8Rng::seed_from_u64(stream_seed(cfg.seed, stride, cfg.substeps)),
            flags: vec![false; m],
            y: vec![0.0; p],
            f: vec![0.0; s],
        });
    }
    let mut stepper = match cfg.spring_mode {
        None => TruthStepper::new(truth, h, cfg.restitution, &cfg.q0, &cfg.u0)?,
        Some(mode) => TruthStepper::with_spring_mode(truth, h, cfg.restitution, &cfg.q0, &cfg.u0, mode)?,
    }
    .with_restitution_scale(cfg.restitution_scale)?;
    let noise_y = Normal::new(0.0, cfg.sigma_y).map_err(|e| e.to_string())?;
    let noise_f = Normal::new(0.0, cfg.sigma_f).map_err(|e| e.to_string())?;
    let g = &sensor.output;
    let force = |t: f64, out: &mut [f64]| {
        out.fill(0.0);
        out[0] = cfg.excitation.force(t);
    };
    let mut x = vec![0.0; 2 * n];
    let mut f_mid = vec![0.0; s];
    // Contact-interval tracking for the restitution estimate.
    let mut in_contact = vec![false; m];
    let mut start_step = vec![0usize; m];
    let mut gamma_pre = vec![0.0; m];
    let max_steps = (cfg.max_impact_duration / h).round() as usize;
    let last = streams.iter().map(|st| (st.samples - 1) * st.stride).max().unwrap_or(0);
    let report_every = (last / 200).max(1);

    // Measure every stream due at truth step `fine` (sensor noise drawn y first, then f).
    let mut measure = |streams: &mut [Stream], stepper: &TruthStepper, fine: usize, sink: &mut dyn PlantSink| -> Result<(), String> {
        x[..n].copy_from_slice(stepper.q());
        x[n..].copy_from_slice(stepper.u());
        for (i, st) in streams.iter_mut().enumerate() {
            if fine % st.stride != 0 || st.k >= st.samples {
                continue;
            }
            for (r, yr) in st.y.iter_mut().enumerate() {
                let yi: f64 = (0..2 * n).map(|j| g[(r, j)] * x[j]).sum();
                *yr = yi + if cfg.sigma_y > 0.0 { noise_y.sample(&mut st.rng) } else { 0.0 };
            }
            let t = st.k as f64 * st.dt;
            force(t, &mut st.f);
            for fj in st.f.iter_mut() {
                *fj += if cfg.sigma_f > 0.0 { noise_f.sample(&mut st.rng) } else { 0.0 };
            }
            let sample = Sample { y: &st.y, f: &st.f, contact: &st.flags };
            sink.sample(&StreamSample { stream: i, k: st.k, t, q: stepper.q(), u: stepper.u(), sample })?;
            st.k += 1;
            st.flags.fill(false);
        }
        Ok(())
    };

    measure(&mut streams, &stepper, 0, sink)?;
    for fine in 0..last {
        let t_mid = (fine as f64 + 0.5) * h;
        force(t_mid, &mut f_mid);
        stepper.step(&f_mid).map_err(|e| format!("truth simulation at t = {} s: {}", crate::model::num(fine as f64 * h), e))?;
        let gamma = stepper.pre_step_normal_velocities();
        for i in 0..m {
            let a = stepper.active()[i];
            for st in streams.iter_mut() {
                st.flags[i] |= a;
            }
            if a && !in_contact[i] {
                in_contact[i] = true;
                start_step[i] = fine;
                gamma_pre[i] = gamma[i];
            } else if !a && in_contact[i] {
                // The interval ended with the previous step: the state
                // before this step is the post-impact state.
                in_contact[i] = false;
                let steps = fine - start_step[i];
                if gamma_pre[i] < -1e-3 && steps <= max_steps {
                    sink.impact(&ImpactEstimate {
                        constraint: i,
                        t: start_step[i] as f64 * h,
                        gamma_pre: gamma_pre[i],
                        gamma_post: gamma[i],
                        restitution: -gamma[i] / gamma_pre[i],
                        duration: steps as f64 * h,
                    });
                }
            }
        }
        measure(&mut streams, &stepper, fine + 1, sink)?;
        if (fine + 1) % report_every == 0 {
            sink.progress((fine + 1) as f64 / last as f64);
        }
    }
    sink.progress(1.0);
    Ok(())
}
