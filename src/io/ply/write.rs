//! Writing PLY files in any of the three formats.

use super::*;
use std::io::Write;

/// Buffered bytes are handed to the writer once they exceed this size.
pub(super) const FLUSH_AT: usize = 1 << 16;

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

pub(super) fn write_header(ply: &Ply, buf: &mut Vec<u8>) -> std::io::Result<()> {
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

pub(super) fn mismatch(e: &Element, p: &Property) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!(
            "element {}, property {}: data do not match the property",
            e.name, p.name
        ),
    )
}

#[inline]
pub(super) fn encode(ty: ScalarType, v: f64, big: bool, buf: &mut Vec<u8>) {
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

pub(super) fn write_binary_body(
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

pub(super) fn write_ascii_value(ty: ScalarType, v: f64, buf: &mut Vec<u8>) -> std::io::Result<()> {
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

pub(super) fn write_ascii_body(
    ply: &Ply,
    buf: &mut Vec<u8>,
    w: &mut dyn Write,
) -> std::io::Result<()> {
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
