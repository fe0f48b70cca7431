//! PLY (Stanford polygon file format) reading and writing, for meshes and point clouds.
//!
//! The data model is columnar and generic: a [`Ply`] holds [`Element`]s (`vertex`,
//! `face`, or any other, such as `material` or `edge`), each with its declared
//! [`Property`]s and one column of values per property ([`PropertyData`]). Every PLY
//! scalar type fits exactly in an `f64`, so all values are stored as `f64` whatever their
//! declared type; the declared type is kept, so that a file written back has the same
//! layout. Turning a `Ply` into a triangle mesh is left to the mesh module, which looks up
//! `x y z`, `vertex_indices` (or `vertex_index`) and the other usual properties itself.
//!
//! [`read_ply`] and [`parse_ply`] accept the three formats (`ascii`,
//! `binary_little_endian`, `binary_big_endian`), both the classic type names (`char`,
//! `uchar`, `short`, `ushort`, `int`, `uint`, `float`, `double`) and the sized ones
//! (`int8` ... `float64`), list properties of any types, and unknown elements and
//! properties, so that every BOP `models/*.ply` loads. ASCII tokens of `float`
//! properties are parsed as `f32`, so that an ASCII file and its binary equivalent give
//! the same values; other tokens are parsed as `f64` and kept as written.
//!
//! Errors name the file and the field: `header, line N` for the header (lines counted
//! from 1), `element NAME` when the body is shorter than the declared row count,
//! `element NAME, row R, property P` (rows counted from 0) for a malformed value, and
//! `body` for data left over after the last element.
//!
//! [`write_ply`] and [`ply_to_bytes`] write a `Ply` in its `format`, with the classic
//! type names; [`Ply::check`] validates a `Ply` (column lengths and kinds) before writing.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::Path;

/// Encoding of a PLY body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlyFormat {
    /// `format ascii 1.0`: whitespace-separated decimal tokens.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
    /// `format binary_big_endian 1.0`.
    BinaryBigEndian,
}

impl PlyFormat {
    /// The name used on the header's `format` line (`ascii`, `binary_little_endian`,
    /// `binary_big_endian`).
    pub fn header_name(self) -> &'static str {
        match self {
            PlyFormat::Ascii => "ascii",
            PlyFormat::BinaryLittleEndian => "binary_little_endian",
            PlyFormat::BinaryBigEndian => "binary_big_endian",
        }
    }

    /// The format named `name` on a header's `format` line, if it is one of the three.
    pub fn from_header_name(name: &str) -> Option<Self> {
        match name {
            "ascii" => Some(PlyFormat::Ascii),
            "binary_little_endian" => Some(PlyFormat::BinaryLittleEndian),
            "binary_big_endian" => Some(PlyFormat::BinaryBigEndian),
            _ => None,
        }
    }
}

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ScalarType {
    /// `char` / `int8`: signed 8-bit integer.
    I8,
    /// `uchar` / `uint8`: unsigned 8-bit integer.
    U8,
    /// `short` / `int16`: signed 16-bit integer.
    I16,
    /// `ushort` / `uint16`: unsigned 16-bit integer.
    U16,
    /// `int` / `int32`: signed 32-bit integer.
    I32,
    /// `uint` / `uint32`: unsigned 32-bit integer.
    U32,
    /// `float` / `float32`: 32-bit IEEE float.
    F32,
    /// `double` / `float64`: 64-bit IEEE float.
    F64,
}

impl ScalarType {
    /// The type named `name` in a header: a classic name (`char`, `uchar`, `short`,
    /// `ushort`, `int`, `uint`, `float`, `double`) or a sized one (`int8`, `uint8`,
    /// `int16`, `uint16`, `int32`, `uint32`, `float32`, `float64`).
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => ScalarType::I8,
            "uchar" | "uint8" => ScalarType::U8,
            "short" | "int16" => ScalarType::I16,
            "ushort" | "uint16" => ScalarType::U16,
            "int" | "int32" => ScalarType::I32,
            "uint" | "uint32" => ScalarType::U32,
            "float" | "float32" => ScalarType::F32,
            "double" | "float64" => ScalarType::F64,
            _ => return None,
        })
    }

    /// The classic name of the type (`char`, `uchar`, ..., `double`), as written by
    /// [`write_ply`].
    pub fn name(self) -> &'static str {
        match self {
            ScalarType::I8 => "char",
            ScalarType::U8 => "uchar",
            ScalarType::I16 => "short",
            ScalarType::U16 => "ushort",
            ScalarType::I32 => "int",
            ScalarType::U32 => "uint",
            ScalarType::F32 => "float",
            ScalarType::F64 => "double",
        }
    }

    /// Size of one value in a binary body, in bytes.
    pub fn size(self) -> usize {
        match self {
            ScalarType::I8 | ScalarType::U8 => 1,
            ScalarType::I16 | ScalarType::U16 => 2,
            ScalarType::I32 | ScalarType::U32 | ScalarType::F32 => 4,
            ScalarType::F64 => 8,
        }
    }

    /// Whether the type is an integer type (everything but `float` and `double`).
    pub fn is_integer(self) -> bool {
        !matches!(self, ScalarType::F32 | ScalarType::F64)
    }

    /// Largest value of the type.
    pub fn max_value(self) -> f64 {
        match self {
            ScalarType::I8 => f64::from(i8::MAX),
            ScalarType::U8 => f64::from(u8::MAX),
            ScalarType::I16 => f64::from(i16::MAX),
            ScalarType::U16 => f64::from(u16::MAX),
            ScalarType::I32 => f64::from(i32::MAX),
            ScalarType::U32 => f64::from(u32::MAX),
            ScalarType::F32 => f64::from(f32::MAX),
            ScalarType::F64 => f64::MAX,
        }
    }
}

/// The type of a property: one scalar per row, or a list per row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PropertyKind {
    /// `property <type> <name>`: one value per row.
    Scalar(ScalarType),
    /// `property list <count type> <item type> <name>`: a list of values per row.
    List {
        /// Type of the item count that precedes each list (an integer type).
        count: ScalarType,
        /// Type of each item.
        item: ScalarType,
    },
}

/// A property declared for an element.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Property {
    /// Property name (`x`, `red`, `vertex_indices`, ...).
    pub name: String,
    /// Scalar or list, with its types.
    pub kind: PropertyKind,
}

impl Property {
    /// A scalar property.
    pub fn scalar(name: impl Into<String>, ty: ScalarType) -> Self {
        Property {
            name: name.into(),
            kind: PropertyKind::Scalar(ty),
        }
    }

    /// A list property.
    pub fn list(name: impl Into<String>, count: ScalarType, item: ScalarType) -> Self {
        Property {
            name: name.into(),
            kind: PropertyKind::List { count, item },
        }
    }
}

/// The values of one property for all rows of an element.
#[derive(Debug, Clone, PartialEq)]
pub enum PropertyData {
    /// One value per row (for a [`PropertyKind::Scalar`] property).
    Scalar(Vec<f64>),
    /// One list per row (for a [`PropertyKind::List`] property).
    List(Vec<Vec<f64>>),
}

impl PropertyData {
    /// Number of rows held.
    pub fn len(&self) -> usize {
        match self {
            PropertyData::Scalar(v) => v.len(),
            PropertyData::List(v) => v.len(),
        }
    }

