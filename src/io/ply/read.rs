//! Reading PLY bodies: binary (either byte order) and ASCII.

use super::header::{parse_header, snippet, Decl};
use super::*;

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

/// Context of the element being read, for error messages.
pub(super) struct Ctx<'a> {
    pub(super) path: &'a Path,
    pub(super) element: &'a str,
    pub(super) count: usize,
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
pub(super) enum Column {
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

pub(super) fn trailing_error(path: &Path, elements: &[Element], found: &[u8]) -> Error {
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
pub(super) fn decode(ty: ScalarType, b: &[u8], big: bool) -> f64 {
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
pub(super) fn read_column(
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

pub(super) fn read_binary_body(
    body: &[u8],
    decls: Vec<Decl>,
    big: bool,
    path: &Path,
) -> Result<Vec<Element>> {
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
pub(super) fn read_binary_fixed(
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
pub(super) fn read_binary_rows(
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
pub(super) struct Tokens<'a> {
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
pub(super) fn parse_number(tok: &[u8], ty: ScalarType) -> Option<f64> {
    let s = std::str::from_utf8(tok).ok()?;
    if ty == ScalarType::F32 {
        s.parse::<f32>().ok().map(f64::from)
    } else {
        s.parse::<f64>().ok()
    }
}

pub(super) fn read_ascii_body(body: &[u8], decls: Vec<Decl>, path: &Path) -> Result<Vec<Element>> {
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
pub(super) fn read_ascii_count(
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
