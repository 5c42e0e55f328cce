//! modelDescription.xml (FMI 2.0 Co-Simulation) for a [`Layout`].

use crate::layout::{Causality, FmuKind, Layout, Param, Role, VarType, Variability};
use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};
use quick_xml::Writer;

/// Log categories understood by `fmi2SetDebugLogging` (see the fmu crate).
pub const LOG_CATEGORIES: [(&str, &str); 7] = [
    ("logEvents", "impacts and contact changes inside doStep"),
    ("logCalls", "every FMI call (function name)"),
    ("logStatusWarning", "messages that come with status fmi2Warning"),
    ("logStatusDiscard", "messages that come with status fmi2Discard"),
    ("logStatusError", "messages that come with status fmi2Error"),
    ("logStatusFatal", "messages that come with status fmi2Fatal"),
    ("logAll", "all of the above"),
];

/// DefaultExperiment stopTime (s) of both FMUs.
pub const DEFAULT_STOP_TIME: f64 = 10.0;
/// DefaultExperiment tolerance (unused by the fixed-step FMUs).
pub const DEFAULT_TOLERANCE: f64 = 1e-6;

/// Shortest text that reads back as the same double.
pub fn fmt_real(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || (1e-5..1e15).contains(&a) {
        format!("{}", x)
    } else {
        format!("{:e}", x)
    }
}

fn causality(c: Causality) -> &'static str {
    match c {
        Causality::Input => "input",
        Causality::Output => "output",
        Causality::Parameter => "parameter",
    }
}

fn variability(v: Variability) -> &'static str {
    match v {
        Variability::Fixed => "fixed",
        Variability::Discrete => "discrete",
        Variability::Continuous => "continuous",
    }
}

/// Knowns an output depends on during initialisation (1-based indices):
/// the initial values it is computed from.
fn initial_dependencies(layout: &Layout, role: &Role) -> Vec<usize> {
    match *role {
        Role::Q(i) => layout.index_of(|r| *r == Role::Param(Param::Q0(i))),
        Role::U(i) => layout.index_of(|r| *r == Role::Param(Param::U0(i))),
        Role::Gap(j) => layout.index_of(|r| {
            matches!(r, Role::Param(Param::Q0(_)))
                || matches!(r, Role::Param(Param::ConstraintW(c, _)) if *c == j)
                || *r == Role::Param(Param::ConstraintOffset(j))
        }),
        // The estimate starts at the initial estimate (q0_hat, u0_hat).
        Role::QHat(_) | Role::UHat(_) => {
            layout.index_of(|r| matches!(r, Role::Param(Param::Q0Hat(_)) | Role::Param(Param::U0Hat(_))))
        }
        _ => vec![],
    }
}

fn join(v: &[usize]) -> String {
    v.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(" ")
}

