//! A structural check of the report page (closed tags, referenced files exist).

/// Elements of the report that have no end tag.
const VOID_ELEMENTS: &[&str] = &["meta", "img", "br", "wbr", "hr", "link", "input"];

/// Checks a report page: it starts with the doctype, every non-void element is closed in order,
/// and every `src` / `href` names a file that exists in `dir` (the report's folder). Returns the
/// referenced files.
///
/// # Errors
/// A message naming the first unclosed or mismatched tag, or the first missing file.
pub fn check_page(html: &str, dir: &std::path::Path) -> std::result::Result<Vec<String>, String> {
    if !html.starts_with("<!DOCTYPE html>") {
        return Err("the page does not start with <!DOCTYPE html>".into());
    }
    let mut open: Vec<String> = Vec::new();
    let mut referenced = Vec::new();
    let mut rest = &html["<!DOCTYPE html>".len()..];
    while let Some(i) = rest.find('<') {
        rest = &rest[i + 1..];
        let end = rest
            .find('>')
            .ok_or_else(|| format!("unterminated tag at …{}", &rest[..rest.len().min(40)]))?;
        let tag = &rest[..end];
        rest = &rest[end + 1..];
        if let Some(name) = tag.strip_prefix('/') {
            match open.pop() {
                Some(o) if o == name => {}
                other => return Err(format!("</{name}> closes {other:?}")),
            }
            continue;
        }
        let name: String = tag
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric())
            .collect::<String>()
            .to_ascii_lowercase();
        if name.is_empty() {
            return Err(format!("malformed tag <{tag}>"));
        }
        for attribute in ["src=\"", "href=\""] {
            if let Some(a) = tag.find(attribute) {
                let value = &tag[a + attribute.len()..];
                let value = &value[..value.find('"').ok_or("unterminated attribute")?];
                let file = value.replace("&amp;", "&").replace("&quot;", "\"");
                if !dir.join(&file).is_file() {
                    return Err(format!(
                        "<{name}> refers to {file}, which is not in {}",
                        dir.display()
                    ));
                }
                referenced.push(file);
            }
        }
        if name == "style" {
            let close = rest.find("</style>").ok_or("<style> is not closed")?;
            rest = &rest[close + "</style>".len()..];
            continue;
        }
        if !VOID_ELEMENTS.contains(&name.as_str()) {
            open.push(name);
        }
    }
    match open.last() {
        Some(o) => Err(format!("<{o}> is not closed")),
        None => Ok(referenced),
    }
}
