//! Unit tests of the streaming experiment: the multi-rate sampler against
//! separate recordings, the streaming metrics against the batch run and
//! its summary (a second implementation of the alignment and of (7.6)–(7.7)).

use super::config::PlantConfig;
use super::evaluate::{Evaluated, StreamingRun};
use super::recording::{run_plant, Recording};
use super::run::run_built_observer;
use super::stream::{run_streams, PlantSink, StreamSample};
use crate::metrics::TRANSIENT_END;
use crate::model::Model;
use crate::observer::{build, Observer, ObserverConfig, ObserverError, ObserverKind, Sample};

/// Wraps an observer and re-labels its estimates: `shift` = −1 reports the
/// previous step's estimate (offset −1), +1 the current one as x̂_{k+1};
/// `nan_after` makes the estimate non-finite from that step on.
struct Relabel {
    inner: Box<dyn Observer>,
    shift: i32,
    prev: Vec<f64>,
    now: Vec<f64>,
    steps: usize,
    nan_after: usize,
}

impl Relabel {
    fn new(inner: Box<dyn Observer>, shift: i32, nan_after: usize) -> Relabel {
        let mut now = inner.q_hat().to_vec();
        now.extend_from_slice(inner.u_hat());
        Relabel { inner, shift, prev: now.clone(), now, steps: 0, nan_after }
    }
    fn n(&self) -> usize {
        self.now.len() / 2
    }
    fn shown(&self) -> &[f64] {
        if self.shift < 0 { &self.prev } else { &self.now }
    }
}

impl Observer for Relabel {
    fn kind(&self) -> ObserverKind {
        self.inner.kind()
    }
    fn dt(&self) -> f64 {
        self.inner.dt()
    }
    fn reset(&mut self, q: &[f64], u: &[f64]) {
        self.inner.reset(q, u)
    }
    fn step(&mut self, s: &Sample) -> Result<(), ObserverError> {
        self.inner.step(s)?;
        self.prev.copy_from_slice(&self.now);
        let n = self.n();
        self.now[..n].copy_from_slice(self.inner.q_hat());
        self.now[n..].copy_from_slice(self.inner.u_hat());
        self.steps += 1;
        if self.steps > self.nan_after {
            self.now[0] = f64::NAN;
        }
        Ok(())
    }
    fn q_hat(&self) -> &[f64] {
        &self.shown()[..self.n()]
    }
    fn u_hat(&self) -> &[f64] {
        &self.shown()[self.n()..]
    }
    fn estimate_offset(&self) -> i32 {
        self.inner.estimate_offset() + self.shift
    }
    fn save_state(&self, out: &mut Vec<u8>) {
        self.inner.save_state(out)
    }
    fn load_state(&mut self, b: &[u8]) -> Result<(), ObserverError> {
        self.inner.load_state(b)
    }
}

fn observer(model: &Model, kind: ObserverKind, shift: i32, nan_after: usize) -> Box<dyn Observer> {
    Box::new(Relabel::new(build(model, &ObserverConfig::new(model, kind, 1e-3)).unwrap(), shift, nan_after))
}

/// Feeds stream 0 to every run.
struct Feed<'a> {
    runs: &'a mut [StreamingRun],
    seen: Vec<(usize, f64)>,
}

impl PlantSink for Feed<'_> {
    fn sample(&mut self, s: &StreamSample) -> Result<(), String> {
        for (i, r) in self.runs.iter_mut().enumerate() {
            let seen = &mut self.seen;
            r.step(s.k, s.t, s.q, s.u, &s.sample, &mut |e: &Evaluated| {
                if i == 0 && e.on_grid {
                    seen.push((e.j, e.q_hat[0]))
                }
            });
        }
        Ok(())
    }
}

#[test]
fn streaming_metrics_equal_the_batch_run_for_every_offset_sign() {
    let model = Model::thesis_oscillator();
    let cfg = PlantConfig::chapter7(2.5, 4);
    let rec: Recording = run_plant(&model, &cfg).unwrap();
    for kind in [ObserverKind::Simulation, ObserverKind::BaumannLeine, ObserverKind::TanwaniFull] {
        for shift in [-1, 0, 1, 2] {
            let mut runs = vec![StreamingRun::new(observer(&model, kind, shift, usize::MAX), 2, 1, TRANSIENT_END)];
            let mut feed = Feed { runs: &mut runs, seen: Vec::new() };
            run_streams(&model, &model, &cfg, &[cfg.dt], &mut feed).unwrap();
            let seen = feed.seen;
            let mut batch_obs = observer(&model, kind, shift, usize::MAX);
            let batch = run_built_observer(batch_obs.as_mut(), 2, &rec).unwrap();
            let k1 = (TRANSIENT_END / cfg.dt).round() as usize;
            assert_eq!(runs[0].summary(), batch.summary(&rec, 0, rec.len()), "{kind} shift {shift}");
            assert_eq!(runs[0].summary_after_transient(), batch.summary(&rec, k1, rec.len()), "{kind} shift {shift}");
            assert!(runs[0].failure().is_none());
            // Every estimate met its own instant's truth, in order, once.
            let expect: Vec<(usize, f64)> = (0..rec.len()).filter_map(|k| batch.q_hat(k).map(|q| (k, q[0]))).collect();
            assert_eq!(seen, expect, "{kind} shift {shift}");
        }
    }
}

#[test]
fn a_non_finite_estimate_stops_the_run_with_its_time() {
    let model = Model::thesis_oscillator();
    let cfg = PlantConfig::chapter7(2.0, 1);
    let mut runs = vec![StreamingRun::new(observer(&model, ObserverKind::Simulation, 0, 700), 2, 1, TRANSIENT_END)];
    run_streams(&model, &model, &cfg, &[cfg.dt], &mut Feed { runs: &mut runs, seen: Vec::new() }).unwrap();
    let why = runs[0].failure().expect("the run failed");
    assert!(why.contains("non-finite") && why.contains("t = 0.7 s"), "{}", why);
    assert!(runs[0].summary().e_u.is_finite(), "nothing non-finite was counted");
    assert_eq!(runs[0].counts().1, 0, "nothing after the transient was reached");
}

/// Streams measured together are, sample for sample, the recordings each
/// rate gives alone (`run_plant` of the config and of `resampled`).
#[test]
fn streams_measured_together_equal_separate_recordings() {
    let model = Model::thesis_oscillator();
    let cfg = PlantConfig::chapter7(0.6, 9);
    let dts = [1e-3, 2e-4, 5e-4];
    struct Keep(Vec<Vec<Vec<f64>>>);
    impl PlantSink for Keep {
        fn sample(&mut self, s: &StreamSample) -> Result<(), String> {
            let mut v: Vec<f64> = [s.q, s.u, s.sample.y, s.sample.f].concat();
            v.extend(s.sample.contact.iter().map(|&c| c as u8 as f64));
            self.0[s.stream].push(v);
            Ok(())
        }
    }
    let mut keep = Keep(vec![Vec::new(); 3]);
    run_streams(&model, &model, &cfg, &dts, &mut keep).unwrap();
    for (i, &dt) in dts.iter().enumerate() {
        let rec = run_plant(&model, &cfg.resampled(dt).unwrap()).unwrap();
        assert_eq!(keep.0[i].len(), rec.len(), "dt {dt}");
        for k in 0..rec.len() {
            let mut v: Vec<f64> = [rec.q(k), rec.u(k), rec.y(k), rec.f(k)].concat();
            v.extend(rec.contact(k).iter().map(|&c| c as u8 as f64));
            assert_eq!(keep.0[i][k], v, "dt {dt} sample {k}");
        }
    }
}
