//! The FMI 3.0 model description, derived from the FMI 2.0 one (the single source of truth,
//! as packed: dated, with its `damper` items), so that the two cannot say different things.
//!
//! The mapping is mechanical: `Real` → `Float64`, `Integer` → `Int32`, `Enumeration` and
//! `String` keep their names; each variable's FMI 3.0 value reference is its 1-based position
//! in ModelVariables (FMI 2.0's `derivative` and `dependencies` are such positions, so they
//! carry over as they are), and `time` (value reference 0) is the independent variable FMI 3.0
//! requires. The runtime (`loli_fmu::fmi3`) reads value references the same way.

use roxmltree::{Document, Node};
use std::fmt::Write;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// ` name="value"` for each attribute of `n` in `names` that it has, renamed by `rename`.
fn attrs(n: Node, names: &[&str], rename: &[(&str, &str)]) -> String {
    let mut out = String::new();
    for &a in names {
        if let Some(v) = n.attribute(a) {
            let name = rename.iter().find(|(from, _)| *from == a).map_or(a, |(_, to)| to);
            write!(out, " {name}=\"{}\"", esc(v)).unwrap();
        }
    }
    out
}

fn child<'a, 'i>(n: Node<'a, 'i>, tag: &str) -> Option<Node<'a, 'i>> {
    n.children().find(|c| c.has_tag_name(tag))
}

/// The FMI 3.0 element name of an FMI 2.0 type element.
fn type3(tag: &str) -> &'static str {
    match tag {
        "Real" => "Float64",
        "Integer" => "Int32",
        "Boolean" => "Boolean",
        "String" => "String",
        "Enumeration" => "Enumeration",
        other => panic!("FMI 2.0 type {other} has no FMI 3.0 counterpart here"),
    }
}

/// Does the model offer directional derivatives (then adjoint ones too: same exact partials)?
fn provides_derivatives(iface: Node) -> bool {
    iface.attribute("providesDirectionalDerivative") == Some("true")
}