    /// Whether no rows are held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One element of a PLY file (`vertex`, `face`, ...) with its data, column by column.
#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    /// Element name.
    pub name: String,
    /// Number of rows.
    pub count: usize,
    /// Declared properties, in file order.
    pub properties: Vec<Property>,
    /// `data[i]` holds the values of `properties[i]`, `count` rows each.
    pub data: Vec<PropertyData>,
}

impl Element {
    /// An element with `count` rows and no properties yet.
    pub fn new(name: impl Into<String>, count: usize) -> Self {
        Element {
            name: name.into(),
            count,
            properties: Vec::new(),
            data: Vec::new(),
        }
    }

    /// Appends a scalar property with its values (which should hold `count` values).
    pub fn add_scalar(&mut self, name: impl Into<String>, ty: ScalarType, values: Vec<f64>) {
        self.properties.push(Property::scalar(name, ty));
        self.data.push(PropertyData::Scalar(values));
    }

    /// Appends a list property with its lists (which should hold `count` lists).
    pub fn add_list(
        &mut self,
        name: impl Into<String>,
        count: ScalarType,
        item: ScalarType,
        lists: Vec<Vec<f64>>,
    ) {
        self.properties.push(Property::list(name, count, item));
        self.data.push(PropertyData::List(lists));
    }

    /// Index of the first property called `name`.
    pub fn property_index(&self, name: &str) -> Option<usize> {
        self.properties.iter().position(|p| p.name == name)
    }

    /// The first property called `name`.
    pub fn property(&self, name: &str) -> Option<&Property> {
        self.properties.iter().find(|p| p.name == name)
    }

    /// Whether the element has a property called `name`.
    pub fn has(&self, name: &str) -> bool {
        self.property_index(name).is_some()
    }

    /// The values of the scalar property `name`; `None` if there is no such property or
    /// it is a list.
    pub fn scalar(&self, name: &str) -> Option<&[f64]> {
        match self.data.get(self.property_index(name)?)? {
            PropertyData::Scalar(v) => Some(v),
            PropertyData::List(_) => None,
        }
    }

    /// The lists of the list property `name`; `None` if there is no such property or it
    /// is a scalar.
    pub fn list(&self, name: &str) -> Option<&[Vec<f64>]> {
        match self.data.get(self.property_index(name)?)? {
            PropertyData::List(v) => Some(v),
            PropertyData::Scalar(_) => None,
        }
    }
}

/// A whole PLY file: format, header comments and elements with their data.
#[derive(Debug, Clone, PartialEq)]
pub struct Ply {
    /// Body encoding (read from the file; used when writing).
    pub format: PlyFormat,
    /// `comment` lines, without the keyword and the one separating space.
    pub comments: Vec<String>,
    /// `obj_info` lines, without the keyword and the one separating space.
    pub obj_info: Vec<String>,
    /// Elements in file order.
    pub elements: Vec<Element>,
}

impl Ply {
    /// An empty PLY (no comments, no elements) in `format`.
    pub fn new(format: PlyFormat) -> Self {
        Ply {
            format,
            comments: Vec::new(),
            obj_info: Vec::new(),
            elements: Vec::new(),
        }
    }

    /// The first element called `name`.
    pub fn element(&self, name: &str) -> Option<&Element> {
        self.elements.iter().find(|e| e.name == name)
    }

    /// The first element called `name`, mutably.
    pub fn element_mut(&mut self, name: &str) -> Option<&mut Element> {
        self.elements.iter_mut().find(|e| e.name == name)
    }

    /// Checks that the PLY can be written: names are single non-empty words, comments
    /// are single lines, each element has one data column per property, each column
    /// holds `count` rows of the property's kind, list counts are of an integer type and
    /// every list is short enough for it. The message names the element and property.
    pub fn check(&self) -> std::result::Result<(), String> {
        for (what, lines) in [("comment", &self.comments), ("obj_info", &self.obj_info)] {
            for (i, line) in lines.iter().enumerate() {
                if line.contains(['\n', '\r']) {
                    return Err(format!("{what} {i}: contains a line break"));
                }
            }
        }
        for e in &self.elements {
            if !valid_name(&e.name) {
                return Err(format!(
                    "element {:?}: the name must be a non-empty word without whitespace",
                    e.name
                ));
            }
            if e.data.len() != e.properties.len() {
                return Err(format!(
                    "element {}: {} properties but {} data columns",
                    e.name,
                    e.properties.len(),
                    e.data.len()
                ));
            }
            for (p, d) in e.properties.iter().zip(&e.data) {
                let at = format!("element {}, property {}", e.name, p.name);
                if !valid_name(&p.name) {
                    return Err(format!(
                        "element {}, property {:?}: the name must be a non-empty word \
                         without whitespace",
                        e.name, p.name
                    ));
                }
                if d.len() != e.count {
                    return Err(format!(
                        "{at}: {} rows of data but the element has count {}",
                        d.len(),
                        e.count
                    ));
                }
                match (p.kind, d) {
                    (PropertyKind::Scalar(_), PropertyData::Scalar(_)) => {}
                    (PropertyKind::List { count, .. }, PropertyData::List(lists)) => {
                        if !count.is_integer() {
                            return Err(format!(
                                "{at}: the list count type must be an integer type, not {}",
                                count.name()
                            ));
                        }
                        let max = count.max_value();
                        if let Some((r, l)) =
                            lists.iter().enumerate().find(|(_, l)| l.len() as f64 > max)
                        {
                            return Err(format!(
                                "{at}, row {r}: {} items do not fit the count type {} \
                                 (at most {max})",
                                l.len(),
                                count.name()
                            ));
                        }
                    }
                    (PropertyKind::Scalar(_), PropertyData::List(_)) => {
                        return Err(format!("{at}: declared scalar but the data are lists"));
                    }
                    (PropertyKind::List { .. }, PropertyData::Scalar(_)) => {
                        return Err(format!("{at}: declared list but the data are scalars"));
                    }
                }
            }
        }
        Ok(())
    }
}

fn valid_name(name: &str) -> bool {
    !name.is_empty() && !name.chars().any(|c| c.is_whitespace() || c.is_control())
}

// ---------------------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------------------

/// Reads and parses the PLY file at `path`; errors name the file.
pub fn read_ply(path: &Path) -> Result<Ply> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_ply(&bytes, path)
}

/// Parses a PLY file held in `bytes`; `path` is only used in error messages.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<Ply> {
    let header = parse_header(bytes, path)?;
    let body = bytes.get(header.body_start..).unwrap_or(&[]);
    let elements = match header.format {
        PlyFormat::Ascii => read_ascii_body(body, header.elements, path)?,
        PlyFormat::BinaryLittleEndian => read_binary_body(body, header.elements, false, path)?,
        PlyFormat::BinaryBigEndian => read_binary_body(body, header.elements, true, path)?,
    };
    Ok(Ply {
        format: header.format,
        comments: header.comments,
        obj_info: header.obj_info,
        elements,
    })
}

/// An element as declared in the header.
struct Decl {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

struct Header {
    format: PlyFormat,
    comments: Vec<String>,
    obj_info: Vec<String>,
    elements: Vec<Decl>,
    body_start: usize,
}

/// A short, printable excerpt of untrusted text for an error message.
fn snippet(bytes: &[u8]) -> String {
    let text = String::from_utf8_lossy(&bytes[..bytes.len().min(40)]);
    let mut s: String = text.escape_debug().collect();
    if bytes.len() > 40 {
        s.push_str("...");
    }
    s
}

/// Drops the one space or tab that separates a keyword from its text.
fn strip_separator(rest: &str) -> &str {
    rest.strip_prefix([' ', '\t']).unwrap_or(rest)
}

fn parse_header(bytes: &[u8], path: &Path) -> Result<Header> {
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

/// Context of the element being read, for error messages.
struct Ctx<'a> {
    path: &'a Path,
    element: &'a str,
    count: usize,
}

impl Ctx<'_> {
    /// The body ends before row `row` is complete.
    fn truncated(&self, row: usize, property: &str) -> Error {
        Error::invalid(
            self.path,
            format!("element {}", self.element),
            format!(
                "declared {} rows, data ends at row {row} (in property {property}); the \
                 declared count is wrong or the file is truncated",
                self.count
            ),
        )
    }

