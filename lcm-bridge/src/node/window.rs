//! The samples of one observer step, and copying a measurement without
//! allocating.

use crate::types::Measurement;

/// The samples of the observer step being gathered.
pub(super) struct Window {
    /// Mean: running sum of y/N and f/N; last: the latest y and f.
    pub(super) y: Vec<f64>,
    pub(super) f: Vec<f64>,
    pub(super) contact: Vec<bool>,
    pub(super) count: u64,
    /// Window number on the stream's grid (slot / N).
    pub(super) index: u128,
    pub(super) last_slot: u128,
    pub(super) last_utime: i64,
}

impl Window {
    pub(super) fn clear(&mut self) {
        self.y.iter_mut().for_each(|v| *v = 0.0);
        self.f.iter_mut().for_each(|v| *v = 0.0);
        self.contact.iter_mut().for_each(|c| *c = false);
        self.count = 0;
    }
}

/// Copy a measurement into one with enough capacity (no allocation).
pub(super) fn copy_measurement(dst: &mut Measurement, src: &Measurement) {
    dst.utime = src.utime;
    dst.num_outputs = src.num_outputs;
    dst.num_inputs = src.num_inputs;
    dst.num_contacts = src.num_contacts;
    dst.y.clear();
    dst.y.extend_from_slice(&src.y);
    dst.f.clear();
    dst.f.extend_from_slice(&src.f);
    dst.contact.clear();
    dst.contact.extend_from_slice(&src.contact);
}
