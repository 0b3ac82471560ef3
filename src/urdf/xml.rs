//! What strict XML parsers reject in URDFs from the field, made acceptable without changing
//! the robot: exporters add extension elements and attributes with namespace prefixes they
//! never declare (`<drake:proximity_properties>`, `drake:declare_convex="true"`).

/// Declares every namespace prefix the document uses but does not declare, on its `<robot>`
/// element. Returns the text and the prefixes declared (empty when nothing changed). The
/// elements themselves stay: the URDF reader ignores what it does not know.
pub fn declare_prefixes(text: &str) -> (String, Vec<String>) {
    // Declarations and uses are read from start tags only: comments may mention either.
    let mut declared: Vec<&str> = Vec::new();
    let mut seen: Vec<&str> = Vec::new();
    for tag in tags(text) {
        let name = tag
            .split(|c: char| c.is_whitespace() || c == '/')
            .next()
            .unwrap_or_default();
        for qualified in std::iter::once(name).chain(attribute_names(tag)) {
            if let Some(p) = qualified.strip_prefix("xmlns:") {
                declared.push(p);
            } else if let Some((prefix, _)) = qualified.split_once(':') {
                seen.push(prefix);
            }
        }
    }
    let mut used: Vec<String> = Vec::new();
    for prefix in seen {
        if !prefix.is_empty()
            && prefix != "xml"
            && prefix != "xmlns"
            && !declared.contains(&prefix)
            && !used.iter().any(|p| p == prefix)
        {
            used.push(prefix.to_string());
        }
    }
    if used.is_empty() {
        return (text.to_string(), used);
    }
    let Some(robot) = find_robot_tag(text) else {
        return (text.to_string(), Vec::new());
    };
    let declarations: String = used
        .iter()
        .map(|p| format!(" xmlns:{p}=\"urn:pathint:undeclared:{p}\""))
        .collect();
    let mut out = String::with_capacity(text.len() + declarations.len());
    out.push_str(&text[..robot]);
    out.push_str(&declarations);
    out.push_str(&text[robot..]);
    (out, used)
}

/// Blanks out every `<texture>` element without a `filename` (exporters write `<texture />`
/// into materials; urdfdom ignores it, urdf-rs refuses the file). Returns the text, with the
/// same length and line breaks so that later messages keep their line numbers, and the line
/// of each texture dropped.
pub fn drop_unnamed_textures(text: &str) -> (String, Vec<usize>) {
    let mut out = text.to_string();
    let mut lines = Vec::new();
    let mut from = 0;
    while let Some(i) = text[from..].find("<texture") {
        let start = from + i;
        let after = start + "<texture".len();
        from = after;
        if !text[after..].starts_with(|c: char| c.is_whitespace() || c == '/' || c == '>') {
            continue;
        }
        let Some(close) = text[after..].find('>') else {
            break;
        };
        let tag_end = after + close + 1;
        let tag = &text[start + 1..tag_end - 1];
        if attribute_names(tag).contains(&"filename") {
            continue;
        }
        let end = if tag.ends_with('/') {
            tag_end
        } else {
            match text[tag_end..].find("</texture>") {
                Some(e) => tag_end + e + "</texture>".len(),
                None => continue,
            }
        };
        if in_comment(text, start) {
            continue;
        }
        lines.push(text[..start].matches('\n').count() + 1);
        let blank: String = text[start..end]
            .chars()
            .map(|c| if c == '\n' { '\n' } else { ' ' })
            .collect();
        out.replace_range(start..end, &blank);
        from = end;
    }
    (out, lines)
}

/// Whether byte `at` lies inside a `<!-- -->` comment.
fn in_comment(text: &str, at: usize) -> bool {
    match text[..at].rfind("<!--") {
        Some(open) => !text[open..at].contains("-->"),
        None => false,
    }
}