    /// A bad value at `row`, `property`.
    fn at(&self, row: usize, property: &str, message: String) -> Error {
        Error::invalid(
            self.path,
            format!("element {}, row {row}, property {property}", self.element),
            message,
        )
    }
}

/// A column being filled, with its types.
enum Column {
    Scalar(ScalarType, Vec<f64>),
    List(ScalarType, ScalarType, Vec<Vec<f64>>),
}

impl Column {
    fn new(kind: PropertyKind, capacity: usize) -> Self {
        match kind {
            PropertyKind::Scalar(t) => Column::Scalar(t, Vec::with_capacity(capacity)),
            PropertyKind::List { count, item } => {
                Column::List(count, item, Vec::with_capacity(capacity))
            }
        }
    }

    fn into_data(self) -> PropertyData {
        match self {
            Column::Scalar(_, v) => PropertyData::Scalar(v),
            Column::List(_, _, v) => PropertyData::List(v),
        }
    }
}

fn trailing_error(path: &Path, elements: &[Element], found: &[u8]) -> Error {
    let after = match elements.last() {
        Some(e) => format!("after the last element ({} with {} rows)", e.name, e.count),
        None => "after the header (no elements are declared)".to_string(),
    };
    Error::invalid(
        path,
        "body",
        format!(
            "unexpected data {after}: `{}`; the declared element counts may be wrong",
            snippet(found)
        ),
    )
}

// --- binary ----------------------------------------------------------------------------

/// Decodes one value; `b` holds exactly `ty.size()` bytes.
#[inline(always)]
fn decode(ty: ScalarType, b: &[u8], big: bool) -> f64 {
    macro_rules! rd {
        ($t:ty, $n:expr) => {{
            let mut a = [0u8; $n];
            a.copy_from_slice(&b[..$n]);
            f64::from(if big {
                <$t>::from_be_bytes(a)
            } else {
                <$t>::from_le_bytes(a)
            })
        }};
    }
    match ty {
        ScalarType::I8 => rd!(i8, 1),
        ScalarType::U8 => rd!(u8, 1),
        ScalarType::I16 => rd!(i16, 2),
        ScalarType::U16 => rd!(u16, 2),
        ScalarType::I32 => rd!(i32, 4),
        ScalarType::U32 => rd!(u32, 4),
        ScalarType::F32 => rd!(f32, 4),
        ScalarType::F64 => rd!(f64, 8),
    }
}

/// Appends the column at byte offset `off` of every `stride`-byte row of `block` to `out`.
/// `off + ty.size() <= stride` and `stride > 0`.
fn read_column(
    block: &[u8],
    stride: usize,
    off: usize,
    ty: ScalarType,
    big: bool,
    out: &mut Vec<f64>,
) {
    macro_rules! col {
        ($t:ty, $n:expr, $from:ident) => {
            out.extend(block.chunks_exact(stride).map(|row| {
                let mut a = [0u8; $n];
                a.copy_from_slice(&row[off..off + $n]);
                f64::from(<$t>::$from(a))
            }))
        };
    }
    match (ty, big) {
        (ScalarType::I8, _) => col!(i8, 1, from_le_bytes),
        (ScalarType::U8, _) => col!(u8, 1, from_le_bytes),
        (ScalarType::I16, false) => col!(i16, 2, from_le_bytes),
        (ScalarType::I16, true) => col!(i16, 2, from_be_bytes),
        (ScalarType::U16, false) => col!(u16, 2, from_le_bytes),
        (ScalarType::U16, true) => col!(u16, 2, from_be_bytes),
        (ScalarType::I32, false) => col!(i32, 4, from_le_bytes),
        (ScalarType::I32, true) => col!(i32, 4, from_be_bytes),
        (ScalarType::U32, false) => col!(u32, 4, from_le_bytes),
        (ScalarType::U32, true) => col!(u32, 4, from_be_bytes),
        (ScalarType::F32, false) => col!(f32, 4, from_le_bytes),
        (ScalarType::F32, true) => col!(f32, 4, from_be_bytes),
        (ScalarType::F64, false) => col!(f64, 8, from_le_bytes),
        (ScalarType::F64, true) => col!(f64, 8, from_be_bytes),
    }
}

fn read_binary_body(body: &[u8], decls: Vec<Decl>, big: bool, path: &Path) -> Result<Vec<Element>> {
    let mut pos = 0usize;
    let mut elements = Vec::with_capacity(decls.len());
    for decl in decls {
        let rest = body.get(pos..).unwrap_or(&[]);
        let ctx = Ctx {
            path,
            element: &decl.name,
            count: decl.count,
        };
        let fixed = decl
            .properties
            .iter()
            .all(|p| matches!(p.kind, PropertyKind::Scalar(_)));
        let (data, used) = if fixed {
            read_binary_fixed(rest, &decl.properties, &ctx, big)?
        } else {
            read_binary_rows(rest, &decl.properties, &ctx, big)?
        };
        pos += used;
        elements.push(Element {
            name: decl.name,
            count: decl.count,
            properties: decl.properties,
            data,
        });
    }
    let tail = body.get(pos..).unwrap_or(&[]);
    if let Some(i) = tail.iter().position(|b| !b.is_ascii_whitespace()) {
        return Err(trailing_error(path, &elements, &tail[i..]));
    }
    Ok(elements)
}

/// Reads an element whose properties are all scalars: fixed-size rows, decoded column by
/// column. Returns the columns and the number of bytes used.
fn read_binary_fixed(
    rest: &[u8],
    props: &[Property],
    ctx: &Ctx,
    big: bool,
) -> Result<(Vec<PropertyData>, usize)> {
    let mut layout = Vec::with_capacity(props.len());
    let mut stride = 0usize;
    for p in props {
        if let PropertyKind::Scalar(t) = p.kind {
            layout.push((stride, t));
            stride += t.size();
        }
    }
    if stride == 0 || ctx.count == 0 {
        let data = props
            .iter()
            .map(|_| PropertyData::Scalar(Vec::new()))
            .collect();
        return Ok((data, 0));
    }
    let needed = match ctx.count.checked_mul(stride) {
        Some(n) if n <= rest.len() => n,
        _ => {
            let rows = rest.len() / stride;
            let rem = rest.len() % stride;
            let name = props
                .iter()
                .zip(&layout)
                .find(|(_, &(off, t))| off + t.size() > rem)
                .map_or("?", |(p, _)| p.name.as_str());
            return Err(ctx.truncated(rows, name));
        }
    };
    let block = &rest[..needed];
    let data = layout
        .iter()
        .map(|&(off, t)| {
            let mut col = Vec::with_capacity(ctx.count);
            read_column(block, stride, off, t, big, &mut col);
            PropertyData::Scalar(col)
        })
        .collect();
    Ok((data, needed))
}