/// The FMI 3.0 model description of the FMI 2.0 one `xml2`.
pub fn model_description(xml2: &str) -> String {
    let doc = Document::parse(xml2).expect("the packed FMI 2.0 model description parses");
    let root = doc.root_element();
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<fmiModelDescription\n  fmiVersion=\"3.0\"");
    for a in [
        "modelName",
        "description",
        "author",
        "version",
        "copyright",
        "license",
        "generationTool",
        "generationDateAndTime",
        "variableNamingConvention",
    ] {
        if let Some(v) = root.attribute(a) {
            write!(x, "\n  {a}=\"{}\"", esc(v)).unwrap();
        }
    }
    write!(x, "\n  instantiationToken=\"{}\">\n", esc(root.attribute("guid").expect("a GUID"))).unwrap();
    let common = |n: Node| {
        let mut s = attrs(
            n,
            &["modelIdentifier", "canGetAndSetFMUstate", "canSerializeFMUstate"],
            &[("canGetAndSetFMUstate", "canGetAndSetFMUState"), ("canSerializeFMUstate", "canSerializeFMUState")],
        );
        if provides_derivatives(n) {
            s.push_str(" providesDirectionalDerivatives=\"true\" providesAdjointDerivatives=\"true\"");
        }
        s
    };
    if let Some(me) = child(root, "ModelExchange") {
        let needs = me.attribute("completedIntegratorStepNotNeeded") != Some("true");
        writeln!(x, "  <ModelExchange{} needsCompletedIntegratorStep=\"{needs}\"/>", common(me)).unwrap();
    }
    if let Some(cs) = child(root, "CoSimulation") {
        let var = attrs(cs, &["canHandleVariableCommunicationStepSize"], &[]);
        writeln!(x, "  <CoSimulation{}{var} hasEventMode=\"false\"/>", common(cs)).unwrap();
    }
    if let Some(units) = child(root, "UnitDefinitions") {
        // FMI 3.0's units are FMI 2.0's
        x.push_str("  ");
        x.push_str(&xml2[units.range()]);
        x.push('\n');
    }
    if let Some(types) = child(root, "TypeDefinitions") {
        x.push_str("  <TypeDefinitions>\n");
        for st in types.children().filter(|n| n.has_tag_name("SimpleType")) {
            let ty = st.children().find(|n| n.is_element()).expect("a SimpleType has a type");
            let head = format!(
                "{}{}",
                attrs(st, &["name", "description"], &[]),
                attrs(ty, &["quantity", "unit", "displayUnit", "relativeQuantity", "min", "max", "nominal", "unbounded"], &[])
            );
            let tag = format!("{}Type", type3(ty.tag_name().name()));
            let items: Vec<Node> = ty.children().filter(|n| n.has_tag_name("Item")).collect();
            if items.is_empty() {
                writeln!(x, "    <{tag}{head}/>").unwrap();
            } else {
                writeln!(x, "    <{tag}{head}>").unwrap();
                for i in items {
                    writeln!(x, "      <Item{}/>", attrs(i, &["name", "value", "description"], &[])).unwrap();
                }
                writeln!(x, "    </{tag}>").unwrap();
            }
        }
        x.push_str("  </TypeDefinitions>\n");
    }
    for el in ["LogCategories", "DefaultExperiment"] {
        if let Some(n) = child(root, el) {
            x.push_str("  ");
            x.push_str(&xml2[n.range()]);
            x.push('\n');
        }
    }
    x.push_str("  <ModelVariables>\n");
    x.push_str("    <Float64 name=\"time\" valueReference=\"0\" causality=\"independent\" variability=\"continuous\" description=\"Simulation time\"/>\n");
    let vars = child(root, "ModelVariables").expect("ModelVariables");
    for (k, sv) in vars.children().filter(|n| n.has_tag_name("ScalarVariable")).enumerate() {
        let ty = sv.children().find(|n| n.is_element()).expect("a variable has a type");
        let tag = type3(ty.tag_name().name());
        let head = format!(
            "{} valueReference=\"{}\"{}",
            attrs(sv, &["name"], &[]),
            k + 1,
            attrs(sv, &["description", "causality", "variability", "initial", "canHandleMultipleSetPerTimeInstant"], &[])
        );
        let own = attrs(
            ty,
            &[
                "declaredType",
                "quantity",
                "unit",
                "displayUnit",
                "relativeQuantity",
                "min",
                "max",
                "nominal",
                "unbounded",
                "derivative",
                "reinit",
            ],
            &[],
        );
        match (tag, ty.attribute("start")) {
            // a String's start is an element of its own
            ("String", Some(start)) => writeln!(x, "    <String{head}{own}><Start value=\"{}\"/></String>", esc(start)).unwrap(),
            (_, Some(start)) => writeln!(x, "    <{tag}{head}{own} start=\"{}\"/>", esc(start)).unwrap(),
            (_, None) => writeln!(x, "    <{tag}{head}{own}/>").unwrap(),
        }
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    let ms = child(root, "ModelStructure").expect("ModelStructure");
    for (list, el) in [("Outputs", "Output"), ("Derivatives", "ContinuousStateDerivative"), ("InitialUnknowns", "InitialUnknown")] {
        for u in child(ms, list).into_iter().flat_map(|l| l.children().filter(|n| n.has_tag_name("Unknown"))) {
            writeln!(x, "    <{el}{}/>", attrs(u, &["index", "dependencies", "dependenciesKind"], &[("index", "valueReference")])).unwrap();
        }
    }
    x.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    x
}

