//! The LCM node's sensor in the experiment: a DAQ sampling the truth at
//! its own rate (the seed's rig: 20 kHz) whose stream is decimated to each
//! observer Δt = N·P exactly as `impactobs-lcm` decimates it
//! ([`crate::decimate`]: same windows, weights and instant, contact OR
//! over (t_{k−1}, t_k]). [`DaqSink`] sits between [`run_streams`] (run
//! with the DAQ's period alone) and a sink of per-Δt streams: that sink
//! sees each DAQ sample ([`PlantSink::daq_sample`], e.g. to log what the
//! node would receive) and then, as stream i, the decimated samples of
//! the i-th Δt with the true state at their instant t_k.
//!
//! [`run_streams`]: super::run_streams

use super::stream::{ImpactEstimate, PlantSink, StreamSample};
use crate::decimate::{Decimate, Decimator, Window};
use crate::observer::Sample;

/// One decimated rate: its decimator and the truth at its pending instant.
struct Rate {
    dt: f64,
    factor: usize,
    dec: Decimator,
    /// True (q, u) at the instants of the open steps, by k mod 2.
    truth: [Vec<f64>; 2],
    /// y then f of the step being handed on.
    value: Vec<f64>,
}

/// Decimates a DAQ stream (stream 0 of [`super::run_streams`]) to several
/// observer steps for an inner sink (module doc). Allocates nothing per
/// sample.
pub struct DaqSink<'a> {
    inner: &'a mut dyn PlantSink,
    rates: Vec<Rate>,
    n: usize,
    p: usize,
    /// Slot of the last DAQ sample.
    slot: Option<u128>,
}

/// Samples per step of `dt` for a DAQ of period `daq_dt`, if `dt` is a
/// whole multiple of it.
pub fn daq_factor(daq_dt: f64, dt: f64) -> Option<usize> {
    let n = (dt / daq_dt).round();
    (daq_dt > 0.0 && n >= 1.0 && n < 1e12 && (n * daq_dt - dt).abs() <= 1e-9 * dt).then_some(n as usize)
}

impl<'a> DaqSink<'a> {
    /// Decimates a DAQ stream of period `daq_dt` to each of `dts` (whole
    /// multiples of it) with `decimate`, for a model of `n` DOF, `p`
    /// outputs, `s` inputs and `m` constraints; stream i of `inner` is
    /// `dts[i]`.
    pub fn new(inner: &'a mut dyn PlantSink, daq_dt: f64, dts: &[f64], decimate: Decimate, dims: (usize, usize, usize, usize)) -> Result<DaqSink<'a>, String> {
        let (n, p, s, m) = dims;
        let mut rates = Vec::with_capacity(dts.len());
        for &dt in dts {
            let factor = daq_factor(daq_dt, dt)
                .ok_or_else(|| format!("the observer step {:e} s is not a whole multiple of the DAQ period {:e} s", dt, daq_dt))?;
            let mut dec = Decimator::new(decimate, p, s, m);
            dec.set_factor(factor as u64);
            rates.push(Rate { dt, factor, dec, truth: [vec![0.0; 2 * n], vec![0.0; 2 * n]], value: vec![0.0; p + s] });
        }
        Ok(DaqSink { inner, rates, n, p, slot: None })
    }

    /// End of the DAQ stream: the steps whose instant it reached are
    /// handed on (a last window cut short, as the node does at the end).
    pub fn finish(mut self) -> Result<(), String> {
        let (n, p, reached) = (self.n, self.p, self.slot);
        let inner = &mut *self.inner;
        for (i, r) in self.rates.iter_mut().enumerate() {
            let Rate { dt, dec, truth, value, .. } = r;
            let mut res = Ok(());
            dec.close_all(reached, &mut |w| hand_on(&mut *inner, i, *dt, n, p, truth, value, w, &mut res));
            res?;
        }
        Ok(())
    }
}

/// Stream `i`'s step of window `w` to `inner` (the first error is kept in `res`).
#[allow(clippy::too_many_arguments)]
fn hand_on(inner: &mut dyn PlantSink, i: usize, dt: f64, n: usize, p: usize, truth: &[Vec<f64>; 2], value: &mut [f64], w: &Window, res: &mut Result<(), String>) {
    if res.is_err() {
        return;
    }
    let k = w.k() as usize;
    w.value(value);
    let x = &truth[k & 1];
    let sample = Sample { y: &value[..p], f: &value[p..], contact: w.contact() };
    *res = inner.sample(&StreamSample { stream: i, k, t: k as f64 * dt, q: &x[..n], u: &x[n..], sample });
}

impl PlantSink for DaqSink<'_> {
    fn sample(&mut self, s: &StreamSample) -> Result<(), String> {
        self.inner.daq_sample(s)?;
        let (n, p) = (self.n, self.p);
        let slot = s.k as u128;
        self.slot = Some(slot);
        let inner = &mut *self.inner;
        for (i, r) in self.rates.iter_mut().enumerate() {
            let Rate { dt, factor, dec, truth, value } = r;
            if s.k % *factor == 0 {
                let x = &mut truth[(s.k / *factor) & 1];
                x[..n].copy_from_slice(s.q);
                x[n..].copy_from_slice(s.u);
            }
            let mut res = Ok(());
            dec.close_before(slot, &mut |w| hand_on(&mut *inner, i, *dt, n, p, truth, value, w, &mut res));
            std::mem::replace(&mut res, Ok(()))?;
            let tag = s.k as i64;
            dec.add(slot, tag, s.sample.y, s.sample.f, s.sample.contact, &mut |w| hand_on(&mut *inner, i, *dt, n, p, truth, value, w, &mut res));
            res?;
        }
        Ok(())
    }
    fn impact(&mut self, impact: &ImpactEstimate) {
        self.inner.impact(impact)
    }
    fn progress(&mut self, fraction: f64) {
        self.inner.progress(fraction)
    }
}