/// Reads an element with list properties row by row. Returns the columns and the number
/// of bytes used.
fn read_binary_rows(
    rest: &[u8],
    props: &[Property],
    ctx: &Ctx,
    big: bool,
) -> Result<(Vec<PropertyData>, usize)> {
    let min_row: usize = props
        .iter()
        .map(|p| match p.kind {
            PropertyKind::Scalar(t) => t.size(),
            PropertyKind::List { count, .. } => count.size(),
        })
        .sum::<usize>()
        .max(1);
    let capacity = ctx.count.min(rest.len() / min_row);
    let mut cols: Vec<Column> = props
        .iter()
        .map(|p| Column::new(p.kind, capacity))
        .collect();
    let mut pos = 0usize;
    for row in 0..ctx.count {
        for (p, col) in props.iter().zip(cols.iter_mut()) {
            match col {
                Column::Scalar(t, v) => {
                    let n = t.size();
                    let Some(b) = rest.get(pos..pos + n) else {
                        return Err(ctx.truncated(row, &p.name));
                    };
                    v.push(decode(*t, b, big));
                    pos += n;
                }
                Column::List(ct, it, v) => {
                    let Some(b) = rest.get(pos..pos + ct.size()) else {
                        return Err(ctx.truncated(row, &p.name));
                    };
                    let n = decode(*ct, b, big);
                    pos += ct.size();
                    if n < 0.0 {
                        return Err(ctx.at(
                            row,
                            &p.name,
                            format!("list count {n} is negative (expected a count >= 0)"),
                        ));
                    }
                    let n = n as usize;
                    let isz = it.size();
                    let end = n.checked_mul(isz).and_then(|k| pos.checked_add(k));
                    let Some(b) = end.and_then(|end| rest.get(pos..end)) else {
                        return Err(ctx.truncated(row, &p.name));
                    };
                    let item = *it;
                    v.push(b.chunks_exact(isz).map(|c| decode(item, c, big)).collect());
                    pos += b.len();
                }
            }
        }
    }
    Ok((cols.into_iter().map(Column::into_data).collect(), pos))
}

// --- ASCII -----------------------------------------------------------------------------

/// Whitespace-separated tokens of an ASCII body.
struct Tokens<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Tokens<'a> {
    #[inline]
    fn next_token(&mut self) -> Option<&'a [u8]> {
        let b = self.bytes;
        let mut i = self.pos;
        while i < b.len() && b[i].is_ascii_whitespace() {
            i += 1;
        }
        if i >= b.len() {
            self.pos = i;
            return None;
        }
        let start = i;
        while i < b.len() && !b[i].is_ascii_whitespace() {
            i += 1;
        }
        self.pos = i;
        Some(&b[start..i])
    }

    fn remaining(&self) -> usize {
        self.bytes.len().saturating_sub(self.pos)
    }
}

/// Parses a decimal token for a property of type `ty`. `float` values are parsed as
/// `f32` (so that ASCII and binary files give the same values); other types as `f64`.
#[inline]
fn parse_number(tok: &[u8], ty: ScalarType) -> Option<f64> {
    let s = std::str::from_utf8(tok).ok()?;
    if ty == ScalarType::F32 {
        s.parse::<f32>().ok().map(f64::from)
    } else {
        s.parse::<f64>().ok()
    }
}

fn read_ascii_body(body: &[u8], decls: Vec<Decl>, path: &Path) -> Result<Vec<Element>> {
    let mut toks = Tokens {
        bytes: body,
        pos: 0,
    };
    let mut elements = Vec::with_capacity(decls.len());
    for decl in decls {
        let ctx = Ctx {
            path,
            element: &decl.name,
            count: decl.count,
        };
        let props = &decl.properties;
        let data = if props.is_empty() {
            Vec::new()
        } else {
            // Each row holds at least one token per property, each of at least one byte
            // followed by a separator.
            let capacity = ctx.count.min(toks.remaining() / (2 * props.len()) + 1);
            let mut cols: Vec<Column> = props
                .iter()
                .map(|p| Column::new(p.kind, capacity))
                .collect();
            for row in 0..ctx.count {
                for (p, col) in props.iter().zip(cols.iter_mut()) {
                    match col {
                        Column::Scalar(t, v) => {
                            let tok = toks
                                .next_token()
                                .ok_or_else(|| ctx.truncated(row, &p.name))?;
                            let x = parse_number(tok, *t).ok_or_else(|| {
                                ctx.at(
                                    row,
                                    &p.name,
                                    format!(
                                        "expected a number ({}), found `{}`",
                                        t.name(),
                                        snippet(tok)
                                    ),
                                )
                            })?;
                            v.push(x);
                        }
                        Column::List(ct, it, v) => {
                            let tok = toks
                                .next_token()
                                .ok_or_else(|| ctx.truncated(row, &p.name))?;
                            let n = read_ascii_count(tok, *ct, &ctx, row, &p.name)?;
                            let mut items = Vec::with_capacity(n.min(toks.remaining() / 2 + 1));
                            for k in 0..n {
                                let tok = toks
                                    .next_token()
                                    .ok_or_else(|| ctx.truncated(row, &p.name))?;
                                let x = parse_number(tok, *it).ok_or_else(|| {
                                    ctx.at(
                                        row,
                                        &p.name,
                                        format!(
                                            "list item {k}: expected a number ({}), found `{}`",
                                            it.name(),
                                            snippet(tok)
                                        ),
                                    )
                                })?;
                                items.push(x);
                            }
                            v.push(items);
                        }
                    }
                }
            }
            cols.into_iter().map(Column::into_data).collect()
        };
        elements.push(Element {
            name: decl.name,
            count: decl.count,
            properties: decl.properties,
            data,
        });
    }
    if let Some(tok) = toks.next_token() {
        return Err(trailing_error(path, &elements, tok));
    }
    Ok(elements)
}

/// Parses an ASCII list count: a non-negative integer that fits `ty`.
fn read_ascii_count(
    tok: &[u8],
    ty: ScalarType,
    ctx: &Ctx,
    row: usize,
    prop: &str,
) -> Result<usize> {
    let n = parse_number(tok, ScalarType::F64).filter(|n| n.is_finite() && n.fract() == 0.0);
    match n {
        None => Err(ctx.at(
            row,
            prop,
            format!(
                "expected an integer list count ({}), found `{}`",
                ty.name(),
                snippet(tok)
            ),
        )),
        Some(n) if n < 0.0 => Err(ctx.at(
            row,
            prop,
            format!("list count {n} is negative (expected a count >= 0)"),
        )),
        Some(n) if n > ty.max_value() => Err(ctx.at(
            row,
            prop,
            format!(
                "list count {n} does not fit the count type {} (at most {})",
                ty.name(),
                ty.max_value()
            ),
        )),
        Some(n) => Ok(n as usize),
    }
}

// ---------------------------------------------------------------------------------------
// Writing
// ---------------------------------------------------------------------------------------

/// Buffered bytes are handed to the writer once they exceed this size.
const FLUSH_AT: usize = 1 << 16;