/// `terminalsAndIcons/terminalsAndIcons.xml`: the damper's relative flange motion and its force
/// as one terminal, so that a tool can connect the FMU as a component between two flanges.
pub fn terminals(model: &str) -> Option<String> {
    (model == "damper").then(|| {
        let member = |var: &str, member: &str| format!("      <TerminalMemberVariable variableName=\"{var}\" memberName=\"{member}\" variableKind=\"signal\"/>\n");
        format!(
            "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<fmiTerminalsAndIcons fmiVersion=\"3.0\">\n  <Terminals>\n    \
             <Terminal name=\"flanges\" matchingRule=\"bus\" terminalKind=\"org.loli.damper.RelativeFlanges\" description=\"The damper between its two mechanical flanges (rod and body): their relative velocity, acceleration and length in, the force between them out (positive in rebound)\">\n\
             {}{}{}{}    </Terminal>\n  </Terminals>\n</fmiTerminalsAndIcons>\n",
            member("v", "v"),
            member("a", "a"),
            member("l", "s_rel"),
            member("F", "f"),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use loli_fmu::registry::{Kind, MODELS};

    #[test]
    fn every_variable_keeps_its_position_type_and_attributes() {
        for m in MODELS {
            let xml3 = model_description(m.xml);
            let doc = Document::parse(&xml3).unwrap();
            let root = doc.root_element();
            assert_eq!(root.attribute("fmiVersion"), Some("3.0"));
            assert_eq!(root.attribute("instantiationToken"), Some(m.guid), "{}", m.id);
            let vars: Vec<Node> = child(root, "ModelVariables").unwrap().children().filter(|n| n.is_element()).collect();
            assert_eq!(vars.len(), m.variables.len() + 1, "{}: time and every variable", m.id);
            assert_eq!((vars[0].attribute("name"), vars[0].attribute("causality")), (Some("time"), Some("independent")));
            for (k, (v3, v)) in vars[1..].iter().zip(m.variables).enumerate() {
                assert_eq!(v3.attribute("name"), Some(v.name));
                assert_eq!(v3.attribute("valueReference"), Some((k + 1).to_string().as_str()), "{}", v.name);
                let tag = match (v.kind, v.enumeration) {
                    (Kind::Real, _) => "Float64",
                    (Kind::Integer, false) => "Int32",
                    (Kind::Integer, true) => "Enumeration",
                    (Kind::Boolean, _) => "Boolean",
                    (Kind::String, _) => "String",
                };
                assert_eq!(v3.tag_name().name(), tag, "{}", v.name);
                if let Some(start) = v.start {
                    let got = if tag == "String" { child(*v3, "Start").and_then(|s| s.attribute("value")) } else { v3.attribute("start") };
                    assert_eq!(got, Some(start), "{}", v.name);
                }
            }
            // a derivative names its state by value reference, and the structure lists every
            // state derivative the runtime integrates
            let derivs: Vec<Node> = doc.descendants().filter(|n| n.has_tag_name("ContinuousStateDerivative")).collect();
            assert_eq!(derivs.len(), m.states.len(), "{}", m.id);
            for d in derivs {
                let vr: usize = d.attribute("valueReference").unwrap().parse().unwrap();
                let state: usize = vars[vr].attribute("derivative").unwrap().parse().unwrap();
                let (s2, d2) = (m.variables[state - 1].vr, m.variables[vr - 1].vr);
                assert!(m.states.contains(&(s2, d2)), "{}: {} is not der({})", m.id, m.variables[vr - 1].name, m.variables[state - 1].name);
            }
        }
    }

    #[test]
    fn the_damper_terminal_names_existing_variables() {
        let t = terminals("damper").unwrap();
        let doc = Document::parse(&t).unwrap();
        let damper = MODELS.iter().find(|m| m.id == "damper").unwrap();
        let names: Vec<&str> = doc.descendants().filter_map(|n| n.attribute("variableName")).collect();
        assert_eq!(names, ["v", "a", "l", "F"]);
        assert!(names.iter().all(|n| damper.variables.iter().any(|v| v.name == *n)));
        assert!(terminals("quarter_car").is_none());
    }
}