/// The XML text. `guid` in braces; `model_name` is the model's name.
pub fn model_description_xml(layout: &Layout, guid: &str, model_name: &str) -> String {
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    let ev = |w: &mut Writer<Vec<u8>>, e: Event| w.write_event(e).expect("writing to memory");
    ev(&mut w, Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)));

    let (title, step) = match layout.kind {
        FmuKind::Plant => ("Paoli-Schatzman plant", layout_start(layout, Param::H)),
        FmuKind::Observer => ("state observer", layout_start(layout, Param::Dt)),
    };
    let model_name_attr = format!("{} ({})", layout.kind.model_identifier(), model_name);
    let description = format!("impactobs {} for the model `{}`", title, model_name);
    let tool = format!("impactobs {}", env!("CARGO_PKG_VERSION"));
    let mut root = BytesStart::new("fmiModelDescription");
    root.push_attribute(("fmiVersion", "2.0"));
    root.push_attribute(("modelName", model_name_attr.as_str()));
    root.push_attribute(("guid", guid));
    root.push_attribute(("description", description.as_str()));
    root.push_attribute(("generationTool", tool.as_str()));
    root.push_attribute(("variableNamingConvention", "structured"));
    root.push_attribute(("numberOfEventIndicators", "0"));
    ev(&mut w, Event::Start(root));

    let mut cs = BytesStart::new("CoSimulation");
    // Both FMUs take any whole multiple of their internal step (h or dt)
    // and residual steps far shorter than it, but not arbitrary sizes (the
    // Paoli-Schatzman scheme and the observers are fixed-step schemes), so
    // neither can claim variable communication step sizes.
    let variable_step = "false";
    for (k, v) in [
        ("modelIdentifier", layout.kind.model_identifier()),
        ("needsExecutionTool", "false"),
        ("canHandleVariableCommunicationStepSize", variable_step),
        ("canInterpolateInputs", "false"),
        ("maxOutputDerivativeOrder", "0"),
        ("canRunAsynchronuously", "false"),
        ("canBeInstantiatedOnlyOncePerProcess", "false"),
        ("canNotUseMemoryManagementFunctions", "true"),
        ("canGetAndSetFMUstate", "true"),
        ("canSerializeFMUstate", "true"),
        ("providesDirectionalDerivative", "false"),
    ] {
        cs.push_attribute((k, v));
    }
    ev(&mut w, Event::Empty(cs));

    ev(&mut w, Event::Start(BytesStart::new("LogCategories")));
    for (name, desc) in LOG_CATEGORIES {
        let mut c = BytesStart::new("Category");
        c.push_attribute(("name", name));
        c.push_attribute(("description", desc));
        ev(&mut w, Event::Empty(c));
    }
    ev(&mut w, Event::End(BytesEnd::new("LogCategories")));

    // stopTime/500 (what FMUComplianceChecker and PyFMI step by unless told)
    // is 20 ms, a whole multiple of both default internal steps. The FMUs
    // are fixed-step schemes and ignore `tolerance`; it is given because
    // FMI Library based importers warn without one.
    let mut de = BytesStart::new("DefaultExperiment");
    de.push_attribute(("startTime", "0.0"));
    de.push_attribute(("stopTime", fmt_real(DEFAULT_STOP_TIME).as_str()));
    de.push_attribute(("tolerance", fmt_real(DEFAULT_TOLERANCE).as_str()));
    let step_s = fmt_real(step);
    de.push_attribute(("stepSize", step_s.as_str()));
    ev(&mut w, Event::Empty(de));

    ev(&mut w, Event::Start(BytesStart::new("ModelVariables")));
    for v in &layout.variables {
        let mut sv = BytesStart::new("ScalarVariable");
        let vr = v.vr.to_string();
        sv.push_attribute(("name", v.name.as_str()));
        sv.push_attribute(("valueReference", vr.as_str()));
        sv.push_attribute(("description", v.description.as_str()));
        sv.push_attribute(("causality", causality(v.causality)));
        sv.push_attribute(("variability", variability(v.variability)));
        if v.causality == Causality::Output {
            sv.push_attribute(("initial", "calculated"));
        }
        ev(&mut w, Event::Start(sv));
        let (tag, start) = match v.ty {
            VarType::Real => ("Real", v.start.map(fmt_real)),
            VarType::Integer => ("Integer", v.start.map(|x| format!("{}", x as i64))),
            VarType::Boolean => ("Boolean", v.start.map(|x| if x != 0.0 { "true".to_string() } else { "false".to_string() })),
        };
        let mut t = BytesStart::new(tag);
        if let Some(s) = &start {
            t.push_attribute(("start", s.as_str()));
        }
        ev(&mut w, Event::Empty(t));
        ev(&mut w, Event::End(BytesEnd::new("ScalarVariable")));
    }
    ev(&mut w, Event::End(BytesEnd::new("ModelVariables")));

    ev(&mut w, Event::Start(BytesStart::new("ModelStructure")));
    let outputs: Vec<(usize, &Role)> = layout
        .variables
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(i, v)| (i + 1, &v.role))
        .collect();
    // FMI 2.0 defines Outputs dependencies "at Communication Points
    // (CoSimulation)": which knowns (inputs) an output at t_c is a function
    // of. Inputs set at t_c act only during the following doStep; the
    // outputs at t_c are the state (estimate) computed by the last doStep,
    // so no output depends on any input at the communication point, and an
    // empty list ("depends on none of the knowns") is the true declaration
    // (fmu/README.md, "Timing of outputs and inputs"). Listing the inputs
    // would declare a direct feedthrough and an algebraic loop in every
    // closed loop plant -> observer -> controller -> plant.
    ev(&mut w, Event::Start(BytesStart::new("Outputs")));
    for (index, _) in &outputs {
        let mut u = BytesStart::new("Unknown");
        let idx = index.to_string();
        u.push_attribute(("index", idx.as_str()));
        u.push_attribute(("dependencies", ""));
        ev(&mut w, Event::Empty(u));
    }
    ev(&mut w, Event::End(BytesEnd::new("Outputs")));
    ev(&mut w, Event::Start(BytesStart::new("InitialUnknowns")));
    for (index, role) in &outputs {
        let mut u = BytesStart::new("Unknown");
        let idx = index.to_string();
        let deps = join(&initial_dependencies(layout, role));
        u.push_attribute(("index", idx.as_str()));
        u.push_attribute(("dependencies", deps.as_str()));
        ev(&mut w, Event::Empty(u));
    }
    ev(&mut w, Event::End(BytesEnd::new("InitialUnknowns")));
    ev(&mut w, Event::End(BytesEnd::new("ModelStructure")));
    ev(&mut w, Event::End(BytesEnd::new("fmiModelDescription")));
    let mut text = String::from_utf8(w.into_inner()).expect("XML is UTF-8");
    text.push('\n');
    text
}

fn layout_start(layout: &Layout, p: Param) -> f64 {
    layout
        .variables
        .iter()
        .find(|v| v.role == Role::Param(p))
        .and_then(|v| v.start)
        .unwrap_or(f64::NAN)
}
