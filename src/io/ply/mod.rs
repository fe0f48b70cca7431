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

use crate::error::{Error, FieldError, Result};
use std::path::Path;

mod header;
mod read;
mod write;

pub use read::{parse_ply, read_ply};
pub use write::{ply_to_bytes, write_ply};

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
    pub fn check(&self) -> std::result::Result<(), FieldError> {
        for (what, lines) in [("comment", &self.comments), ("obj_info", &self.obj_info)] {
            for (i, line) in lines.iter().enumerate() {
                if line.contains(['\n', '\r']) {
                    return Err(FieldError::new(
                        format!("{what} {i}"),
                        "contains a line break",
                    ));
                }
            }
        }
        for e in &self.elements {
            if !valid_name(&e.name) {
                return Err(FieldError::new(
                    format!("element {:?}", e.name),
                    "the name must be a non-empty word without whitespace",
                ));
            }
            if e.data.len() != e.properties.len() {
                return Err(FieldError::new(
                    format!("element {}", e.name),
                    format!(
                        "{} properties but {} data columns",
                        e.properties.len(),
                        e.data.len()
                    ),
                ));
            }
            for (p, d) in e.properties.iter().zip(&e.data) {
                let at = format!("element {}, property {}", e.name, p.name);
                if !valid_name(&p.name) {
                    return Err(FieldError::new(
                        format!("element {}, property {:?}", e.name, p.name),
                        "the name must be a non-empty word without whitespace",
                    ));
                }
                if d.len() != e.count {
                    return Err(FieldError::new(
                        at,
                        format!(
                            "{} rows of data but the element has count {}",
                            d.len(),
                            e.count
                        ),
                    ));
                }
                match (p.kind, d) {
                    (PropertyKind::Scalar(_), PropertyData::Scalar(_)) => {}
                    (PropertyKind::List { count, .. }, PropertyData::List(lists)) => {
                        if !count.is_integer() {
                            return Err(FieldError::new(
                                at,
                                format!(
                                    "the list count type must be an integer type, not {}",
                                    count.name()
                                ),
                            ));
                        }
                        let max = count.max_value();
                        if let Some((r, l)) =
                            lists.iter().enumerate().find(|(_, l)| l.len() as f64 > max)
                        {
                            return Err(FieldError::new(
                                format!("{at}, row {r}"),
                                format!(
                                    "{} items do not fit the count type {} (at most {max})",
                                    l.len(),
                                    count.name()
                                ),
                            ));
                        }
                    }
                    (PropertyKind::Scalar(_), PropertyData::List(_)) => {
                        return Err(FieldError::new(
                            at,
                            "declared scalar but the data are lists",
                        ));
                    }
                    (PropertyKind::List { .. }, PropertyData::Scalar(_)) => {
                        return Err(FieldError::new(
                            at,
                            "declared list but the data are scalars",
                        ));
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

#[cfg(test)]
mod tests {
    use super::read::*;
    use super::write::*;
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
        assert_eq!(msg.field, "element vertex, property x", "{msg}");
        assert!(ply_to_bytes(&ply).is_empty());
        let mut out = Vec::new();
        let e = write_ply(&ply, &mut out).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput);
        assert!(out.is_empty());

        let mut ply = small_mesh(PlyFormat::Ascii);
        ply.elements[1].data[0] = PropertyData::Scalar(vec![0.0, 1.0]);
        assert!(ply.check().unwrap_err().message.contains("scalars"));

        let mut ply = small_mesh(PlyFormat::Ascii);
        ply.elements[1].data[0] = PropertyData::List(vec![vec![0.0; 256], vec![]]);
        assert!(ply.check().unwrap_err().message.contains("do not fit"));

        let mut ply = small_mesh(PlyFormat::Ascii);
        ply.elements[1].data.pop();
        assert!(ply.check().unwrap_err().message.contains("data columns"));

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
