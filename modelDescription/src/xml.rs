//! modelDescription.xml (FMI 2.0 Co-Simulation) for a [`Layout`].

use crate::layout::{Causality, FmuKind, Layout, Param, Role};
use crate::xml_writer::{self, XmlDoc};
// Shared with the FMI 3.0 writer; public here, where they always were.
pub use crate::xml_writer::{fmt_real, DEFAULT_STOP_TIME, DEFAULT_TOLERANCE, LOG_CATEGORIES};
use quick_xml::events::BytesStart;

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

/// The XML text. `guid` in braces; `model_name` is the model's name.
pub fn model_description_xml(layout: &Layout, guid: &str, model_name: &str) -> String {
    let mut doc = XmlDoc::new();
    let step = match layout.kind {
        FmuKind::Plant => layout_start(layout, Param::H),
        FmuKind::Observer => layout_start(layout, Param::Dt),
    };
    let mut root = xml_writer::root(layout.kind, "2.0", ("guid", guid), model_name, "");
    root.push_attribute(("numberOfEventIndicators", "0"));
    doc.start(root);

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
    doc.empty(cs);
    xml_writer::log_categories(&mut doc, "fmi2");
    xml_writer::default_experiment(&mut doc, &fmt_real(step));

    doc.open("ModelVariables");
    for v in &layout.variables {
        doc.start(xml_writer::variable("ScalarVariable", &v.name, v.vr, &v.description, v.causality.name(), v.variability.name()));
        let mut t = BytesStart::new(v.ty.name());
        if let Some(x) = v.start {
            t.push_attribute(("start", xml_writer::start_value(v.ty, x).as_str()));
        }
        doc.empty(t);
        doc.end("ScalarVariable");
    }
    doc.end("ModelVariables");

    doc.open("ModelStructure");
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
    doc.open("Outputs");
    for (index, _) in &outputs {
        xml_writer::dependencies::<usize>(&mut doc, "Unknown", ("index", *index), &[]);
    }
    doc.end("Outputs");
    doc.open("InitialUnknowns");
    for (index, role) in &outputs {
        xml_writer::dependencies(&mut doc, "Unknown", ("index", *index), &initial_dependencies(layout, role));
    }
    doc.end("InitialUnknowns");
    doc.end("ModelStructure");
    doc.end("fmiModelDescription");
    doc.finish()
}

fn layout_start(layout: &Layout, p: Param) -> f64 {
    layout
        .variables
        .iter()
        .find(|v| v.role == Role::Param(p))
        .and_then(|v| v.start)
        .unwrap_or(f64::NAN)
}
