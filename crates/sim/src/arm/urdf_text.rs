//! Elements that URDF readers accept but urdf-rs refuses, cut out of the document text.
//!
//! Only elements the model never uses are cut, so the robot built from the rest is the one
//! the document describes; each cut becomes a warning on the model. Today that is one case:
//! a `<texture/>` without a `filename` (urdfdom, and so Pinocchio, ignores it; urdf-rs
//! stops with "missing field `filename`"). Textures belong to visual materials, which the
//! model does not keep.

/// The document with the elements urdf-rs refuses cut out, and a note on what was cut;
/// `None` when there is nothing to cut (or the text is not XML roxmltree reads, in which
/// case urdf-rs's own error stands).
pub(crate) fn without_refused_elements(xml: &str) -> Option<(String, Vec<String>)> {
    let opts = roxmltree::ParsingOptions {
        allow_dtd: true,
        ..Default::default()
    };
    let doc = roxmltree::Document::parse_with_options(xml, opts).ok()?;
    let cuts: Vec<std::ops::Range<usize>> = doc
        .descendants()
        .filter(|n| n.has_tag_name("texture") && n.attribute("filename").is_none())
        .map(|n| n.range())
        .collect();
    if cuts.is_empty() {
        return None;
    }
    let mut out = String::with_capacity(xml.len());
    let mut at = 0;
    for r in &cuts {
        out.push_str(&xml[at..r.start]);
        at = r.end;
    }
    out.push_str(&xml[at..]);
    let note = format!(
        "{} <texture> element{} without a filename ignored (visual materials are not used)",
        cuts.len(),
        if cuts.len() == 1 { "" } else { "s" }
    );
    Some((out, vec![note]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textures_without_filename_are_cut() {
        let xml = r#"<robot name="r"><material name="m"><texture /></material>
            <material name="n"><texture filename="t.png"/></material><link name="a"/></robot>"#;
        let (out, notes) = without_refused_elements(xml).expect("a cut");
        assert!(!out.contains("<texture />"), "{out}");
        assert!(out.contains(r#"<texture filename="t.png"/>"#), "{out}");
        assert!(out.contains(r#"<link name="a"/>"#), "{out}");
        assert_eq!(notes.len(), 1);
        assert!(
            notes[0].starts_with("1 <texture> element without"),
            "{notes:?}"
        );
        assert!(without_refused_elements(r#"<robot name="r"><link name="a"/></robot>"#).is_none());
        assert!(without_refused_elements("not xml").is_none());
    }
}
