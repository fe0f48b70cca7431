//! Typed images: a size, a channel count carried in the type, and a row-major buffer.
//!
//! [`RgbImage`] (8-bit RGB), [`GrayImage`] (8-bit masks), [`FloatMap`] (attention and
//! optical-depth maps in `f32`) and [`DepthMap`] (16-bit depth with its `depth_scale`, so
//! that `raw × depth_scale` is millimetres, as in BOP).

use std::fmt;

/// Width and height of an image in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct ImageSize {
    /// Number of columns.
    pub width: usize,
    /// Number of rows.
    pub height: usize,
}

impl ImageSize {
    /// A size of `width` × `height` pixels.
    pub fn new(width: usize, height: usize) -> Self {
        ImageSize { width, height }
    }

    /// Number of pixels.
    pub fn area(&self) -> usize {
        self.width * self.height
    }
}

impl fmt::Display for ImageSize {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

/// An image with `C` interleaved channels of type `T`, stored row by row.
#[derive(Debug, Clone, PartialEq)]
pub struct Image<T, const C: usize> {
    size: ImageSize,
    data: Vec<T>,
}

/// 8-bit RGB image.
pub type RgbImage = Image<u8, 3>;
/// 8-bit single-channel image (masks: 0 = outside, 255 = inside).
pub type GrayImage = Image<u8, 1>;
/// Single-channel `f32` map (attention, optical depth).
pub type FloatMap = Image<f32, 1>;

/// Error from [`Image::from_vec`] when the buffer does not match the size.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("image buffer has {got} values, expected {expected} for {size} with {channels} channel(s)")]
pub struct BufferSizeError {
    /// Image size.
    pub size: ImageSize,
    /// Channels per pixel.
    pub channels: usize,
    /// Values expected (`width · height · channels`).
    pub expected: usize,
    /// Values given.
    pub got: usize,
}

impl<T: Copy + Default, const C: usize> Image<T, C> {
    /// An image filled with `T::default()`.
    pub fn new(size: ImageSize) -> Self {
        Image {
            size,
            data: vec![T::default(); size.area() * C],
        }
    }

    /// An image filled with `value` in every channel.
    pub fn filled(size: ImageSize, value: T) -> Self {
        Image {
            size,
            data: vec![value; size.area() * C],
        }
    }

    /// Wraps a row-major interleaved buffer, checking its length.
    pub fn from_vec(size: ImageSize, data: Vec<T>) -> Result<Self, BufferSizeError> {
        let expected = size.area() * C;
        if data.len() != expected {
            return Err(BufferSizeError {
                size,
                channels: C,
                expected,
                got: data.len(),
            });
        }
        Ok(Image { size, data })
    }

    /// The size in pixels.
    pub fn size(&self) -> ImageSize {
        self.size
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.size.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.size.height
    }

    /// The interleaved buffer.
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// The interleaved buffer, mutable.
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Consumes the image, returning its buffer.
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }

    /// The `C` channel values of pixel (`u`, `v`) (column, row). Panics when out of range.
    pub fn pixel(&self, u: usize, v: usize) -> &[T] {
        let i = (v * self.size.width + u) * C;
        &self.data[i..i + C]
    }

    /// The `C` channel values of pixel (`u`, `v`), mutable. Panics when out of range.
    pub fn pixel_mut(&mut self, u: usize, v: usize) -> &mut [T] {
        let i = (v * self.size.width + u) * C;
        &mut self.data[i..i + C]
    }
}

impl<T: Copy + Default> Image<T, 1> {
    /// The value at (`u`, `v`). Panics when out of range.
    pub fn get(&self, u: usize, v: usize) -> T {
        self.data[v * self.size.width + u]
    }

    /// Sets the value at (`u`, `v`). Panics when out of range.
    pub fn set(&mut self, u: usize, v: usize, value: T) {
        self.data[v * self.size.width + u] = value;
    }
}

/// A 16-bit depth image: `raw × depth_scale` is the depth in millimetres; 0 = no reading.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    /// The raw 16-bit values, as stored in the PNG.
    pub raw: Image<u16, 1>,
    /// Millimetres per raw unit (BOP's `depth_scale`).
    pub depth_scale: f64,
}

impl DepthMap {
    /// Wraps raw values and their scale.
    pub fn new(raw: Image<u16, 1>, depth_scale: f64) -> Self {
        DepthMap { raw, depth_scale }
    }

    /// The size in pixels.
    pub fn size(&self) -> ImageSize {
        self.raw.size()
    }

    /// Depth at (`u`, `v`) in millimetres, `None` where there is no reading (raw 0).
    pub fn mm(&self, u: usize, v: usize) -> Option<f64> {
        match self.raw.get(u, v) {
            0 => None,
            r => Some(f64::from(r) * self.depth_scale),
        }
    }
}

/// Box-downscales an image by an integer factor (each output pixel the rounded mean of
/// a factor × factor block; a remainder at the right and bottom is dropped).
pub fn downscale(img: &RgbImage, factor: usize) -> RgbImage {
    let f = factor.max(1);
    let size = ImageSize::new(img.width() / f, img.height() / f);
    let mut out = RgbImage::new(size);
    for v in 0..size.height {
        for u in 0..size.width {
            let mut acc = [0u32; 3];
            for dv in 0..f {
                for du in 0..f {
                    let p = img.pixel(u * f + du, v * f + dv);
                    for c in 0..3 {
                        acc[c] += u32::from(p[c]);
                    }
                }
            }
            let n = (f * f) as u32;
            out.pixel_mut(u, v)
                .copy_from_slice(&acc.map(|a| ((a + n / 2) / n) as u8));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downscale_averages_blocks() {
        let mut img = RgbImage::filled(ImageSize::new(5, 4), 100);
        img.pixel_mut(0, 0).copy_from_slice(&[0, 0, 0]);
        let d = downscale(&img, 2);
        // the fifth column is dropped; (0 + 3 × 100) / 4 = 75
        assert_eq!(d.size(), ImageSize::new(2, 2));
        assert_eq!(d.pixel(0, 0), &[75, 75, 75]);
        assert_eq!(d.pixel(1, 1), &[100, 100, 100]);
    }
}
