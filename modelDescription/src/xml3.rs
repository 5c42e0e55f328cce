//! modelDescription.xml (FMI 3.0 Co-Simulation) for a [`Layout3`]. The
//! FMI 2.0 writer (xml.rs) is untouched: its XML and GUIDs stay as they were.

use crate::layout::FmuKind;
use crate::layout3::{Content, Layout3, Type3};
use crate::xml::{fmt_real, DEFAULT_STOP_TIME, DEFAULT_TOLERANCE, LOG_CATEGORIES};
use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};
use quick_xml::Writer;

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
    let one = |x: f64| match ty {
        Type3::Float64 => fmt_real(x),
        Type3::Int32 | Type3::UInt64 => format!("{}", x as i64),
        Type3::Boolean => (if x != 0.0 { "true" } else { "false" }).to_string(),
    };
    xs.iter().map(|&x| one(x)).collect::<Vec<_>>().join(" ")
}

/// Value references (as text) of the variables an initial unknown is computed from.
fn initial_dependencies(l: &Layout3, name: &str) -> String {
    let names: &[&str] = match name {
        "q" => &["q0"],
        "u" => &["u0"],
        "gap" => &["q0", "constraint.w", "constraint.offset"],
        "q_hat" | "u_hat" => &["q0_hat", "u0_hat"],
        _ => &[],
    };
    names.iter().filter_map(|n| l.by_name(n)).map(|v| v.vr.to_string()).collect::<Vec<_>>().join(" ")
}

/// The XML text; `token` is the instantiationToken (in braces).
pub fn model_description_xml3(l: &Layout3, token: &str, model_name: &str) -> String {
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    let ev = |w: &mut Writer<Vec<u8>>, e: Event| w.write_event(e).expect("writing to memory");
    ev(&mut w, Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)));
    let (title, step_name) = match l.kind {
        FmuKind::Plant => ("Paoli-Schatzman plant", "h"),
        FmuKind::Observer => ("state observer", "dt"),
    };
    let step = l.by_name(step_name).and_then(|v| v.start.first().copied()).unwrap_or(f64::NAN);
    let model_name_attr = format!("{} ({})", l.kind.model_identifier(), model_name);
    let description = format!("impactobs {} for the model `{}` (FMI 3.0)", title, model_name);
    let tool = format!("impactobs {}", env!("CARGO_PKG_VERSION"));
    let mut root = BytesStart::new("fmiModelDescription");
    root.push_attribute(("fmiVersion", "3.0"));
    root.push_attribute(("modelName", model_name_attr.as_str()));
    root.push_attribute(("instantiationToken", token));
    root.push_attribute(("description", description.as_str()));
    root.push_attribute(("generationTool", tool.as_str()));
    root.push_attribute(("variableNamingConvention", "structured"));
    ev(&mut w, Event::Start(root));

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
    ev(&mut w, Event::Empty(cs));

    ev(&mut w, Event::Start(BytesStart::new("UnitDefinitions")));
    for (name, kg, m, s) in UNITS.iter().filter(|u| l.variables.iter().any(|v| v.unit == Some(u.0))) {
        let mut u = BytesStart::new("Unit");
        u.push_attribute(("name", *name));
        ev(&mut w, Event::Start(u));
        let mut b = BytesStart::new("BaseUnit");
        let (kg, m, s) = (kg.to_string(), m.to_string(), s.to_string());
        for (k, v) in [("kg", &kg), ("m", &m), ("s", &s)] {
            if v != "0" {
                b.push_attribute((k, v.as_str()));
            }
        }
        ev(&mut w, Event::Empty(b));
        ev(&mut w, Event::End(BytesEnd::new("Unit")));
    }
    ev(&mut w, Event::End(BytesEnd::new("UnitDefinitions")));

    ev(&mut w, Event::Start(BytesStart::new("LogCategories")));
    for (name, desc) in LOG_CATEGORIES {
        let mut c = BytesStart::new("Category");
        c.push_attribute(("name", name));
        c.push_attribute(("description", desc.replace("fmi2", "fmi3").as_str()));
        ev(&mut w, Event::Empty(c));
    }
    ev(&mut w, Event::End(BytesEnd::new("LogCategories")));

    // The same DefaultExperiment as the FMI 2.0 FMUs (xml.rs says why).
    let mut de = BytesStart::new("DefaultExperiment");
    de.push_attribute(("startTime", "0.0"));
    de.push_attribute(("stopTime", fmt_real(DEFAULT_STOP_TIME).as_str()));
    de.push_attribute(("tolerance", fmt_real(DEFAULT_TOLERANCE).as_str()));
    de.push_attribute(("stepSize", step_s.as_str()));
    ev(&mut w, Event::Empty(de));

    ev(&mut w, Event::Start(BytesStart::new("ModelVariables")));
    for v in &l.variables {
        let mut e = BytesStart::new(v.ty.tag());
        let vr = v.vr.to_string();
        e.push_attribute(("name", v.name.as_str()));
        e.push_attribute(("valueReference", vr.as_str()));
        e.push_attribute(("description", v.description.as_str()));
        e.push_attribute(("causality", v.causality));
        e.push_attribute(("variability", v.variability));
        if v.causality == "output" {
            e.push_attribute(("initial", "calculated"));
        }
        if let Some(u) = v.unit {
            e.push_attribute(("unit", u));
        }
        let start = start_text(v.ty, &v.start);
        if !v.start.is_empty() {
            e.push_attribute(("start", start.as_str()));
        }
        if v.dims.is_empty() {
            ev(&mut w, Event::Empty(e));
            continue;
        }
        ev(&mut w, Event::Start(e));
        for d in &v.dims {
            let mut dim = BytesStart::new("Dimension");
            let d = d.to_string();
            dim.push_attribute(("valueReference", d.as_str()));
            ev(&mut w, Event::Empty(dim));
        }
        ev(&mut w, Event::End(BytesEnd::new(v.ty.tag())));
    }
    ev(&mut w, Event::End(BytesEnd::new("ModelVariables")));

    // Outputs at a communication point are what the last doStep computed,
    // a function of no input set at that point: dependencies="" (as in
    // FMI 2.0, xml.rs says why). Initial unknowns: the initial state or
    // estimate they start from.
    ev(&mut w, Event::Start(BytesStart::new("ModelStructure")));
    let outputs: Vec<_> = l.variables.iter().filter(|v| v.causality == "output" && matches!(v.content, Content::Scalars(_))).collect();
    for (tag, deps) in [("Output", false), ("InitialUnknown", true)] {
        for v in &outputs {
            let mut u = BytesStart::new(tag);
            let vr = v.vr.to_string();
            let d = if deps { initial_dependencies(l, &v.name) } else { String::new() };
            u.push_attribute(("valueReference", vr.as_str()));
            u.push_attribute(("dependencies", d.as_str()));
            ev(&mut w, Event::Empty(u));
        }
    }
    ev(&mut w, Event::End(BytesEnd::new("ModelStructure")));
    ev(&mut w, Event::End(BytesEnd::new("fmiModelDescription")));
    let mut text = String::from_utf8(w.into_inner()).expect("XML is UTF-8");
    text.push('\n');
    text
}
