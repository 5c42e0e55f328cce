//! (in progress)
use super::*;
pub struct BaumannLeineObserver;
impl BaumannLeineObserver { pub fn new(_m: &Model, _c: &ObserverConfig) -> Result<Self, ObserverError> { Err(ObserverError::Config("not implemented yet".into())) } }
impl Observer for BaumannLeineObserver {
    fn kind(&self) -> ObserverKind { unreachable!() }
    fn dt(&self) -> f64 { unreachable!() }
    fn reset(&mut self, _q: &[f64], _u: &[f64]) {}
    fn step(&mut self, _s: &Sample) -> Result<(), ObserverError> { unreachable!() }
    fn q_hat(&self) -> &[f64] { unreachable!() }
    fn u_hat(&self) -> &[f64] { unreachable!() }
    fn estimate_offset(&self) -> i32 { unreachable!() }
    fn save_state(&self, _out: &mut Vec<u8>) {}
    fn load_state(&mut self, _b: &[u8]) -> Result<(), ObserverError> { unreachable!() }
}
