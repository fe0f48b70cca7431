//! Single-channel float32 EXR maps (attention, optical depth).
//!
//! ra6d writes one channel named `Y` (DESIGN.md §5), ZIP compression, and
//! reads any single-channel EXR whatever its channel name; an EXR with more than one
//! channel or layer is refused with a message naming the file.

use crate::error::{Error, Result};
use crate::image::{FloatMap, ImageSize};
use exr::prelude::*;
use std::path::Path;

/// The channel name ra6d writes.
pub const CHANNEL_NAME: &str = "Y";

/// The most pixels a map may declare: 8192 × 8192 (256 MiB of f32). The header is
/// checked before any pixel is read, so a file of a few hundred bytes declaring a
/// 754,974,641 × 6 window (found by fuzzing) is refused instead of taking gigabytes.
pub const MAX_PIXELS: usize = 1 << 26;

/// Reads a single-channel EXR into a [`FloatMap`] (f16 and u32 samples are converted).
pub fn read_float_map(path: &Path) -> Result<FloatMap> {
    let meta = exr::meta::MetaData::read_from_file(path, false)
        .map_err(|e| Error::malformed(path, "EXR", e))?;
    for h in &meta.headers {
        let (w, hgt) = (h.layer_size.width(), h.layer_size.height());
        if w.checked_mul(hgt).is_none_or(|n| n > MAX_PIXELS) {
            return Err(Error::invalid(
                path,
                "dataWindow",
                format!("{w} × {hgt} pixels, more than a map may have (8192 × 8192)"),
            ));
        }
    }
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_file(path)
        .map_err(|e| Error::malformed(path, "EXR", e))?;
    if image.layer_data.len() != 1 {
        return Err(Error::invalid(
            path,
            "layers",
            format!("expected 1 layer, got {}", image.layer_data.len()),
        ));
    }
    let layer = &image.layer_data[0];
    let channels = &layer.channel_data.list;
    if channels.len() != 1 {
        let names: Vec<String> = channels.iter().map(|c| c.name.to_string()).collect();
        return Err(Error::invalid(
            path,
            "channels",
            format!(
                "expected a single channel (\"{CHANNEL_NAME}\"), got {}: {}",
                channels.len(),
                names.join(", ")
            ),
        ));
    }
    let size = ImageSize::new(layer.size.width(), layer.size.height());
    let values: Vec<f32> = channels[0].sample_data.values_as_f32().collect();
    // a map is a measurement: NaN or ±inf in one would reach every statistic downstream
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        let w = size.width.max(1);
        return Err(Error::invalid(
            path,
            format!("pixel ({}, {})", i % w, i / w),
            format!(
                "{} is not a finite number (maps hold finite values)",
                values[i]
            ),
        ));
    }
    FloatMap::from_vec(size, values).map_err(|e| Error::malformed(path, "pixels", e))
}

/// Writes a [`FloatMap`] as a single-channel (`Y`) float32 EXR, atomically.
pub fn write_float_map(path: &Path, map: &FloatMap) -> Result<()> {
    let bytes = float_map_to_exr_bytes(map).map_err(|e| Error::malformed(path, "EXR", e))?;
    super::write_bytes_atomic(path, &bytes)
}

/// Encodes a [`FloatMap`] as EXR bytes (ZIP compression, one `Y` channel).
pub fn float_map_to_exr_bytes(map: &FloatMap) -> std::result::Result<Vec<u8>, exr::error::Error> {
    let size = map.size();
    let channel = AnyChannel::new(CHANNEL_NAME, FlatSamples::F32(map.data().to_vec()));
    let encoding = Encoding {
        compression: Compression::ZIP16,
        ..Encoding::default()
    };
    let layer = Layer::new(
        (size.width, size.height),
        LayerAttributes::default(),
        encoding,
        AnyChannels::sort(SmallVec::from_vec(vec![channel])),
    );
    let image = Image::from_layer(layer);
    let mut cursor = std::io::Cursor::new(Vec::new());
    image.write().non_parallel().to_buffered(&mut cursor)?;
    Ok(cursor.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.exr");
        let size = ImageSize::new(7, 5);
        let vals: Vec<f32> = (0..35).map(|i| (i as f32 * 0.37).sin().abs()).collect();
        let map = FloatMap::from_vec(size, vals).unwrap();
        write_float_map(&p, &map).unwrap();
        assert_eq!(read_float_map(&p).unwrap(), map);
    }

    #[test]
    fn two_channels_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("two.exr");
        let a = AnyChannel::new("A", FlatSamples::F32(vec![0.0; 4]));
        let b = AnyChannel::new("B", FlatSamples::F32(vec![1.0; 4]));
        let layer = Layer::new(
            (2, 2),
            LayerAttributes::default(),
            Encoding::default(),
            AnyChannels::sort(SmallVec::from_vec(vec![a, b])),
        );
        Image::from_layer(layer).write().to_file(&p).unwrap();
        let err = read_float_map(&p).unwrap_err().to_string();
        assert!(err.contains("two.exr") && err.contains("channels"), "{err}");
    }
}
