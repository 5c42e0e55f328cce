//! modelDescription.xml (FMI 3.0 Co-Simulation) for a [`Layout3`]. What
//! it writes as the FMI 2.0 writer (xml.rs) does comes from xml_writer.rs,
//! which keeps the FMI 2.0 XML and GUIDs as they were.

use crate::layout::FmuKind;
use crate::layout3::{Content, Layout3, Type3};
use crate::layout::VarType;
use crate::xml_writer::{self, fmt_real, XmlDoc};
use quick_xml::events::BytesStart;

/// The units the arrays use, as SI base-unit exponents (kg, m, s).
const UNITS: [(&str, i32, i32, i32); 8] = [
    ("m", 0, 1, 0),
    ("m/s", 0, 1, -1),
    ("s", 0, 0, 1),
    ("N", 1, 1, -2),
    ("N.s", 1, 1, -1),
    ("kg", 1, 0, 0),
    ("N.s/m", 1, 0, -1),
    ("N/m", 1, 0, -2),
];

fn start_text(ty: Type3, xs: &[f64]) -> String {
    // The sizes (UInt64) are written as integers.
    let ty = ty.scalar().unwrap_or(VarType::Integer);
    xs.iter().map(|&x| xml_writer::start_value(ty, x)).collect::<Vec<_>>().join(" ")
}

/// Value references of the variables an initial unknown is computed from.
fn initial_dependencies(l: &Layout3, name: &str) -> Vec<u32> {
    let names: &[&str] = match name {
        "q" => &["q0"],
        "u" => &["u0"],
        "gap" => &["q0", "constraint.w", "constraint.offset"],
        "q_hat" | "u_hat" => &["q0_hat", "u0_hat"],
        _ => &[],
    };
    names.iter().filter_map(|n| l.by_name(n)).map(|v| v.vr).collect()
}

/// The XML text; `token` is the instantiationToken (in braces).
pub fn model_description_xml3(l: &Layout3, token: &str, model_name: &str) -> String {
    let mut doc = XmlDoc::new();
    let step_name = match l.kind {
        FmuKind::Plant => "h",
        FmuKind::Observer => "dt",
    };
    let step = l.by_name(step_name).and_then(|v| v.start.first().copied()).unwrap_or(f64::NAN);
    doc.start(xml_writer::root(l.kind, "3.0", ("instantiationToken", token), model_name, " (FMI 3.0)"));

    let mut cs = BytesStart::new("CoSimulation");
    let step_s = fmt_real(step);
    // As in FMI 2.0: any whole multiple of the internal step, not arbitrary
    // sizes. The plant returns early at an impact when the importer allows
    // it (fmu/README.md, "FMI 3.0"); it has no event mode.
    let early = if l.kind == FmuKind::Plant { "true" } else { "false" };
    for (k, v) in [
        ("modelIdentifier", l.kind.model_identifier()),
        ("needsExecutionTool", "false"),
        ("canBeInstantiatedOnlyOncePerProcess", "false"),
        ("canGetAndSetFMUState", "true"),
        ("canSerializeFMUState", "true"),
        ("providesDirectionalDerivatives", "false"),
        ("providesAdjointDerivatives", "false"),
        ("providesPerElementDependencies", "false"),
        ("canHandleVariableCommunicationStepSize", "false"),
        ("fixedInternalStepSize", step_s.as_str()),
        ("maxOutputDerivativeOrder", "0"),
        ("providesIntermediateUpdate", "false"),
        ("mightReturnEarlyFromDoStep", early),
        ("canReturnEarlyAfterIntermediateUpdate", "false"),
        ("hasEventMode", "false"),
        ("providesEvaluateDiscreteStates", "false"),
    ] {
        cs.push_attribute((k, v));
    }
    doc.empty(cs);

    doc.open("UnitDefinitions");
    for (name, kg, m, s) in UNITS.iter().filter(|u| l.variables.iter().any(|v| v.unit == Some(u.0))) {
        let mut u = BytesStart::new("Unit");
        u.push_attribute(("name", *name));
        doc.start(u);
        let mut b = BytesStart::new("BaseUnit");
        let (kg, m, s) = (kg.to_string(), m.to_string(), s.to_string());
        for (k, v) in [("kg", &kg), ("m", &m), ("s", &s)] {
            if v != "0" {
                b.push_attribute((k, v.as_str()));
            }
        }
        doc.empty(b);
        doc.end("Unit");
    }
    doc.end("UnitDefinitions");

    xml_writer::log_categories(&mut doc, "fmi3");
    // The same DefaultExperiment as the FMI 2.0 FMUs.
    xml_writer::default_experiment(&mut doc, &step_s);

    doc.open("ModelVariables");
    for v in &l.variables {
        let mut e = xml_writer::variable(v.ty.tag(), &v.name, v.vr, &v.description, v.causality, v.variability);
        if let Some(u) = v.unit {
            e.push_attribute(("unit", u));
        }
        let start = start_text(v.ty, &v.start);
        if !v.start.is_empty() {
            e.push_attribute(("start", start.as_str()));
        }
        if v.dims.is_empty() {
            doc.empty(e);
            continue;
        }
        doc.start(e);
        for d in &v.dims {
            let mut dim = BytesStart::new("Dimension");
            let d = d.to_string();
            dim.push_attribute(("valueReference", d.as_str()));
            doc.empty(dim);
        }
        doc.end(v.ty.tag());
    }
    doc.end("ModelVariables");

    // Outputs at a communication point are what the last doStep computed,
    // a function of no input set at that point: dependencies="" (as in
    // FMI 2.0, xml.rs says why). Initial unknowns: the initial state or
    // estimate they start from.
    doc.open("ModelStructure");
    let outputs: Vec<_> = l.variables.iter().filter(|v| v.causality == "output" && matches!(v.content, Content::Scalars(_))).collect();
    for (tag, deps) in [("Output", false), ("InitialUnknown", true)] {
        for v in &outputs {
            let d = if deps { initial_dependencies(l, &v.name) } else { Vec::new() };
            xml_writer::dependencies(&mut doc, tag, ("valueReference", v.vr as usize), &d);
        }
    }
    doc.end("ModelStructure");
    doc.end("fmiModelDescription");
    doc.finish()
}
