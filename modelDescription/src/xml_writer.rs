//! What the FMI 2.0 (xml.rs) and FMI 3.0 (xml3.rs) modelDescription.xml
//! writers write alike: the indented document, the root element's common
//! attributes, LogCategories, DefaultExperiment, the attributes every
//! variable carries, start values and ModelStructure dependencies.

use crate::layout::{FmuKind, VarType};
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

/// An indented XML document in memory, started with its declaration.
pub(crate) struct XmlDoc(Writer<Vec<u8>>);

impl XmlDoc {
    pub(crate) fn new() -> XmlDoc {
        let mut doc = XmlDoc(Writer::new_with_indent(Vec::new(), b' ', 2));
        doc.event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)));
        doc
    }

    fn event(&mut self, e: Event) {
        self.0.write_event(e).expect("writing to memory");
    }

    /// An element with children (closed by [`XmlDoc::end`]).
    pub(crate) fn start(&mut self, e: BytesStart) {
        self.event(Event::Start(e));
    }

    /// An element with children and no attributes.
    pub(crate) fn open(&mut self, tag: &str) {
        self.start(BytesStart::new(tag));
    }

    /// An element without children.
    pub(crate) fn empty(&mut self, e: BytesStart) {
        self.event(Event::Empty(e));
    }

    pub(crate) fn end(&mut self, tag: &str) {
        self.event(Event::End(BytesEnd::new(tag)));
    }

    /// The text, ending in a newline.
    pub(crate) fn finish(self) -> String {
        let mut text = String::from_utf8(self.0.into_inner()).expect("XML is UTF-8");
        text.push('\n');
        text
    }
}

/// `fmiModelDescription` with the attributes of both versions up to
/// `variableNamingConvention`; `token` is (`guid` or
/// `instantiationToken`, its value), `note` follows the description.
pub(crate) fn root(kind: FmuKind, fmi_version: &str, token: (&str, &str), model_name: &str, note: &str) -> BytesStart<'static> {
    let title = match kind {
        FmuKind::Plant => "Paoli-Schatzman plant",
        FmuKind::Observer => "state observer",
    };
    let model_name_attr = format!("{} ({})", kind.model_identifier(), model_name);
    let description = format!("impactobs {} for the model `{}`{}", title, model_name, note);
    let tool = format!("impactobs {}", env!("CARGO_PKG_VERSION"));
    let mut root = BytesStart::new("fmiModelDescription");
    root.push_attribute(("fmiVersion", fmi_version));
    root.push_attribute(("modelName", model_name_attr.as_str()));
    root.push_attribute(token);
    root.push_attribute(("description", description.as_str()));
    root.push_attribute(("generationTool", tool.as_str()));
    root.push_attribute(("variableNamingConvention", "structured"));
    root
}

/// LogCategories; `fmi` ("fmi2" or "fmi3") names the status in the descriptions.
pub(crate) fn log_categories(doc: &mut XmlDoc, fmi: &str) {
    doc.open("LogCategories");
    for (name, desc) in LOG_CATEGORIES {
        let mut c = BytesStart::new("Category");
        c.push_attribute(("name", name));
        c.push_attribute(("description", desc.replace("fmi2", fmi).as_str()));
        doc.empty(c);
    }
    doc.end("LogCategories");
}

/// DefaultExperiment with `stepSize` `step` (text).
pub(crate) fn default_experiment(doc: &mut XmlDoc, step: &str) {
    // stopTime/500 (what FMUComplianceChecker and PyFMI step by unless told)
    // is 20 ms, a whole multiple of both default internal steps. The FMUs
    // are fixed-step schemes and ignore `tolerance`; it is given because
    // FMI Library based importers warn without one.
    let mut de = BytesStart::new("DefaultExperiment");
    de.push_attribute(("startTime", "0.0"));
    de.push_attribute(("stopTime", fmt_real(DEFAULT_STOP_TIME).as_str()));
    de.push_attribute(("tolerance", fmt_real(DEFAULT_TOLERANCE).as_str()));
    de.push_attribute(("stepSize", step));
    doc.empty(de);
}

/// A variable element `tag` with the attributes both versions give every
/// variable: name, valueReference, description, causality, variability
/// and, for outputs, initial="calculated".
pub(crate) fn variable(tag: &'static str, name: &str, vr: u32, description: &str, causality: &str, variability: &str) -> BytesStart<'static> {
    let mut e = BytesStart::new(tag);
    e.push_attribute(("name", name));
    e.push_attribute(("valueReference", vr.to_string().as_str()));
    e.push_attribute(("description", description));
    e.push_attribute(("causality", causality));
    e.push_attribute(("variability", variability));
    if causality == "output" {
        e.push_attribute(("initial", "calculated"));
    }
    e
}

/// A start value as the XML writes it for a variable of type `ty`.
pub(crate) fn start_value(ty: VarType, x: f64) -> String {
    match ty {
        VarType::Real => fmt_real(x),
        VarType::Integer => format!("{}", x as i64),
        VarType::Boolean => (if x != 0.0 { "true" } else { "false" }).to_string(),
    }
}

/// A ModelStructure entry: `tag` with `key` (index or valueReference) and
/// its dependencies (space-separated).
pub(crate) fn dependencies<T: ToString>(doc: &mut XmlDoc, tag: &str, key: (&str, usize), deps: &[T]) {
    let mut u = BytesStart::new(tag);
    u.push_attribute((key.0, key.1.to_string().as_str()));
    let deps = deps.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(" ");
    u.push_attribute(("dependencies", deps.as_str()));
    doc.empty(u);
}
