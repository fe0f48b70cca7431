//! The PLY header: format line, comments, elements and their properties.

use super::*;

/// An element as declared in the header.
pub(super) struct Decl {
    pub(super) name: String,
    pub(super) count: usize,
    pub(super) properties: Vec<Property>,
}

pub(super) struct Header {
    pub(super) format: PlyFormat,
    pub(super) comments: Vec<String>,
    pub(super) obj_info: Vec<String>,
    pub(super) elements: Vec<Decl>,
    pub(super) body_start: usize,
}

/// A short, printable excerpt of untrusted text for an error message.
pub(super) fn snippet(bytes: &[u8]) -> String {
    let text = String::from_utf8_lossy(&bytes[..bytes.len().min(40)]);
    let mut s: String = text.escape_debug().collect();
    if bytes.len() > 40 {
        s.push_str("...");
    }
    s
}

/// Drops the one space or tab that separates a keyword from its text.
pub(super) fn strip_separator(rest: &str) -> &str {
    rest.strip_prefix([' ', '\t']).unwrap_or(rest)
}

pub(super) fn parse_header(bytes: &[u8], path: &Path) -> Result<Header> {
    let bad_magic = || {
        let first = bytes.split(|&b| b == b'\n').next().unwrap_or(&[]);
        Error::invalid(
            path,
            "header",
            format!(
                "not a PLY file: expected the magic line `ply` at the start, found `{}`",
                snippet(first)
            ),
        )
    };
    if !bytes.starts_with(b"ply") {
        return Err(bad_magic());
    }
    let mut format: Option<PlyFormat> = None;
    let mut comments = Vec::new();
    let mut obj_info = Vec::new();
    let mut elements: Vec<Decl> = Vec::new();
    let mut pos = 0usize;
    let mut line_no = 0usize;
    loop {
        let Some(rest) = bytes.get(pos..).filter(|r| !r.is_empty()) else {
            return Err(Error::invalid(
                path,
                "header",
                format!(
                    "missing `end_header`: the file ends after {line_no} header lines \
                     (expected a line `end_header` before the data)"
                ),
            ));
        };
        let (raw, next) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => (&rest[..i], pos + i + 1),
            None => (rest, bytes.len()),
        };
        pos = next;
        line_no += 1;
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        let text = String::from_utf8_lossy(raw);
        if line_no == 1 {
            if text.trim_end() != "ply" {
                return Err(bad_magic());
            }
            continue;
        }
        let err = |msg: String| Error::invalid(path, format!("header, line {line_no}"), msg);
        let trimmed = text.trim_start();
        let (keyword, rest) = match trimmed.find(|c: char| c.is_ascii_whitespace()) {
            Some(i) => (&trimmed[..i], &trimmed[i..]),
            None => (trimmed, ""),
        };
        let tokens: Vec<&str> = rest.split_ascii_whitespace().collect();
        match keyword {
            "" => {}
            "comment" => comments.push(strip_separator(rest).to_string()),
            "obj_info" => obj_info.push(strip_separator(rest).to_string()),
            "format" => {
                if format.is_some() {
                    return Err(err("a second `format` line".into()));
                }
                let [name, version] = tokens[..] else {
                    return Err(err(format!(
                        "expected `format <ascii|binary_little_endian|binary_big_endian> 1.0`, \
                         found `{}`",
                        snippet(raw)
                    )));
                };
                let Some(f) = PlyFormat::from_header_name(name) else {
                    return Err(err(format!(
                        "unknown format `{}` (expected ascii, binary_little_endian or \
                         binary_big_endian)",
                        snippet(name.as_bytes())
                    )));
                };
                if version.parse::<f64>().ok() != Some(1.0) {
                    return Err(err(format!(
                        "unsupported PLY version `{}` (expected 1.0)",
                        snippet(version.as_bytes())
                    )));
                }
                format = Some(f);
            }
            "element" => {
                let [name, count] = tokens[..] else {
                    return Err(err(format!(
                        "expected `element <name> <count>`, found `{}`",
                        snippet(raw)
                    )));
                };
                let count = count.parse::<usize>().map_err(|_| {
                    err(format!(
                        "element {}: the count `{}` is not a non-negative integer",
                        snippet(name.as_bytes()),
                        snippet(count.as_bytes())
                    ))
                })?;
                elements.push(Decl {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(err("a `property` line before any `element` line".into()));
                };
                let ty = |name: &str| {
                    ScalarType::from_name(name).ok_or_else(|| {
                        err(format!(
                            "element {}: unknown property type `{}` (expected char, uchar, \
                             short, ushort, int, uint, float, double, int8, uint8, int16, \
                             uint16, int32, uint32, float32 or float64)",
                            element.name,
                            snippet(name.as_bytes())
                        ))
                    })
                };
                let property = match tokens[..] {
                    ["list", count, item, name] => {
                        let count_ty = ty(count)?;
                        let item_ty = ty(item)?;
                        if !count_ty.is_integer() {
                            return Err(err(format!(
                                "element {}, property {name}: the list count type must be an \
                                 integer type, not {count}",
                                element.name
                            )));
                        }
                        Property::list(name, count_ty, item_ty)
                    }
                    [t, name] if t != "list" => Property::scalar(name, ty(t)?),
                    _ => {
                        return Err(err(format!(
                            "element {}: expected `property <type> <name>` or `property list \
                             <count type> <item type> <name>`, found `{}`",
                            element.name,
                            snippet(raw)
                        )))
                    }
                };
                element.properties.push(property);
            }
            "end_header" => {
                if !tokens.is_empty() {
                    return Err(err(format!(
                        "unexpected text after `end_header`: `{}`",
                        snippet(raw)
                    )));
                }
                let Some(format) = format else {
                    return Err(err(
                        "the header has no `format` line (expected `format ascii 1.0`, \
                         `format binary_little_endian 1.0` or `format binary_big_endian 1.0`)"
                            .into(),
                    ));
                };
                return Ok(Header {
                    format,
                    comments,
                    obj_info,
                    elements,
                    body_start: pos,
                });
            }
            _ => {
                return Err(err(format!(
                    "unexpected header line `{}` (expected format, comment, obj_info, element, \
                     property or end_header; is `end_header` missing?)",
                    snippet(raw)
                )))
            }
        }
    }
}
