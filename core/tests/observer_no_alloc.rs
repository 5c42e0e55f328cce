//! One observer step allocates nothing (counting global allocator, armed
//! only on the measuring thread), including steps with impacts, sustained
//! contact and the Lemke fallback of the contact solver.

use impactobs_core::experiment::{run_plant, PlantConfig};
use impactobs_core::observer::{build, ObserverConfig, ObserverKind};
use impactobs_core::Model;

mod common_alloc;

#[test]
fn observer_steps_do_not_allocate() {
    let model = Model::thesis_oscillator();
    let rec = run_plant(&model, &PlantConfig::chapter7(3.0, 11)).unwrap();
    let contacts = (0..rec.len()).filter(|&k| rec.contact(k)[0]).count();
    assert!(contacts > 20);
    for kind in [ObserverKind::Simulation, ObserverKind::BaumannLeine, ObserverKind::TanwaniReduced, ObserverKind::TanwaniFull] {
        let mut obs = build(&model, &ObserverConfig::new(&model, kind, rec.dt)).unwrap();
        let mut checksum = 0.0;
        let n = common_alloc::count(|| {
            for k in 0..rec.len() {
                obs.step(&rec.sample(k)).unwrap();
                checksum += obs.u_hat()[1];
            }
        });
        assert!(checksum.is_finite());
        assert_eq!(n, 0, "{}: {} allocations in {} steps", kind, n, rec.len());
    }
}
