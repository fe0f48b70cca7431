//! A content-addressed store of restorations, so that trainings on the same frames with
//! the same restorer (a student's localiser and crop network, a resumed run, every
//! student of a study) dehaze each image once.
//!
//! An entry is keyed by the restorer's fingerprint (a learned model's weights and
//! settings, or a prior's parameters) and the exact input image (its size and bytes), so
//! a hit returns bit for bit what [`Restorer::run`] would. Layout:
//! `DIR/<restorer fingerprint>/<image fingerprint>.dhz`, each file written atomically:
//! magic `RA6DDHZ1`, width and height (u32 LE), airlight (3 × f32 LE), the restored RGB
//! (w·h·3 bytes), the attention (w·h f32 LE), and an FNV-1a 64 checksum of everything
//! before it. An entry that does not read back (truncated, another size, a bad checksum)
//! is recomputed and replaced.

use super::{Dehazed, Restorer};
use crate::error::Result;
use crate::image::{FloatMap, ImageSize, RgbImage};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

const MAGIC: &[u8; 8] = b"RA6DDHZ1";

/// A directory of restorations by one restorer.
#[derive(Debug)]
pub struct DehazeCache {
    dir: PathBuf,
    hits: AtomicUsize,
    misses: AtomicUsize,
}

impl DehazeCache {
    /// The store for `restorer` under `root` (created when missing).
    pub fn open(root: &Path, restorer: &Restorer) -> Result<DehazeCache> {
        let dir = root.join(format!("{:016x}", restorer.fingerprint()));
        std::fs::create_dir_all(&dir).map_err(|e| crate::Error::io(&dir, e))?;
        crate::io::sweep_stale(&dir);
        Ok(DehazeCache {
            dir,
            hits: AtomicUsize::new(0),
            misses: AtomicUsize::new(0),
        })
    }

    /// The folder the entries are in.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// `restorer.run(img)`, read from the store when it holds it, else computed and
    /// stored.
    pub fn run(&self, restorer: &Restorer, img: &RgbImage) -> Result<Dehazed> {
        let path = self
            .dir
            .join(format!("{:016x}.dhz", image_fingerprint(img)));
        if let Some(d) = std::fs::read(&path)
            .ok()
            .and_then(|b| decode(&b, img.size()))
        {
            self.hits.fetch_add(1, Ordering::Relaxed);
            return Ok(d);
        }
        let d = restorer.run(img);
        crate::io::write_bytes_atomic(&path, &encode(&d))?;
        self.misses.fetch_add(1, Ordering::Relaxed);
        Ok(d)
    }

    /// (read from the store, computed) since it was opened.
    pub fn counts(&self) -> (usize, usize) {
        (
            self.hits.load(Ordering::Relaxed),
            self.misses.load(Ordering::Relaxed),
        )
    }
}

/// Fingerprint of an input image: its size and bytes.
fn image_fingerprint(img: &RgbImage) -> u64 {
    let mut b = Vec::with_capacity(8 + img.data().len());
    b.extend_from_slice(&(img.width() as u32).to_le_bytes());
    b.extend_from_slice(&(img.height() as u32).to_le_bytes());
    b.extend_from_slice(img.data());
    crate::io::fnv1a64(&b)
}

fn encode(d: &Dehazed) -> Vec<u8> {
    let (w, h) = (d.restored.width(), d.restored.height());
    let mut b = Vec::with_capacity(40 + w * h * 7);
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&(w as u32).to_le_bytes());
    b.extend_from_slice(&(h as u32).to_le_bytes());
    for a in d.airlight {
        b.extend_from_slice(&a.to_le_bytes());
    }
    b.extend_from_slice(d.restored.data());
    for v in d.attention.data() {
        b.extend_from_slice(&v.to_le_bytes());
    }
    let sum = crate::io::fnv1a64(&b);
    b.extend_from_slice(&sum.to_le_bytes());
    b
}

