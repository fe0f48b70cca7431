//! PNG (and JPEG) images: 8-bit RGB frames, 16-bit depth maps, 8-bit masks.
//!
//! Readers decode the whole file, so a truncated or corrupt image is an error that
//! names the file. Depth must be a 16-bit single-channel PNG: an 8-bit depth image is
//! refused, as it cannot hold millimetres.

use crate::error::{Error, Result};
use crate::image::{DepthMap, GrayImage, Image, ImageSize, RgbImage};
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{DynamicImage, ExtendedColorType, ImageEncoder};
use std::path::Path;

/// Pixel layout of a decoded image file, as reported by [`read_any`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelKind {
    /// 8-bit single channel.
    Gray8,
    /// 16-bit single channel.
    Gray16,
    /// 8-bit RGB.
    Rgb8,
    /// 8-bit RGB with alpha.
    Rgba8,
    /// Anything else (16-bit colour, float, gray + alpha).
    Other,
}

impl PixelKind {
    /// A short human name ("16-bit gray", "8-bit RGB", …).
    pub fn describe(&self) -> &'static str {
        match self {
            PixelKind::Gray8 => "8-bit gray",
            PixelKind::Gray16 => "16-bit gray",
            PixelKind::Rgb8 => "8-bit RGB",
            PixelKind::Rgba8 => "8-bit RGBA",
            PixelKind::Other => "an unsupported pixel type",
        }
    }
}

fn decode(path: &Path) -> Result<DynamicImage> {
    let reader = image::ImageReader::open(path)
        .map_err(|e| Error::io(path, e))?
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    reader.decode().map_err(|source| Error::Image {
        path: path.to_path_buf(),
        source,
    })
}

fn kind_of(img: &DynamicImage) -> PixelKind {
    match img {
        DynamicImage::ImageLuma8(_) => PixelKind::Gray8,
        DynamicImage::ImageLuma16(_) => PixelKind::Gray16,
        DynamicImage::ImageRgb8(_) => PixelKind::Rgb8,
        DynamicImage::ImageRgba8(_) => PixelKind::Rgba8,
        _ => PixelKind::Other,
    }
}

fn size_of(img: &DynamicImage) -> ImageSize {
    ImageSize::new(img.width() as usize, img.height() as usize)
}

/// Decodes any image fully and reports its size and pixel kind (used by `validate`).
pub fn read_any(path: &Path) -> Result<(ImageSize, PixelKind)> {
    let img = decode(path)?;
    Ok((size_of(&img), kind_of(&img)))
}

/// Reads an 8-bit RGB image (an RGBA image loses its alpha; gray is expanded).
pub fn read_rgb(path: &Path) -> Result<RgbImage> {
    let img = decode(path)?;
    let size = size_of(&img);
    let rgb = match img {
        DynamicImage::ImageRgb8(b) => b.into_raw(),
        DynamicImage::ImageRgba8(_)
        | DynamicImage::ImageLuma8(_)
        | DynamicImage::ImageLumaA8(_) => img.to_rgb8().into_raw(),
        other => {
            return Err(Error::invalid(
                path,
                "pixel type",
                format!("expected an 8-bit RGB image, got {:?}", other.color()),
            ))
        }
    };
    Image::from_vec(size, rgb).map_err(|e| Error::malformed(path, "pixels", e))
}

/// Reads a 16-bit single-channel depth PNG; `depth_scale` (mm per unit) comes from
/// `scene_camera.json`.
pub fn read_depth(path: &Path, depth_scale: f64) -> Result<DepthMap> {
    let img = decode(path)?;
    let size = size_of(&img);
    match img {
        DynamicImage::ImageLuma16(b) => {
            let raw = Image::from_vec(size, b.into_raw())
                .map_err(|e| Error::malformed(path, "pixels", e))?;
            Ok(DepthMap::new(raw, depth_scale))
        }
        other => Err(Error::invalid(
            path,
            "bit depth",
            format!(
                "depth must be a 16-bit single-channel PNG, got {}",
                kind_of(&other).describe()
            ),
        )),
    }
}