/// Writes `ply` in `ply.format`: the header (`format ... 1.0`, comments, obj_info,
/// elements and properties with the classic type names, `end_header`), then the body.
///
/// Binary values are cast to the declared type: floats with `as f32` (or kept as `f64`),
/// integers rounded to nearest and saturated. ASCII rows go one per line, tokens separated
/// by one space; integers are printed as integers, floats in Rust's shortest round-trip
/// form, lists as the count followed by the items. Fails with
/// [`std::io::ErrorKind::InvalidInput`] (before writing anything) if [`Ply::check`] fails.
pub fn write_ply(ply: &Ply, w: &mut dyn Write) -> std::io::Result<()> {
    ply.check()
        .map_err(|m| std::io::Error::new(std::io::ErrorKind::InvalidInput, m))?;
    let mut buf: Vec<u8> = Vec::with_capacity(FLUSH_AT + 4096);
    write_header(ply, &mut buf)?;
    match ply.format {
        PlyFormat::Ascii => write_ascii_body(ply, &mut buf, w)?,
        PlyFormat::BinaryLittleEndian => write_binary_body(ply, false, &mut buf, w)?,
        PlyFormat::BinaryBigEndian => write_binary_body(ply, true, &mut buf, w)?,
    }
    w.write_all(&buf)
}

/// Serialises `ply` with [`write_ply`] into a byte vector. Returns an empty vector if
/// [`Ply::check`] fails (call it first to get the reason).
pub fn ply_to_bytes(ply: &Ply) -> Vec<u8> {
    let mut out = Vec::new();
    if write_ply(ply, &mut out).is_err() {
        out.clear();
    }
    out
}

fn write_header(ply: &Ply, buf: &mut Vec<u8>) -> std::io::Result<()> {
    writeln!(buf, "ply")?;
    writeln!(buf, "format {} 1.0", ply.format.header_name())?;
    for (keyword, lines) in [("comment", &ply.comments), ("obj_info", &ply.obj_info)] {
        for line in lines {
            if line.is_empty() {
                writeln!(buf, "{keyword}")?;
            } else {
                writeln!(buf, "{keyword} {line}")?;
            }
        }
    }
    for e in &ply.elements {
        writeln!(buf, "element {} {}", e.name, e.count)?;
        for p in &e.properties {
            match p.kind {
                PropertyKind::Scalar(t) => writeln!(buf, "property {} {}", t.name(), p.name)?,
                PropertyKind::List { count, item } => writeln!(
                    buf,
                    "property list {} {} {}",
                    count.name(),
                    item.name(),
                    p.name
                )?,
            }
        }
    }
    writeln!(buf, "end_header")
}

fn mismatch(e: &Element, p: &Property) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!(
            "element {}, property {}: data do not match the property",
            e.name, p.name
        ),
    )
}

#[inline]
fn encode(ty: ScalarType, v: f64, big: bool, buf: &mut Vec<u8>) {
    macro_rules! wr {
        ($x:expr) => {{
            let x = $x;
            if big {
                buf.extend_from_slice(&x.to_be_bytes())
            } else {
                buf.extend_from_slice(&x.to_le_bytes())
            }
        }};
    }
    match ty {
        ScalarType::I8 => wr!(v.round() as i8),
        ScalarType::U8 => wr!(v.round() as u8),
        ScalarType::I16 => wr!(v.round() as i16),
        ScalarType::U16 => wr!(v.round() as u16),
        ScalarType::I32 => wr!(v.round() as i32),
        ScalarType::U32 => wr!(v.round() as u32),
        ScalarType::F32 => wr!(v as f32),
        ScalarType::F64 => wr!(v),
    }
}

fn write_binary_body(
    ply: &Ply,
    big: bool,
    buf: &mut Vec<u8>,
    w: &mut dyn Write,
) -> std::io::Result<()> {
    for e in &ply.elements {
        for r in 0..e.count {
            for (p, d) in e.properties.iter().zip(&e.data) {
                match (p.kind, d) {
                    (PropertyKind::Scalar(t), PropertyData::Scalar(v)) => {
                        encode(t, v[r], big, buf);
                    }
                    (PropertyKind::List { count, item }, PropertyData::List(l)) => {
                        let items = &l[r];
                        encode(count, items.len() as f64, big, buf);
                        for &x in items {
                            encode(item, x, big, buf);
                        }
                    }
                    _ => return Err(mismatch(e, p)),
                }
            }
            if buf.len() >= FLUSH_AT {
                w.write_all(buf)?;
                buf.clear();
            }
        }
    }
    Ok(())
}

fn write_ascii_value(ty: ScalarType, v: f64, buf: &mut Vec<u8>) -> std::io::Result<()> {
    match ty {
        ScalarType::I8 => write!(buf, "{}", v.round() as i8),
        ScalarType::U8 => write!(buf, "{}", v.round() as u8),
        ScalarType::I16 => write!(buf, "{}", v.round() as i16),
        ScalarType::U16 => write!(buf, "{}", v.round() as u16),
        ScalarType::I32 => write!(buf, "{}", v.round() as i32),
        ScalarType::U32 => write!(buf, "{}", v.round() as u32),
        ScalarType::F32 => write!(buf, "{}", v as f32),
        ScalarType::F64 => write!(buf, "{v}"),
    }
}

