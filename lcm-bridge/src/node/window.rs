//! Copying a measurement without allocating. (The samples of one
//! observer step, formerly here, are `impactobs_core::decimate`.)

use crate::types::Measurement;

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