/// The insides of start tags (`name attr="v" ...`), skipping comments, declarations and end
/// tags.
fn tags(text: &str) -> impl Iterator<Item = &str> {
    let mut rest = text;
    std::iter::from_fn(move || {
        loop {
            let open = rest.find('<')?;
            rest = &rest[open + 1..];
            if let Some(after) = rest.strip_prefix("!--") {
                let end = after.find("-->")?;
                rest = &after[end + 3..];
                continue;
            }
            let close = rest.find('>')?;
            let tag = &rest[..close];
            rest = &rest[close + 1..];
            if tag.starts_with('/') || tag.starts_with('?') || tag.starts_with('!') {
                continue;
            }
            return Some(tag);
        }
    })
}

/// Attribute names of a start tag's inside (`name a="1" b = '2'`): the element name first
/// is skipped, quoted values are jumped over.
fn attribute_names(tag: &str) -> Vec<&str> {
    let mut names = Vec::new();
    let bytes = tag.as_bytes();
    let skip_space = |mut i: usize| {
        while i < bytes.len() && bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        i
    };
    // The element name.
    let mut i = tag.find(|c: char| c.is_whitespace()).unwrap_or(tag.len());
    loop {
        i = skip_space(i);
        let start = i;
        while i < bytes.len() && !bytes[i].is_ascii_whitespace() && bytes[i] != b'=' {
            i += 1;
        }
        if i == start {
            return names;
        }
        let name = &tag[start..i];
        i = skip_space(i);
        if i >= bytes.len() || bytes[i] != b'=' {
            return names;
        }
        names.push(name);
        i = skip_space(i + 1);
        let Some(&q) = bytes.get(i).filter(|&&q| q == b'"' || q == b'\'') else {
            return names;
        };
        match tag[i + 1..].find(q as char) {
            Some(end) => i = i + 1 + end + 1,
            None => return names,
        }
    }
}

/// Byte offset just after `<robot` in the document's root start tag.
fn find_robot_tag(text: &str) -> Option<usize> {
    let mut from = 0;
    while let Some(i) = text[from..].find("<robot") {
        let at = from + i + "<robot".len();
        if text[at..].starts_with(|c: char| c.is_whitespace() || c == '>' || c == '/') {
            return Some(at);
        }
        from = at;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undeclared_prefixes_are_declared_on_the_robot() {
        let text = r#"<?xml version="1.0"?>
<!-- <ignored:comment> -->
<robot name="r" xmlns:xacro="http://ros.org/wiki/xacro">
  <link name="a"><collision><drake:proximity_properties drake:mu="1"/></collision></link>
  <xacro:property name="x" value="1"/>
  <joint name="j" type="fixed" gz:flag="on"><parent link="a"/><child link="b"/></joint>
</robot>"#;
        let (out, prefixes) = declare_prefixes(text);
        assert_eq!(prefixes, ["drake", "gz"]);
        assert!(out.contains(r#"<robot xmlns:drake="urn:pathint:undeclared:drake" xmlns:gz="#));
        let (again, none) = declare_prefixes(&out);
        assert!(none.is_empty());
        assert_eq!(again, out);
    }

    #[test]
    fn textures_without_a_filename_are_blanked_keeping_the_lines() {
        let text = "<robot>\n<material name=\"m\"><color rgba=\"1 0 0 1\"/>\n<texture />\n\
                    <texture\n></texture><texture filename=\"t.png\"/><!-- <texture/> -->\n\
                    </material></robot>";
        let (out, lines) = drop_unnamed_textures(text);
        assert_eq!(lines, [3, 4]);
        assert_eq!(out.len(), text.len());
        assert_eq!(out.matches('\n').count(), text.matches('\n').count());
        assert_eq!(out.matches("<texture").count(), 2, "{out}");
        assert!(out.contains("<texture filename=\"t.png\"/>"));
        assert!(out.contains("<!-- <texture/> -->"));
    }

    #[test]
    fn attribute_names_skip_quoted_text() {
        assert_eq!(
            attribute_names(r#"mesh filename="a:b=c.stl" drake:x = "1" scale='1 1 1'/"#),
            ["filename", "drake:x", "scale"]
        );
    }
}