/// The entry in `b`, when it is whole and of an image of `size`.
fn decode(b: &[u8], size: ImageSize) -> Option<Dehazed> {
    let (w, h) = (size.width, size.height);
    let body = 8 + 8 + 12 + w * h * 3 + w * h * 4;
    if b.len() != body + 8 || &b[..8] != MAGIC {
        return None;
    }
    let u32_at = |i: usize| u32::from_le_bytes(b[i..i + 4].try_into().unwrap_or_default());
    let f32_at = |i: usize| f32::from_le_bytes(b[i..i + 4].try_into().unwrap_or_default());
    if u32_at(8) as usize != w || u32_at(12) as usize != h {
        return None;
    }
    let sum = u64::from_le_bytes(b[body..].try_into().ok()?);
    if crate::io::fnv1a64(&b[..body]) != sum {
        return None;
    }
    let airlight = [f32_at(16), f32_at(20), f32_at(24)];
    let rgb_end = 28 + w * h * 3;
    let restored = RgbImage::from_vec(size, b[28..rgb_end].to_vec()).ok()?;
    let att: Vec<f32> = (0..w * h).map(|i| f32_at(rgb_end + 4 * i)).collect();
    let attention = FloatMap::from_vec(size, att).ok()?;
    Some(Dehazed {
        restored,
        attention,
        airlight,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attention::DcpParams;

    fn image(seed: u8) -> RgbImage {
        let size = ImageSize::new(13, 9);
        let data = (0..13 * 9 * 3)
            .map(|i| (i as u8).wrapping_mul(37).wrapping_add(seed))
            .collect();
        RgbImage::from_vec(size, data).unwrap()
    }

    #[test]
    fn a_hit_returns_exactly_what_the_restorer_computes() {
        let dir = tempfile::tempdir().unwrap();
        let r = Restorer::Dcp(DcpParams::default());
        let c = DehazeCache::open(dir.path(), &r).unwrap();
        let img = image(3);
        let first = c.run(&r, &img).unwrap();
        assert_eq!(first, r.run(&img));
        assert_eq!(c.counts(), (0, 1));
        // a second store on the same folder reads it back, bit for bit
        let c2 = DehazeCache::open(dir.path(), &r).unwrap();
        assert_eq!(c2.run(&r, &img).unwrap(), first);
        assert_eq!(c2.counts(), (1, 0));
        // another image is another entry
        assert_eq!(c2.run(&r, &image(4)).unwrap(), r.run(&image(4)));
        assert_eq!(c2.counts(), (1, 1));
    }

    #[test]
    fn another_restorer_does_not_share_entries_and_a_damaged_entry_is_recomputed() {
        let dir = tempfile::tempdir().unwrap();
        let dcp = Restorer::Dcp(DcpParams::default());
        let cap = Restorer::Cap(crate::attention::CapParams::default());
        let a = DehazeCache::open(dir.path(), &dcp).unwrap();
        let b = DehazeCache::open(dir.path(), &cap).unwrap();
        assert_ne!(a.dir(), b.dir());
        let img = image(9);
        a.run(&dcp, &img).unwrap();
        assert_eq!(b.run(&cap, &img).unwrap(), cap.run(&img));
        assert_eq!(b.counts(), (0, 1));
        // flip one byte of a's entry: the checksum refuses it and it is recomputed
        let entry = std::fs::read_dir(a.dir()).unwrap().next().unwrap().unwrap();
        let mut bytes = std::fs::read(entry.path()).unwrap();
        bytes[40] ^= 1;
        std::fs::write(entry.path(), &bytes).unwrap();
        let a2 = DehazeCache::open(dir.path(), &dcp).unwrap();
        assert_eq!(a2.run(&dcp, &img).unwrap(), dcp.run(&img));
        assert_eq!(a2.counts(), (0, 1));
        // a truncated entry likewise
        std::fs::write(entry.path(), &bytes[..20]).unwrap();
        assert_eq!(a2.run(&dcp, &img).unwrap(), dcp.run(&img));
        assert_eq!(a2.counts(), (0, 2));
    }
}
