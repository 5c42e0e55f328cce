//! The FMU variable contract of impactobs (DESIGN.md, "FMUs"): variable
//! layout for a model's dimensions, modelDescription.xml, the GUID, the
//! gains file and (feature `bundle`) writing the .fmu archives; FMI 2.0
//! (layout.rs, xml.rs) and FMI 3.0 (layout3.rs, xml3.rs: the same scalars as arrays). The FMU
//! binary uses the same layout, so both sides agree by construction.

#![deny(missing_docs)]

pub mod gain_fields;
pub mod gains;
pub mod layout;
pub mod layout3;
pub mod xml;
pub mod xml3;
mod xml_writer;
#[cfg(feature = "bundle")]
pub mod bundle;

pub use gains::{GainEntry, GainsFile};
pub use gain_fields::GainField;
pub use layout::{Causality, FmuKind, Layout, Param, Parameters, Role, VarType, Variability, Variable};
pub use xml::model_description_xml;
pub use xml3::model_description_xml3;
pub use layout3::{Layout3, Type3};

use sha2::{Digest, Sha256};

/// Bumped whenever the variable layout or the meaning of a variable changes.
pub const LAYOUT_VERSION: u32 = 1;

/// Resource file names inside `resources/`.
pub const MODEL_RESOURCE: &str = "model.toml";
/// The observer's gains file inside `resources/`.
pub const GAINS_RESOURCE: &str = "gains.json";

/// The GUID of an FMU: a digest of its kind, the layout version, this
/// crate's version and the exact resource texts, so a modelDescription.xml
/// only matches the binary and resources it was written with.
pub fn guid(kind: FmuKind, model_toml: &str, gains_json: Option<&str>) -> String {
    let mut h = Sha256::new();
    for part in [
        "impactobs-fmu",
        kind.model_identifier(),
        &LAYOUT_VERSION.to_string(),
        env!("CARGO_PKG_VERSION"),
        model_toml,
        gains_json.unwrap_or(""),
    ] {
        h.update((part.len() as u64).to_le_bytes());
        h.update(part.as_bytes());
    }
    let d = h.finalize();
    let hex: String = d[..16].iter().map(|b| format!("{:02x}", b)).collect();
    format!("{{{}-{}-{}-{}-{}}}", &hex[0..8], &hex[8..12], &hex[12..16], &hex[16..20], &hex[20..32])
}

#[cfg(test)]
mod tests {
    use super::*;
    use impactobs_core::observer::ObserverKind;
    use impactobs_core::Model;

    #[test]
    fn guid_depends_on_kind_and_texts() {
        let a = guid(FmuKind::Plant, "x", None);
        assert_eq!(a.len(), 38);
        assert_ne!(a, guid(FmuKind::Observer, "x", None));
        assert_ne!(a, guid(FmuKind::Plant, "y", None));
        assert_ne!(guid(FmuKind::Observer, "x", Some("g")), guid(FmuKind::Observer, "x", Some("h")));
        // Length prefixes keep part boundaries apart.
        assert_ne!(guid(FmuKind::Observer, "ab", Some("c")), guid(FmuKind::Observer, "a", Some("bc")));
        assert_eq!(a, guid(FmuKind::Plant, "x", None));
    }

    #[test]
    fn parameters_round_trip_through_layout() {
        let model = Model::thesis_oscillator();
        let g = GainsFile::empty(1e-3, ObserverKind::TanwaniReduced, 1e-4);
        let mut p = Parameters::new(&model, &g).unwrap();
        for kind in FmuKind::ALL {
            let layout = Layout::new(kind, &p);
            let mut names = std::collections::HashSet::new();
            for (i, v) in layout.variables.iter().enumerate() {
                assert_eq!(v.vr as usize, i);
                assert!(names.insert(v.name.clone()), "duplicate {}", v.name);
            }
            // Setting every parameter to a distinct admissible value and
            // reading it back exercises every get/set arm.
            for (i, v) in layout.variables.iter().enumerate() {
                if let Role::Param(par) = v.role {
                    let x = match par {
                        Param::Observer => 3.0,
                        Param::Restitution(_) => 0.25,
                        Param::Gain(_, GainField::Mu, _, _) => 1e-4,
                        _ => 1.0 + i as f64,
                    };
                    p.set(par, x).unwrap();
                    assert_eq!(p.get(par), x, "{}", v.name);
                }
            }
        }
        assert!(p.set(Param::Restitution(0), 1.5).is_err());
        assert!(p.set(Param::H, -1e-3).is_err());
        assert!(p.set(Param::Dt, f64::NAN).is_err());
        assert!(p.set(Param::Observer, 7.0).is_err());
    }
}
