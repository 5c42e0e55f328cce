//! Unit tests of the DAQ model: a noise-free DAQ decimated with `last` is
//! the experiment's own stream at Δt (same instants, truth, outputs and
//! contact OR), and `mean` reads a window centred on t_k.

use super::config::PlantConfig;
use super::daq::DaqSink;
use super::stream::{run_streams, PlantSink, StreamSample};
use crate::decimate::Decimate;
use crate::model::Model;

/// Every sample of every stream: (stream, k, t, q ++ u, y ++ f, contact).
#[derive(Default)]
struct Keep {
    got: Vec<(usize, usize, f64, Vec<f64>, Vec<f64>, Vec<bool>)>,
    daq: usize,
}

impl PlantSink for Keep {
    fn sample(&mut self, s: &StreamSample) -> Result<(), String> {
        let x = s.q.iter().chain(s.u).copied().collect();
        let v = s.sample.y.iter().chain(s.sample.f).copied().collect();
        self.got.push((s.stream, s.k, s.t, x, v, s.sample.contact.to_vec()));
        Ok(())
    }
    fn daq_sample(&mut self, _s: &StreamSample) -> Result<(), String> {
        self.daq += 1;
        Ok(())
    }
}

fn daq_run(model: &Model, cfg: &PlantConfig, dts: &[f64], d: Decimate) -> Keep {
    let mut keep = Keep::default();
    let dims = (model.dof(), model.num_outputs(), model.num_inputs(), model.num_constraints());
    let mut sink = DaqSink::new(&mut keep, 5e-5, dts, d, dims).unwrap();
    run_streams(model, model, cfg, &[5e-5], &mut sink).unwrap();
    sink.finish().unwrap();
    keep
}

#[test]
fn a_noise_free_daq_decimated_with_last_is_the_stream_at_dt() {
    let model = Model::thesis_oscillator();
    let mut cfg = PlantConfig::chapter7(0.5, 3);
    cfg.sigma_y = 0.0;
    cfg.sigma_f = 0.0;
    let dts = [1e-3, 2.5e-4];
    let mut direct = Keep::default();
    run_streams(&model, &model, &cfg, &dts, &mut direct).unwrap();
    let daq = daq_run(&model, &cfg, &dts, Decimate::Last);
    assert_eq!(daq.daq, 10_001);
    for i in 0..dts.len() {
        let a: Vec<_> = direct.got.iter().filter(|g| g.0 == i).collect();
        let b: Vec<_> = daq.got.iter().filter(|g| g.0 == i).collect();
        assert_eq!(a.len(), b.len());
        let mut impacts = 0;
        for (a, b) in a.iter().zip(&b) {
            assert_eq!((a.1, a.2), (b.1, b.2));
            assert_eq!(a.3, b.3, "truth at step {}", a.1);
            assert_eq!(a.5, b.5, "contact OR over the interval of step {}", a.1);
            impacts += a.5.iter().filter(|&&c| c).count();
            for (x, y) in a.4.iter().zip(&b.4) {
                // y exact; f evaluated at k·Δt against kN·P (an ulp apart).
                assert!((x - y).abs() <= 1e-12 * (1.0 + x.abs()), "step {}: {} vs {}", a.1, x, y);
            }
        }
        assert!(impacts > 0);
    }
}

#[test]
fn mean_reads_the_window_centred_on_each_instant() {
    let model = Model::thesis_oscillator();
    let cfg = PlantConfig::chapter7(0.2, 5);
    let all = daq_run(&model, &cfg, &[5e-5], Decimate::Last);
    let mean = daq_run(&model, &cfg, &[1e-3], Decimate::Mean);
    assert_eq!(mean.got.len(), 201);
    for (k, g) in mean.got.iter().enumerate().skip(1).take(199) {
        assert_eq!(g.1, k);
        // The trapezoid over slots 20k − 10 ..= 20k + 10 (DAQ noise included).
        for c in 0..g.4.len() {
            let x = |j: usize| all.got[j].4[c];
            let sum: f64 = (20 * k - 9..=20 * k + 9).map(x).sum::<f64>() + 0.5 * (x(20 * k - 10) + x(20 * k + 10));
            let want = sum / 20.0;
            assert!((g.4[c] - want).abs() <= 1e-12 * (1.0 + want.abs()), "step {} channel {}: {} vs {}", k, c, g.4[c], want);
        }
        assert_eq!(g.3, all.got[20 * k].3, "truth at t_k");
    }
}