fn write_ascii_body(ply: &Ply, buf: &mut Vec<u8>, w: &mut dyn Write) -> std::io::Result<()> {
    for e in &ply.elements {
        for r in 0..e.count {
            let mut first = true;
            let mut sep = |buf: &mut Vec<u8>| {
                if !first {
                    buf.push(b' ');
                }
                first = false;
            };
            for (p, d) in e.properties.iter().zip(&e.data) {
                match (p.kind, d) {
                    (PropertyKind::Scalar(t), PropertyData::Scalar(v)) => {
                        sep(buf);
                        write_ascii_value(t, v[r], buf)?;
                    }
                    (PropertyKind::List { item, .. }, PropertyData::List(l)) => {
                        let items = &l[r];
                        sep(buf);
                        write!(buf, "{}", items.len())?;
                        for &x in items {
                            buf.push(b' ');
                            write_ascii_value(item, x, buf)?;
                        }
                    }
                    _ => return Err(mismatch(e, p)),
                }
            }
            buf.push(b'\n');
            if buf.len() >= FLUSH_AT {
                w.write_all(buf)?;
                buf.clear();
            }
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("test.ply")
    }

    fn err_text(r: Result<Ply>) -> String {
        match r {
            Ok(_) => panic!("expected an error"),
            Err(e) => e.to_string(),
        }
    }

    /// A small mesh: 4 vertices with position, normal, colour, a double and a ushort;
    /// 2 faces as `list uchar int`.
    fn small_mesh(format: PlyFormat) -> Ply {
        let f = |x: f32| f64::from(x);
        let mut v = Element::new("vertex", 4);
        v.add_scalar(
            "x",
            ScalarType::F32,
            vec![f(0.0), f(1.0), f(0.1), f(-2.5e-3)],
        );
        v.add_scalar("y", ScalarType::F32, vec![f(0.0), f(0.3), f(1.0), f(7.25)]);
        v.add_scalar(
            "z",
            ScalarType::F32,
            vec![f(1e-7), f(-0.0), f(123456.79), f(0.5)],
        );
        v.add_scalar("nx", ScalarType::F32, vec![f(0.0), f(0.6), f(0.0), f(1.0)]);
        v.add_scalar("ny", ScalarType::F32, vec![f(0.0), f(0.8), f(1.0), f(0.0)]);
        v.add_scalar("nz", ScalarType::F32, vec![f(1.0), f(0.0), f(0.0), f(0.0)]);
        v.add_scalar("red", ScalarType::U8, vec![255.0, 0.0, 12.0, 128.0]);
        v.add_scalar("green", ScalarType::U8, vec![0.0, 255.0, 34.0, 1.0]);
        v.add_scalar("blue", ScalarType::U8, vec![0.0, 0.0, 56.0, 254.0]);
        v.add_scalar(
            "quality",
            ScalarType::F64,
            vec![0.1, -1e300, 1.0 / 3.0, 2.0],
        );
        v.add_scalar("label", ScalarType::U16, vec![0.0, 65535.0, 7.0, 300.0]);
        let mut face = Element::new("face", 2);
        face.add_list(
            "vertex_indices",
            ScalarType::U8,
            ScalarType::I32,
            vec![vec![0.0, 1.0, 2.0], vec![0.0, 2.0, 3.0]],
        );
        Ply {
            format,
            comments: vec!["made by ra6d tests".into(), "TextureFile tex.png".into()],
            obj_info: vec!["nothing".into()],
            elements: vec![v, face],
        }
    }

    #[test]
    fn round_trip_all_formats() {
        for format in [
            PlyFormat::Ascii,
            PlyFormat::BinaryLittleEndian,
            PlyFormat::BinaryBigEndian,
        ] {
            let ply = small_mesh(format);
            assert_eq!(ply.check(), Ok(()));
            let bytes = ply_to_bytes(&ply);
            assert!(!bytes.is_empty());
            let back = parse_ply(&bytes, p()).unwrap();
            assert_eq!(back, ply, "format {format:?}");
            // Writing again gives the same bytes.
            assert_eq!(ply_to_bytes(&back), bytes);
        }
    }

    #[test]
    fn ascii_output_layout() {
        let mut v = Element::new("vertex", 2);
        v.add_scalar("x", ScalarType::F32, vec![1.5, 0.1]);
        v.add_scalar("i", ScalarType::I32, vec![3.0, -4.4]);
        v.add_scalar("d", ScalarType::F64, vec![0.1, 1e-9]);
        let mut f = Element::new("face", 1);
        f.add_list(
            "vertex_indices",
            ScalarType::U8,
            ScalarType::U32,
            vec![vec![0.0, 1.0]],
        );
        let ply = Ply {
            format: PlyFormat::Ascii,
            comments: vec![String::new()],
            obj_info: vec![],
            elements: vec![v, f],
        };
        let text = String::from_utf8(ply_to_bytes(&ply)).unwrap();
        assert_eq!(
            text,
            "ply\nformat ascii 1.0\ncomment\nelement vertex 2\nproperty float x\n\
             property int i\nproperty double d\nelement face 1\n\
             property list uchar uint vertex_indices\nend_header\n\
             1.5 3 0.1\n0.1 -4 0.000000001\n2 0 1\n"
        );
    }

    #[test]
    fn binary_casts_round_and_saturate() {
        let mut v = Element::new("vertex", 3);
        v.add_scalar("a", ScalarType::U8, vec![2.5, 300.0, -4.0]);
        v.add_scalar("b", ScalarType::I16, vec![-2.6, 1e9, f64::NAN]);
        v.add_scalar("c", ScalarType::F32, vec![0.1, 1.0, 2.0]);
        let ply = Ply {
            format: PlyFormat::BinaryLittleEndian,
            comments: vec![],
            obj_info: vec![],
            elements: vec![v],
        };
        let back = parse_ply(&ply_to_bytes(&ply), p()).unwrap();
        let e = back.element("vertex").unwrap();
        assert_eq!(e.scalar("a").unwrap(), &[3.0, 255.0, 0.0]);
        assert_eq!(e.scalar("b").unwrap(), &[-3.0, 32767.0, 0.0]);
        assert_eq!(e.scalar("c").unwrap()[0], f64::from(0.1f32));
    }

    #[test]
    fn parses_handwritten_ascii_crlf_split_rows() {
        let text = "ply\r\nformat ascii 1.0\r\ncomment  two spaces\r\nobj_info a b\r\n\
                    element vertex 3\r\nproperty float x\r\nproperty float32 y\r\n\
                    property uchar red\r\nproperty double w\r\n\
                    element face 2\r\nproperty list uchar int vertex_indices\r\n\
                    end_header\r\n\
                    1 2.5\r\n 255 1.5e-3\r\n\
                    -3 4e2 0 nan\r\n\
                    5 6 7\tinf\r\n\
                    3 0 1\r\n2\r\n4 0 1 2 -1\r\n";
        let ply = parse_ply(text.as_bytes(), p()).unwrap();
        assert_eq!(ply.format, PlyFormat::Ascii);
        assert_eq!(ply.comments, vec![" two spaces".to_string()]);
        assert_eq!(ply.obj_info, vec!["a b".to_string()]);
        let v = ply.element("vertex").unwrap();
        assert_eq!(v.count, 3);
        assert_eq!(v.scalar("x").unwrap(), &[1.0, -3.0, 5.0]);
        assert_eq!(v.scalar("y").unwrap(), &[2.5, 400.0, 6.0]);
        assert_eq!(v.scalar("red").unwrap(), &[255.0, 0.0, 7.0]);
        let w = v.scalar("w").unwrap();
        assert_eq!(w[0], 1.5e-3);
        assert!(w[1].is_nan());
        assert_eq!(w[2], f64::INFINITY);
        assert_eq!(
            v.property("y").unwrap().kind,
            PropertyKind::Scalar(ScalarType::F32)
        );
        let f = ply.element("face").unwrap();
        assert_eq!(
            f.list("vertex_indices").unwrap(),
            &[vec![0.0, 1.0, 2.0], vec![0.0, 1.0, 2.0, -1.0]]
        );
        assert!(f.has("vertex_indices"));
        assert!(!f.has("vertex_index"));
        assert!(f.scalar("vertex_indices").is_none());
        assert!(v.list("x").is_none());
        assert!(ply.element("edge").is_none());
    }

    #[test]
    fn parses_handbuilt_big_endian() {
        let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 2\n\
                      property float x\nproperty short s\nproperty uint u\n\
                      property char c\nproperty double d\n\
                      element face 1\nproperty list ushort uint8 vertex_index\n\
                      property int16 tag\nend_header\n"
            .to_vec();
        for (x, s, u, c, d) in [
            (1.5f32, -2i16, 4_000_000_000u32, -128i8, 0.1f64),
            (-0.25f32, 32767i16, 7u32, 127i8, -1e300f64),
        ] {
            b.extend_from_slice(&x.to_be_bytes());
            b.extend_from_slice(&s.to_be_bytes());
            b.extend_from_slice(&u.to_be_bytes());
            b.extend_from_slice(&c.to_be_bytes());
            b.extend_from_slice(&d.to_be_bytes());
        }
        b.extend_from_slice(&3u16.to_be_bytes());
        b.extend_from_slice(&[0, 1, 255]);
        b.extend_from_slice(&(-300i16).to_be_bytes());
        let ply = parse_ply(&b, p()).unwrap();
        assert_eq!(ply.format, PlyFormat::BinaryBigEndian);
        let v = ply.element("vertex").unwrap();
        assert_eq!(v.scalar("x").unwrap(), &[1.5, -0.25]);
        assert_eq!(v.scalar("s").unwrap(), &[-2.0, 32767.0]);
        assert_eq!(v.scalar("u").unwrap(), &[4_000_000_000.0, 7.0]);
        assert_eq!(v.scalar("c").unwrap(), &[-128.0, 127.0]);
        assert_eq!(v.scalar("d").unwrap(), &[0.1, -1e300]);
        let f = ply.element("face").unwrap();
        assert_eq!(f.list("vertex_index").unwrap(), &[vec![0.0, 1.0, 255.0]]);
        assert_eq!(f.scalar("tag").unwrap(), &[-300.0]);
        assert_eq!(
            f.property("vertex_index").unwrap().kind,
            PropertyKind::List {
                count: ScalarType::U16,
                item: ScalarType::U8
            }
        );
    }

    #[test]
    fn bop_style_little_endian_with_texture() {
        let mut b = b"ply\nformat binary_little_endian 1.0\ncomment TextureFile obj_01.png\n\
                      element vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                      property float nx\nproperty float ny\nproperty float nz\n\
                      property uchar red\nproperty uchar green\nproperty uchar blue\n\
                      property uchar alpha\nproperty float texture_u\nproperty float texture_v\n\
                      element face 1\nproperty list uchar uint vertex_indices\nend_header\n"
            .to_vec();
        for i in 0..3u8 {
            for k in 0..6 {
                b.extend_from_slice(&(f32::from(i) + k as f32 * 0.5).to_le_bytes());
            }
            b.extend_from_slice(&[i, i + 1, i + 2, 255]);
            b.extend_from_slice(&0.25f32.to_le_bytes());
            b.extend_from_slice(&0.75f32.to_le_bytes());
        }
        b.push(3);
        for i in [2u32, 1, 0] {
            b.extend_from_slice(&i.to_le_bytes());
        }
        b.push(b'\n'); // a final newline is tolerated
        let ply = parse_ply(&b, p()).unwrap();
        assert_eq!(ply.comments, vec!["TextureFile obj_01.png".to_string()]);
        let v = ply.element("vertex").unwrap();
        assert_eq!(v.scalar("x").unwrap(), &[0.0, 1.0, 2.0]);
        assert_eq!(v.scalar("nz").unwrap(), &[2.5, 3.5, 4.5]);
        assert_eq!(v.scalar("blue").unwrap(), &[2.0, 3.0, 4.0]);
        assert_eq!(v.scalar("alpha").unwrap(), &[255.0; 3]);
        assert_eq!(v.scalar("texture_v").unwrap(), &[0.75; 3]);
        let f = ply.element("face").unwrap();
        assert_eq!(f.list("vertex_indices").unwrap(), &[vec![2.0, 1.0, 0.0]]);
    }

    #[test]
    fn unknown_elements_and_properties_round_trip() {
        let mut v = Element::new("vertex", 2);
        v.add_scalar("x", ScalarType::F32, vec![1.0, 2.0]);
        v.add_scalar("confidence", ScalarType::I8, vec![-5.0, 100.0]);
        v.add_list(
            "weights",
            ScalarType::U32,
            ScalarType::F64,
            vec![vec![], vec![0.5, 0.25]],
        );
        let mut edge = Element::new("edge", 1);
        edge.add_scalar("vertex1", ScalarType::I32, vec![0.0]);
        edge.add_scalar("vertex2", ScalarType::I32, vec![1.0]);
        let mut material = Element::new("material", 1);
        material.add_scalar("ambient_red", ScalarType::U8, vec![10.0]);
        material.add_scalar("shininess", ScalarType::F32, vec![0.5]);
        material.add_list(
            "name",
            ScalarType::I16,
            ScalarType::U8,
            vec![vec![104.0, 105.0]],
        );
        let empty = Element::new("empty", 1000);
        for format in [
            PlyFormat::Ascii,
            PlyFormat::BinaryLittleEndian,
            PlyFormat::BinaryBigEndian,
        ] {
            let ply = Ply {
                format,
                comments: vec![],
                obj_info: vec!["x".into()],
                elements: vec![v.clone(), edge.clone(), material.clone(), empty.clone()],
            };
            let back = parse_ply(&ply_to_bytes(&ply), p()).unwrap();
            assert_eq!(back, ply, "format {format:?}");
        }
    }

    #[test]
    fn read_ply_names_the_file() {
        let dir = std::env::temp_dir().join(format!("ra6d-ply-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("m.ply");
        let ply = small_mesh(PlyFormat::BinaryLittleEndian);
        std::fs::write(&file, ply_to_bytes(&ply)).unwrap();
        assert_eq!(read_ply(&file).unwrap(), ply);
        let missing = dir.join("missing.ply");
        let e = read_ply(&missing).unwrap_err();
        assert!(matches!(e, Error::Io { .. }));
        assert!(e.to_string().contains("missing.ply"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn error_bad_magic() {
        let e = err_text(parse_ply(b"PK\x03\x04garbage", p()));
        assert!(e.contains("test.ply") && e.contains("header"), "{e}");
        assert!(e.contains("not a PLY file"), "{e}");
        let e = err_text(parse_ply(b"plyx\nformat ascii 1.0\nend_header\n", p()));
        assert!(e.contains("not a PLY file"), "{e}");
        let e = err_text(parse_ply(b"", p()));
        assert!(e.contains("not a PLY file"), "{e}");
    }

    #[test]
    fn error_header_problems() {
        let cases: &[(&str, &str)] = &[
            (
                "ply\nformat ascii 1.0\nelement vertex 1\n",
                "missing `end_header`",
            ),
            (
                "ply\nformat binary_middle_endian 1.0\nend_header\n",
                "unknown format",
            ),
            ("ply\nformat ascii 2.0\nend_header\n", "version"),
            (
                "ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n",
                "quad",
            ),
            (
                "ply\nformat ascii 1.0\nelement vertex many\nend_header\n",
                "many",
            ),
            (
                "ply\nformat ascii 1.0\nelement vertex -3\nend_header\n",
                "non-negative",
            ),
            (
                "ply\nformat ascii 1.0\nproperty float x\nend_header\n",
                "before any",
            ),
            ("ply\nelement vertex 0\nend_header\n", "no `format`"),
            (
                "ply\nformat ascii 1.0\nelement f 1\nproperty list float int v\nend_header\n",
                "integer type",
            ),
            (
                "ply\nformat ascii 1.0\nbogus line\nend_header\n",
                "unexpected header line",
            ),
        ];
        for (text, want) in cases {
            let e = err_text(parse_ply(text.as_bytes(), p()));
            assert!(e.contains("test.ply: header"), "{text:?}: {e}");
            assert!(e.contains(want), "{text:?}: {e}");
        }
        let e = err_text(parse_ply(b"ply\nformat ascii 1.0\nelement vertex x\n", p()));
        assert!(e.contains("header, line 3"), "{e}");
    }

    #[test]
    fn error_truncated_binary_names_element() {
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n\
              property float y\nproperty float z\nend_header\n"
            .to_vec();
        for k in 0..6 {
            b.extend_from_slice(&(k as f32).to_le_bytes());
        }
        let e = err_text(parse_ply(&b, p()));
        assert!(e.contains("element vertex"), "{e}");
        assert!(e.contains("declared 3 rows, data ends at row 2"), "{e}");
        // Half a row more: the message names the missing property.
        b.extend_from_slice(&1f32.to_le_bytes());
        let e = err_text(parse_ply(&b, p()));
        assert!(e.contains("row 2 (in property y)"), "{e}");
    }

    #[test]
    fn error_truncated_binary_list() {
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement face 2\n\
                      property list uchar int vertex_indices\nend_header\n"
            .to_vec();
        b.push(3);
        for i in 0..3i32 {
            b.extend_from_slice(&i.to_le_bytes());
        }
        b.push(3);
        b.extend_from_slice(&0i32.to_le_bytes());
        let e = err_text(parse_ply(&b, p()));
        assert!(e.contains("element face"), "{e}");
        assert!(e.contains("declared 2 rows, data ends at row 1"), "{e}");
        assert!(e.contains("vertex_indices"), "{e}");
    }

    #[test]
    fn error_negative_list_count() {
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement face 1\n\
                      property list char int vertex_indices\nend_header\n"
            .to_vec();
        b.push(0xFF); // -1
        let e = err_text(parse_ply(&b, p()));
        assert!(
            e.contains("element face, row 0, property vertex_indices"),
            "{e}"
        );
        assert!(e.contains("negative"), "{e}");
        let text = "ply\nformat ascii 1.0\nelement face 1\n\
                    property list char int vertex_indices\nend_header\n-2 1 2\n";
        let e = err_text(parse_ply(text.as_bytes(), p()));
        assert!(e.contains("negative"), "{e}");
        let text = "ply\nformat ascii 1.0\nelement face 1\n\
                    property list uchar int vertex_indices\nend_header\n300 1 2\n";
        let e = err_text(parse_ply(text.as_bytes(), p()));
        assert!(e.contains("does not fit"), "{e}");
    }

    #[test]
    fn error_ascii_too_few_rows() {
        let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n\
                    property float y\nelement face 0\nproperty list uchar int vertex_indices\n\
                    end_header\n0 0\n1 1\n2 2\n";
        let e = err_text(parse_ply(text.as_bytes(), p()));
        assert!(e.contains("test.ply: element vertex"), "{e}");
        assert!(e.contains("declared 4 rows, data ends at row 3"), "{e}");
    }

    #[test]
    fn error_ascii_non_numeric() {
        let text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n\
                    property float y\nend_header\n0 0\n1 abc\n";
        let e = err_text(parse_ply(text.as_bytes(), p()));
        assert!(e.contains("element vertex, row 1, property y"), "{e}");
        assert!(e.contains("`abc`"), "{e}");
        let text = "ply\nformat ascii 1.0\nelement face 1\n\
                    property list uchar int vertex_indices\nend_header\n3 0 1 two\n";
        let e = err_text(parse_ply(text.as_bytes(), p()));
        assert!(
            e.contains("element face, row 0, property vertex_indices"),
            "{e}"
        );
        assert!(e.contains("item 2") && e.contains("`two`"), "{e}");
    }

    #[test]
    fn error_trailing_garbage() {
        let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n\
                    1\n2\n";
        let e = err_text(parse_ply(text.as_bytes(), p()));
        assert!(
            e.contains("body") && e.contains("counts may be wrong"),
            "{e}"
        );
        // Only whitespace after the data is fine.
        let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n\
                    1\n\n  \r\n";
        assert!(parse_ply(text.as_bytes(), p()).is_ok());

        let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\n\
                      property float x\nend_header\n"
            .to_vec();
        b.extend_from_slice(&1f32.to_le_bytes());
        b.extend_from_slice(b"\r\n");
        assert!(parse_ply(&b, p()).is_ok());
        b.extend_from_slice(&[0, 0, 0, 0]);
        let e = err_text(parse_ply(&b, p()));
        assert!(
            e.contains("body") && e.contains("counts may be wrong"),
            "{e}"
        );
        assert!(e.contains("vertex"), "{e}");
    }

    #[test]
    fn error_huge_count_does_not_allocate() {
        let huge = "1000000000000";
        for (format, body) in [
            ("binary_little_endian", &b"\x00\x00\x80\x3f"[..]),
            ("binary_big_endian", &b"\x3f\x80\x00\x00"[..]),
            ("ascii", &b"1 2 3\n"[..]),
        ] {
            for props in [
                "property float x\nproperty double y\n",
                "property float x\nproperty list uint double v\n",
            ] {
                let mut b =
                    format!("ply\nformat {format} 1.0\nelement vertex {huge}\n{props}end_header\n")
                        .into_bytes();
                b.extend_from_slice(body);
                let e = err_text(parse_ply(&b, p()));
                assert!(e.contains("element vertex"), "{e}");
                assert!(e.contains(&format!("declared {huge} rows")), "{e}");
            }
        }
        // A list count of 4e9 items with few bytes left.
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement face 1\n\
                      property list uint double v\nend_header\n"
            .to_vec();
        b.extend_from_slice(&u32::MAX.to_le_bytes());
        b.extend_from_slice(&1f64.to_le_bytes());
        let e = err_text(parse_ply(&b, p()));
        assert!(e.contains("declared 1 rows, data ends at row 0"), "{e}");
        let text = "ply\nformat ascii 1.0\nelement face 1\nproperty list uint double v\n\
                    end_header\n4294967295 1 2\n";
        let e = err_text(parse_ply(text.as_bytes(), p()));
        assert!(e.contains("declared 1 rows, data ends at row 0"), "{e}");
        // A count beyond usize is rejected in the header.
        let text = "ply\nformat ascii 1.0\nelement vertex 99999999999999999999999\n\
                    property float x\nend_header\n";
        let e = err_text(parse_ply(text.as_bytes(), p()));
        assert!(e.contains("header, line 3"), "{e}");
    }

    #[test]
    fn check_detects_inconsistent_data() {
        let mut ply = small_mesh(PlyFormat::BinaryLittleEndian);
        ply.elements[0].data[0] = PropertyData::Scalar(vec![1.0]);
        let msg = ply.check().unwrap_err();
        assert!(msg.contains("element vertex, property x"), "{msg}");
        assert!(ply_to_bytes(&ply).is_empty());
        let mut out = Vec::new();
        let e = write_ply(&ply, &mut out).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput);
        assert!(out.is_empty());

        let mut ply = small_mesh(PlyFormat::Ascii);
        ply.elements[1].data[0] = PropertyData::Scalar(vec![0.0, 1.0]);
        assert!(ply.check().unwrap_err().contains("scalars"));

        let mut ply = small_mesh(PlyFormat::Ascii);
        ply.elements[1].data[0] = PropertyData::List(vec![vec![0.0; 256], vec![]]);
        assert!(ply.check().unwrap_err().contains("do not fit"));

        let mut ply = small_mesh(PlyFormat::Ascii);
        ply.elements[1].data.pop();
        assert!(ply.check().unwrap_err().contains("data columns"));

        let mut ply = small_mesh(PlyFormat::Ascii);
        ply.elements[0].properties[0].name = "two words".into();
        assert!(ply.check().is_err());

        let mut ply = small_mesh(PlyFormat::Ascii);
        ply.comments.push("a\nb".into());
        assert!(ply.check().is_err());
    }

    #[test]
    fn large_binary_mesh() {
        let n = 100_000usize;
        let mut v = Element::new("vertex", n);
        for name in ["x", "y", "z", "nx", "ny", "nz"] {
            let col = (0..n).map(|i| f64::from(i as f32 * 0.5)).collect();
            v.add_scalar(name, ScalarType::F32, col);
        }
        for name in ["red", "green", "blue"] {
            v.add_scalar(
                name,
                ScalarType::U8,
                (0..n).map(|i| (i % 256) as f64).collect(),
            );
        }
        let faces = (0..2 * n)
            .map(|i| vec![(i % n) as f64, ((i + 1) % n) as f64, ((i + 2) % n) as f64])
            .collect();
        let mut f = Element::new("face", 2 * n);
        f.add_list("vertex_indices", ScalarType::U8, ScalarType::I32, faces);
        let ply = Ply {
            format: PlyFormat::BinaryLittleEndian,
            comments: vec![],
            obj_info: vec![],
            elements: vec![v, f],
        };
        let bytes = ply_to_bytes(&ply);
        let back = parse_ply(&bytes, p()).unwrap();
        assert_eq!(back, ply);
    }
}
