//! lcm-gen's type fingerprint: the 8 bytes that prefix every encoded
//! message, so that a receiver can tell a type (and its layout) apart.

use crate::parse::{Dim, LcmStruct};

/// lcm-gen's `hash_update`: signed 64-bit arithmetic, `c` a C `char`.
fn hash_update(v: i64, c: i8) -> i64 {
    ((v.wrapping_shl(8)) ^ (v >> 55)).wrapping_add(c as i64)
}

/// lcm-gen's `hash_string_update`: the length (as a `char`), then the bytes.
fn hash_string_update(mut v: i64, s: &str) -> i64 {
    v = hash_update(v, s.len() as u8 as i8);
    for b in s.bytes() {
        v = hash_update(v, b as i8);
    }
    v
}

/// lcm-gen's per-type base hash over member names, primitive type names
/// and dimensions (mode 0 = constant, 1 = variable, then the size token).
/// Constants and comments do not enter it.
pub fn base_hash(s: &LcmStruct) -> u64 {
    let mut v: i64 = 0x12345678;
    for m in &s.members {
        v = hash_string_update(v, &m.name);
        v = hash_string_update(v, &m.ty); // every member is primitive here
        v = hash_update(v, m.dims.len() as i8);
        for d in &m.dims {
            match d {
                Dim::Const(n) => {
                    v = hash_update(v, 0);
                    v = hash_string_update(v, &n.to_string());
                }
                Dim::Var(name) => {
                    v = hash_update(v, 1);
                    v = hash_string_update(v, name);
                }
            }
        }
    }
    v as u64
}

/// The fingerprint on the wire: the recursive hash, which for a struct of
/// primitives is the base hash rotated left by one.
pub fn fingerprint(s: &LcmStruct) -> u64 {
    base_hash(s).rotate_left(1)
}