/// Reads an 8-bit mask (any non-zero value is inside).
pub fn read_mask(path: &Path) -> Result<GrayImage> {
    let img = decode(path)?;
    let size = size_of(&img);
    let data = match img {
        DynamicImage::ImageLuma8(b) => b.into_raw(),
        DynamicImage::ImageLuma16(b) => b
            .into_raw()
            .into_iter()
            .map(|v| if v > 0 { 255 } else { 0 })
            .collect(),
        DynamicImage::ImageLumaA8(_) | DynamicImage::ImageLumaA16(_) => img.to_luma8().into_raw(),
        other => {
            return Err(Error::invalid(
                path,
                "colour type",
                format!(
                    "expected a single-channel (grey) mask, got {:?}",
                    other.color()
                ),
            ))
        }
    };
    Image::from_vec(size, data).map_err(|e| Error::malformed(path, "pixels", e))
}

fn encode_png(path: &Path, bytes: &[u8], size: ImageSize, color: ExtendedColorType) -> Result<()> {
    super::write_atomic(path, |w| {
        let enc = PngEncoder::new_with_quality(w, CompressionType::Fast, FilterType::Adaptive);
        enc.write_image(bytes, size.width as u32, size.height as u32, color)
            .map_err(|source| Error::Image {
                path: path.to_path_buf(),
                source,
            })
    })
}

/// Writes an 8-bit RGB PNG atomically.
pub fn write_rgb(path: &Path, img: &RgbImage) -> Result<()> {
    encode_png(path, img.data(), img.size(), ExtendedColorType::Rgb8)
}

/// Writes an 8-bit single-channel PNG atomically (masks).
pub fn write_gray(path: &Path, img: &GrayImage) -> Result<()> {
    encode_png(path, img.data(), img.size(), ExtendedColorType::L8)
}

/// Writes the raw values of a depth map as a 16-bit PNG atomically (the scale is
/// stored in `scene_camera.json`, not in the image).
pub fn write_depth(path: &Path, depth: &DepthMap) -> Result<()> {
    // PNG stores 16-bit samples big-endian; the encoder expects native-endian u16 bytes.
    let bytes: Vec<u8> = depth
        .raw
        .data()
        .iter()
        .flat_map(|v| v.to_ne_bytes())
        .collect();
    encode_png(path, &bytes, depth.size(), ExtendedColorType::L16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_round_trip_with_scale() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.png");
        let size = ImageSize::new(5, 3);
        let raw: Vec<u16> = (0..15).map(|i| (i * 4099) as u16).collect();
        let d = DepthMap::new(Image::from_vec(size, raw.clone()).unwrap(), 0.1);
        write_depth(&p, &d).unwrap();
        let back = read_depth(&p, 0.1).unwrap();
        assert_eq!(back.raw.data(), &raw[..]);
        assert_eq!(back.mm(0, 0), None);
        // raw 4099 at (1, 0) × 0.1 mm = 409.9 mm
        approx::assert_relative_eq!(back.mm(1, 0).unwrap(), 409.9, epsilon = 1e-9);
        approx::assert_relative_eq!(back.mm(4, 2).unwrap(), 14.0 * 4099.0 * 0.1, epsilon = 1e-9);
    }

    #[test]
    fn eight_bit_depth_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d8.png");
        write_gray(&p, &GrayImage::filled(ImageSize::new(4, 4), 7)).unwrap();
        let err = read_depth(&p, 1.0).unwrap_err().to_string();
        assert!(err.contains("d8.png") && err.contains("16-bit"), "{err}");
    }

    #[test]
    fn truncated_png_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("rgb.png");
        write_rgb(&p, &RgbImage::filled(ImageSize::new(32, 32), 9)).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
        let err = read_rgb(&p).unwrap_err().to_string();
        assert!(err.contains("rgb.png"), "{err}");
    }

    #[test]
    fn rgb_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.png");
        let size = ImageSize::new(3, 2);
        let img = RgbImage::from_vec(size, (0..18).map(|v| v as u8 * 13).collect()).unwrap();
        write_rgb(&p, &img).unwrap();
        assert_eq!(read_rgb(&p).unwrap(), img);
    }
}
