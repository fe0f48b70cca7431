//! Deterministic procedural object meshes for the synthetic paired clean/aerosol RGB-D
//! benchmark: stand-ins for the four RA6D objects (a cat figurine, a glue bottle, a ball
//! valve and a globe valve, filmed in the paper on a turntable in steam) and simple
//! distractor primitives for cluttered test scenes.
//!
//! Units are millimetres. Every object lives in its model frame: the origin is the centre
//! of the vertices' 3-D bounding box, z points up and the object stands on its base (at
//! min z). Meshes carry per-vertex colours and unit outward normals; faces are wound
//! counter-clockwise seen from outside. Every part is a closed surface, built from rings
//! of vertices (lofts, revolutions, ellipsoids, tubes, tori) or subdivided boxes; parts
//! may interpenetrate, as the meshes are meant for a z-buffer, not for booleans.
//!
//! Nothing is random: textures come from a hashed value noise, so the same call returns
//! bit-identical meshes every time, on any thread.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::geometry::mesh::{aabb, diameter};
use crate::geometry::Mesh;

/// Surface material class, used by the renderer and the depth-sensor model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum MaterialKind {
    /// Diffuse, non-reflective surface (painted figurine, cardboard, fur).
    Matte,
    /// Glossy dielectric with a weak specular lobe (plastic, paint).
    Plastic,
    /// Strongly specular conductor (steel, brass, cast iron).
    Metal,
}

/// A procedural object: its mesh, and the material of each vertex.
#[derive(Debug, Clone, PartialEq)]
pub struct ProceduralObject {
    /// Short name, as in [`NAMES`].
    pub name: &'static str,
    /// Object id in the benchmark (the RA6D / LINEMOD-style numbering).
    pub obj_id: u32,
    /// The mesh in the model frame, in millimetres, with colours and normals.
    pub mesh: Mesh,
    /// Material of each vertex (same length as `mesh.vertices`).
    pub materials: Vec<MaterialKind>,
    /// Whether the object (geometry and colour) is unchanged by a 180° turn about z.
    pub symmetric_180_z: bool,
}

/// Names accepted by [`by_name`], in object-id order.
pub const NAMES: [&str; 4] = ["cat", "glue", "ballvalve", "globevalve"];

/// The procedural object called `name` (one of [`NAMES`]), `None` for any other name.
pub fn by_name(name: &str) -> Option<ProceduralObject> {
    match name {
        "cat" => Some(cat()),
        "glue" => Some(glue()),
        "ballvalve" => Some(ball_valve()),
        "globevalve" => Some(globe_valve()),
        _ => None,
    }
}

// ---------------------------------------------------------------------------------------
// Builder
// ---------------------------------------------------------------------------------------

type Iso = Isometry3<f64>;
type ColorFn<'a> = &'a dyn Fn(&Surf) -> [u8; 3];

/// A surface sample handed to colour closures.
struct Surf {
    /// Position in the construction frame (before recentring and scaling).
    p: Point3<f64>,
    /// Approximate outward direction (radial direction of the ring, or face normal).
    dir: Vector3<f64>,
    /// Parameter along the part, 0 at its first ring and 1 at its last.
    t: f64,
    /// Index around the ring (or across a box face).
    j: usize,
    /// Number of vertices per ring.
    segs: usize,
}

impl Surf {
    fn new(p: Point3<f64>, dir: Vector3<f64>, t: f64, j: usize, segs: usize) -> Self {
        Surf { p, dir, t, j, segs }
    }
}

/// A ring of vertices `c + a·cos θ + b·sin θ`; the part advances along `a × b`.
#[derive(Clone, Copy, PartialEq)]
struct Ring {
    c: Point3<f64>,
    a: Vector3<f64>,
    b: Vector3<f64>,
}

impl Ring {
    fn new(c: Point3<f64>, a: Vector3<f64>, b: Vector3<f64>) -> Self {
        Ring { c, a, b }
    }
}

/// How an open ring sequence is closed in world coordinates.
#[derive(Clone, Copy)]
enum Cap {
    /// A flat disc over the end ring (with a crease at its rim).
    Flat,
    /// A fan to one apex vertex.
    Pole(Point3<f64>),
}

/// How a loft is closed, in its local frame.
#[derive(Clone, Copy)]
enum End {
    /// A flat disc over the end section.
    Flat,
    /// A fan to an apex on the end section's axis at this local z.
    Pole(f64),
}

/// A loft section in the part's local frame: `[x, y, rx, ry, z]`, an ellipse of semi-axes
/// `rx`, `ry` centred at `(x, y, z)` in a plane of constant z.
type Sec = [f64; 5];

fn circ(r: f64, z: f64) -> Sec {
    [0.0, 0.0, r, r, z]
}

/// Longest axial step between the rings of a cylinder, mm.
const CYL_STEP: f64 = 8.0;
/// Target edge length around a ring (construction frame), mm.
const EDGE_MM: f64 = 3.0;
/// Fewest and most vertices per ring chosen from a radius.
const MIN_SEGS: usize = 12;
const MAX_SEGS: usize = 96;

struct Builder {
    verts: Vec<Point3<f64>>,
    cols: Vec<[u8; 3]>,
    mats: Vec<MaterialKind>,
    faces: Vec<[u32; 3]>,
    /// Material of the vertices added next.
    mat: MaterialKind,
    /// Fewest vertices per ring chosen by [`Builder::segs_for`].
    min_segs: usize,
}

impl Builder {
    fn new(mat: MaterialKind) -> Self {
        Builder {
            verts: Vec::new(),
            cols: Vec::new(),
            mats: Vec::new(),
            faces: Vec::new(),
            mat,
            min_segs: MIN_SEGS,
        }
    }

    /// Vertices per ring for a ring of radius `r`: a multiple of 4 near `EDGE_MM` spacing.
    fn segs_for(&self, r: f64) -> usize {
        let n = (TAU * r / EDGE_MM).ceil() as usize;
        (n.div_ceil(4) * 4).clamp(self.min_segs, MAX_SEGS)
    }

    fn vertex(&mut self, s: &Surf, col: ColorFn) -> u32 {
        let i = self.verts.len() as u32;
        self.verts.push(s.p);
        self.cols.push(col(s));
        self.mats.push(self.mat);
        i
    }

    /// A surface through `rings` with `segs` vertices each, closed by two caps, or into a
    /// loop (last ring joined to the first) when `caps` is `None`. Two equal consecutive
    /// rings mark a crease: no strip joins them.
    fn rings(&mut self, rings: &[Ring], segs: usize, caps: Option<(Cap, Cap)>, col: ColorFn) {
        let (Some(&first), Some(&last)) = (rings.first(), rings.last()) else {
            return;
        };
        let mut rs = Vec::with_capacity(rings.len() + 2);
        let mut poles = (None, None);
        if let Some((c0, c1)) = caps {
            poles.0 = Some(match c0 {
                Cap::Flat => {
                    rs.push(first);
                    first.c
                }
                Cap::Pole(p) => p,
            });
            rs.extend_from_slice(rings);
            poles.1 = Some(match c1 {
                Cap::Flat => {
                    rs.push(last);
                    last.c
                }
                Cap::Pole(p) => p,
            });
        } else {
            rs.extend_from_slice(rings);
        }
        let nk = rs.len();
        let base = self.verts.len();
        for (k, r) in rs.iter().enumerate() {
            let t = k as f64 / (nk.max(2) - 1) as f64;
            for j in 0..segs {
                let (s, c) = (TAU * j as f64 / segs as f64).sin_cos();
                let off = r.a * c + r.b * s;
                let dir = off.try_normalize(1e-12).unwrap_or_else(Vector3::z);
                self.vertex(&Surf::new(r.c + off, dir, t, j, segs), col);
            }
        }
        let id = |k: usize, j: usize| (base + k * segs + j % segs) as u32;
        let strips = if caps.is_some() { nk - 1 } else { nk };
        for k in 0..strips {
            let k2 = (k + 1) % nk;
            if rs[k] == rs[k2] {
                continue;
            }
            for j in 0..segs {
                let (a, b, c, d) = (id(k, j), id(k, j + 1), id(k2, j + 1), id(k2, j));
                self.faces.push([a, b, c]);
                self.faces.push([a, c, d]);
            }
        }
        let axis = |r: &Ring| {
            r.a.cross(&r.b)
                .try_normalize(1e-12)
                .unwrap_or_else(Vector3::z)
        };
        if let Some(p) = poles.0 {
            let pi = self.vertex(&Surf::new(p, -axis(&rs[0]), 0.0, 0, segs), col);
            for j in 0..segs {
                self.faces.push([pi, id(0, j + 1), id(0, j)]);
            }
        }
        if let Some(p) = poles.1 {
            let pi = self.vertex(&Surf::new(p, axis(&rs[nk - 1]), 1.0, 0, segs), col);
            for j in 0..segs {
                self.faces.push([pi, id(nk - 1, j), id(nk - 1, j + 1)]);
            }
        }
    }

    /// A loft through elliptic sections of increasing local z, placed by `iso`.
    fn loft(&mut self, secs: &[Sec], segs: usize, ends: (End, End), iso: &Iso, col: ColorFn) {
        let (Some(f), Some(l)) = (secs.first(), secs.last()) else {
            return;
        };
        let rings: Vec<Ring> = secs
            .iter()
            .map(|s| {
                Ring::new(
                    iso * Point3::new(s[0], s[1], s[4]),
                    iso.rotation * Vector3::new(s[2], 0.0, 0.0),
                    iso.rotation * Vector3::new(0.0, s[3], 0.0),
                )
            })
            .collect();
        let cap = |e: End, s: &Sec| match e {
            End::Flat => Cap::Flat,
            End::Pole(z) => Cap::Pole(iso * Point3::new(s[0], s[1], z)),
        };
        self.rings(&rings, segs, Some((cap(ends.0, f), cap(ends.1, l))), col);
    }

    /// An ellipsoid of semi-axes `r` centred at the origin of `iso`.
    fn ellipsoid(&mut self, r: [f64; 3], iso: &Iso, col: ColorFn) {
        let segs = self.segs_for(r[0].max(r[1]));
        let bands = (segs / 2).max(6);
        let secs: Vec<Sec> = (1..bands)
            .map(|k| {
                let (s, c) = (PI * k as f64 / bands as f64).sin_cos();
                [0.0, 0.0, r[0] * s, r[1] * s, -r[2] * c]
            })
            .collect();
        self.loft(&secs, segs, (End::Pole(-r[2]), End::Pole(r[2])), iso, col);
    }

    /// A closed `n`-gon prism of circumradius `r` from local z `z.0` to `z.1`.
    fn prism(&mut self, r: f64, z: (f64, f64), n: usize, iso: &Iso, col: ColorFn) {
        let (z0, z1) = (z.0.min(z.1), z.0.max(z.1));
        let k = (((z1 - z0) / CYL_STEP).ceil() as usize).max(1);
        let secs: Vec<Sec> = (0..=k)
            .map(|i| circ(r, z0 + (z1 - z0) * i as f64 / k as f64))
            .collect();
        self.loft(&secs, n, (End::Flat, End::Flat), iso, col);
    }

    /// A closed cylinder of radius `r` from local z `z.0` to `z.1`.
    fn cyl(&mut self, r: f64, z: (f64, f64), iso: &Iso, col: ColorFn) {
        self.prism(r, z, self.segs_for(r), iso, col);
    }

    /// A tube of varying radius `radius(t)`, t ∈ [0, 1], along a polyline, with rounded
    /// ends (frames by parallel transport).
    fn tube(&mut self, path: &[Point3<f64>], radius: &dyn Fn(f64) -> f64, col: ColorFn) {
        let n = path.len();
        if n < 2 {
            return;
        }
        let tan = |i: usize| {
            (path[(i + 1).min(n - 1)] - path[i.saturating_sub(1)])
                .try_normalize(1e-12)
                .unwrap_or_else(Vector3::x)
        };
        let t0 = tan(0);
        let steep = t0.z.abs() >= 0.9;
        let helper = if steep { Vector3::x() } else { Vector3::z() };
        let mut nrm = t0.cross(&helper).normalize();
        let mut frames = Vec::with_capacity(n);
        for (i, p) in path.iter().enumerate() {
            let t = tan(i);
            nrm = (nrm - t * nrm.dot(&t)).normalize();
            let r = radius(i as f64 / (n - 1) as f64);
            frames.push((*p, t, nrm, t.cross(&nrm), r));
        }
        // Rounded ends: two shrinking rings beyond each end, then the pole.
        type Frame = (Point3<f64>, Vector3<f64>, Vector3<f64>, Vector3<f64>, f64);
        let end_rings = |&(c, t, a, b, r): &Frame, sg: f64| {
            [FRAC_PI_2 / 3.0, FRAC_PI_2 * 2.0 / 3.0].map(|phi: f64| {
                Ring::new(
                    c + t * (sg * r * phi.sin()),
                    a * (r * phi.cos()),
                    b * (r * phi.cos()),
                )
            })
        };
        let (f0, f1) = (frames[0], frames[n - 1]);
        let mut rings: Vec<Ring> = end_rings(&f0, -1.0).into_iter().rev().collect();
        rings.extend(
            frames
                .iter()
                .map(|&(c, _, a, b, r)| Ring::new(c, a * r, b * r)),
        );
        rings.extend(end_rings(&f1, 1.0));
        let caps = (Cap::Pole(f0.0 - f0.1 * f0.4), Cap::Pole(f1.0 + f1.1 * f1.4));
        let segs = self.segs_for(f0.4.max(f1.4));
        self.rings(&rings, segs, Some(caps), col);
    }

    /// A torus around the local z axis.
    fn torus(&mut self, major: f64, minor: f64, iso: &Iso, col: ColorFn) {
        let n = self.segs_for(major);
        let rings: Vec<Ring> = (0..n)
            .map(|i| {
                let (s, c) = (TAU * i as f64 / n as f64).sin_cos();
                let radial = Vector3::new(c, s, 0.0);
                Ring::new(
                    iso * Point3::from(radial * major),
                    iso.rotation * Vector3::new(0.0, 0.0, minor),
                    iso.rotation * (radial * minor),
                )
            })
            .collect();
        self.rings(&rings, self.segs_for(minor), None, col);
    }

    /// A box of edge lengths `size` centred at the origin of `iso`, each face an n × n grid.
    fn cuboid(&mut self, size: [f64; 3], iso: &Iso, n: usize, col: ColorFn) {
        // (normal axis, sign, u axis, v axis) with u × v = sign · normal axis.
        const FACES: [(usize, f64, usize, usize); 6] = [
            (0, 1.0, 1, 2),
            (0, -1.0, 2, 1),
            (1, 1.0, 2, 0),
            (1, -1.0, 0, 2),
            (2, 1.0, 0, 1),
            (2, -1.0, 1, 0),
        ];
        let n = n.max(1);
        let h = Vector3::from(size) * 0.5;
        for &(ax, sg, u, v) in &FACES {
            let base = self.verts.len() as u32;
            let mut normal = Vector3::zeros();
            normal[ax] = sg;
            let dir = iso.rotation * normal;
            for i in 0..=n {
                for j in 0..=n {
                    let mut q = Vector3::zeros();
                    q[ax] = sg * h[ax];
                    q[u] = h[u] * (2.0 * i as f64 / n as f64 - 1.0);
                    q[v] = h[v] * (2.0 * j as f64 / n as f64 - 1.0);
                    let (p, t) = (iso * Point3::from(q), j as f64 / n as f64);
                    self.vertex(&Surf::new(p, dir, t, i, n), col);
                }
            }
            let id = |i: usize, j: usize| base + (i * (n + 1) + j) as u32;
            for i in 0..n {
                for j in 0..n {
                    self.faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                    self.faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
                }
            }
        }
    }

    /// The finished mesh scaled to `diameter`, as a named object.
    fn object(self, name: &'static str, obj_id: u32, diameter: f64, sym: bool) -> ProceduralObject {
        let (mesh, materials) = self.finish(Some(diameter));
        ProceduralObject {
            name,
            obj_id,
            mesh,
            materials,
            symmetric_180_z: sym,
        }
    }

    /// Recentres on the bounding-box centre, optionally scales to an exact diameter, and
    /// computes area-weighted vertex normals.
    fn finish(self, target_diameter: Option<f64>) -> (Mesh, Vec<MaterialKind>) {
        let (mut verts, faces) = (self.verts, self.faces);
        recentre(&mut verts);
        if let Some(target) = target_diameter {
            let d = diameter(&verts);
            if d > 0.0 {
                let s = target / d;
                for v in &mut verts {
                    *v = Point3::from(v.coords * s);
                }
                recentre(&mut verts);
            }
        }
        let mut acc = vec![Vector3::<f64>::zeros(); verts.len()];
        for f in &faces {
            let [a, b, c] = f.map(|i| i as usize);
            let n = (verts[b] - verts[a]).cross(&(verts[c] - verts[a]));
            for i in [a, b, c] {
                acc[i] += n;
            }
        }
        let normals = acc
            .iter()
            .map(|n| {
                let unit = n.try_normalize(f64::MIN_POSITIVE);
                unit.unwrap_or_else(Vector3::z).cast::<f32>().normalize()
            })
            .collect();
        let (colors, normals) = (Some(self.cols), Some(normals));
        let mesh = Mesh {
            vertices: verts,
            faces,
            colors,
            normals,
        };
        (mesh, self.mats)
    }
}

fn recentre(verts: &mut [Point3<f64>]) {
    if let Some(bb) = aabb(verts) {
        let c = bb.center().coords;
        for v in verts.iter_mut() {
            *v = Point3::from(v.coords - c);
        }
    }
}

/// The rotation taking local +z onto `d`.
fn z_to(d: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::z(), d)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI))
}

/// A frame at `p0` whose local z axis points at `p1`, and the distance between them.
fn frame_between(p0: Point3<f64>, p1: Point3<f64>) -> (Iso, f64) {
    let d = p1 - p0;
    (
        Isometry3::from_parts(Translation3::from(p0.coords), z_to(&d)),
        d.norm(),
    )
}

fn at(x: f64, y: f64, z: f64) -> Iso {
    Isometry3::translation(x, y, z)
}

/// Local z along world +x (sign 1) or −x (sign −1), origin at `(0, 0, z)`.
fn along_x(sign: f64, z: f64) -> Iso {
    Isometry3::new(Vector3::new(0.0, 0.0, z), Vector3::y() * (sign * FRAC_PI_2))
}

/// Catmull-Rom resampling of control points: `per` samples per span, ends included.
fn spline<const N: usize>(ctrl: &[[f64; N]], per: usize) -> Vec<[f64; N]> {
    let n = ctrl.len();
    if n < 2 || per == 0 {
        return ctrl.to_vec();
    }
    let mut out = Vec::with_capacity((n - 1) * per + 1);
    for i in 0..n - 1 {
        let (p0, p1, p2, p3) = (
            ctrl[i.saturating_sub(1)],
            ctrl[i],
            ctrl[i + 1],
            ctrl[(i + 2).min(n - 1)],
        );
        for s in 0..per {
            let t = s as f64 / per as f64;
            out.push(std::array::from_fn(|k| {
                let (a, b, c, d) = (p0[k], p1[k], p2[k], p3[k]);
                0.5 * (2.0 * b
                    + (c - a) * t
                    + (2.0 * a - 5.0 * b + 4.0 * c - d) * t * t
                    + (3.0 * b - a - 3.0 * c + d) * t * t * t)
            }));
        }
    }
    out.push(ctrl[n - 1]);
    out
}

// ---------------------------------------------------------------------------------------
// Texture helpers
// ---------------------------------------------------------------------------------------

/// A hashed lattice value in [−1, 1).
fn lattice(i: i64, j: i64, k: i64) -> f64 {
    let mut h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (k as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    h = h.wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

/// Smooth value noise in [−1, 1] with unit lattice spacing.
fn noise(p: Vector3<f64>) -> f64 {
    let f = p.map(f64::floor);
    let w = (p - f).map(|x| x * x * (3.0 - 2.0 * x));
    let (i, j, k) = (f.x as i64, f.y as i64, f.z as i64);
    let mut acc = 0.0;
    for c in 0..8i64 {
        let (dx, dy, dz) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
        let wx = if dx == 1 { w.x } else { 1.0 - w.x };
        let wy = if dy == 1 { w.y } else { 1.0 - w.y };
        let wz = if dz == 1 { w.z } else { 1.0 - w.z };
        acc += wx * wy * wz * lattice(i + dx, j + dy, k + dz);
    }
    acc
}

/// Fractal sum of `octaves` noise layers, roughly in [−1, 1].
fn fbm(p: Vector3<f64>, octaves: u32) -> f64 {
    let (mut sum, mut amp, mut norm, mut q) = (0.0, 1.0, 0.0, p);
    for o in 0..octaves {
        sum += amp * noise(q + Vector3::repeat(31.7 * o as f64));
        norm += amp;
        amp *= 0.5;
        q *= 2.03;
    }
    sum / norm
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn mix(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    std::array::from_fn(|k| a[k] + (b[k] - a[k]) * t)
}

fn rgb(c: [f64; 3]) -> [u8; 3] {
    c.map(|x| x.round().clamp(0.0, 255.0) as u8)
}

/// A metal colour: `base` with a low-frequency casting mottle and fine grain.
fn metal(base: [f64; 3], p: &Point3<f64>) -> [u8; 3] {
    let v = 1.0 + 0.07 * noise(p.coords / 9.0) + 0.035 * noise(p.coords / 2.2);
    rgb(base.map(|x| x * v))
}

// ---------------------------------------------------------------------------------------
// Cat (id 6)
// ---------------------------------------------------------------------------------------

/// Target diameter of the cat, mm.
const CAT_DIAMETER: f64 = 155.0;
/// Centre and semi-axes of the head ellipsoid (construction frame, the cat faces −y).
const CAT_HEAD_C: [f64; 3] = [0.0, -14.0, 118.0];
const CAT_HEAD_R: [f64; 3] = [30.0, 27.0, 26.0];
/// Half the distance between the front legs, mm.
const CAT_LEG_X: f64 = 12.0;
/// Tail tube radius at its root and tip, mm.
const CAT_TAIL_R: (f64, f64) = (7.5, 5.0);

const FUR: [f64; 3] = [196.0, 136.0, 70.0];
const FUR_DARK: [f64; 3] = [88.0, 56.0, 30.0];
const FUR_LIGHT: [f64; 3] = [240.0, 222.0, 190.0];
const EAR_PINK: [f64; 3] = [214.0, 150.0, 140.0];
const NOSE_PINK: [f64; 3] = [196.0, 104.0, 112.0];
const IRIS: [f64; 3] = [170.0, 172.0, 46.0];
const IRIS_RIM: [f64; 3] = [120.0, 130.0, 30.0];
const PUPIL: [f64; 3] = [18.0, 16.0, 14.0];

/// Tabby fur: warped stripes along `stripe`, dark spots and grain, blended towards the
/// light belly colour by `light` ∈ [0, 1].
fn fur(p: &Point3<f64>, stripe: f64, light: f64) -> [u8; 3] {
    let v = p.coords;
    let warp = fbm(v / 24.0, 3);
    let band = smoothstep(0.15, 0.7, (stripe + 3.0 * warp).sin());
    let spot = smoothstep(0.25, 0.55, noise(v / 4.5 + Vector3::new(17.0, 5.0, 3.0)));
    let dark = band.max(0.7 * spot) * (1.0 - light);
    let c = mix(mix(FUR, FUR_DARK, dark), FUR_LIGHT, light);
    let grain = 1.0 + 0.08 * noise(v / 1.6);
    rgb(c.map(|x| x * grain))
}

/// A seated tabby cat figurine, 155 mm in diameter, facing −y, its tail wrapped around
/// its right side (+x) to the front paws. Not symmetric.
pub fn cat() -> ProceduralObject {
    let mut b = Builder::new(MaterialKind::Matte);
    let id = Iso::identity();
    // Body: a seated pear, wide at the haunches, leaning forward (−y) towards the neck.
    let body_ctrl: [Sec; 7] = [
        [0.0, 6.0, 33.0, 38.0, 0.0],
        [0.0, 6.0, 37.0, 42.0, 10.0],
        [0.0, 5.0, 36.5, 40.0, 24.0],
        [0.0, 2.0, 31.0, 33.0, 45.0],
        [0.0, -3.0, 25.0, 26.0, 65.0],
        [0.0, -8.0, 19.5, 20.5, 85.0],
        [0.0, -11.0, 17.0, 18.0, 100.0],
    ];
    let body_col = |s: &Surf| {
        let belly = smoothstep(0.35, 0.85, -s.dir.y) * (1.0 - smoothstep(70.0, 95.0, s.p.z));
        fur(&s.p, 0.3 * s.p.z, belly)
    };
    let body = spline(&body_ctrl, 6);
    b.loft(&body, 64, (End::Flat, End::Pole(106.0)), &id, &body_col);
    let haunch_col = |s: &Surf| fur(&s.p, 0.28 * (s.p.z - 0.6 * s.p.y), 0.0);
    for side in [-1.0, 1.0] {
        let haunch = at(side * 23.0, 14.0, 21.0);
        b.ellipsoid([16.0, 27.0, 22.0], &haunch, &haunch_col);
    }
    // Head with ears, eyes, muzzle pads, chin and nose.
    let [hx, hy, hz] = CAT_HEAD_C;
    let head_col = |s: &Surf| {
        let chin = smoothstep(0.5, 0.9, -s.dir.y) * smoothstep(hz + 2.0, hz - 14.0, s.p.z);
        fur(&s.p, 0.45 * s.p.z + 0.2 * s.p.x.abs(), chin)
    };
    b.ellipsoid(CAT_HEAD_R, &at(hx, hy, hz), &head_col);
    let ear_col = |s: &Surf| {
        if s.dir.y < -0.35 && s.t < 0.8 {
            rgb(mix(EAR_PINK, FUR_DARK, 0.25 * s.t))
        } else {
            rgb(mix(FUR_DARK, [60.0, 38.0, 22.0], s.t))
        }
    };
    let ear_ctrl: [Sec; 4] = [
        [0.0, 0.0, 10.0, 5.5, 0.0],
        [0.0, 0.0, 8.5, 4.6, 7.0],
        [0.0, 0.0, 6.0, 3.3, 13.0],
        [0.0, 0.0, 3.0, 1.7, 19.0],
    ];
    let ear = spline(&ear_ctrl, 3);
    let pad_col = |s: &Surf| fur(&s.p, 0.0, 0.9);
    for side in [-1.0, 1.0] {
        let pos = Vector3::new(side * 15.0, hy + 2.0, hz + 18.0);
        let iso = Isometry3::new(pos, Vector3::y() * (side * 22f64.to_radians()));
        b.loft(&ear, 24, (End::Flat, End::Pole(24.0)), &iso, &ear_col);
        let pos = Vector3::new(side * 11.5, hy - 23.5, hz + 6.0);
        let eye = Isometry3::new(pos, Vector3::z() * (side * 25f64.to_radians()));
        let eye_col = move |s: &Surf| {
            let l = eye.inverse() * s.p;
            if l.y > -1.0 {
                rgb([40.0, 30.0, 20.0])
            } else if l.x.abs() < 1.1 {
                rgb(PUPIL)
            } else {
                rgb(mix(IRIS, IRIS_RIM, smoothstep(1.0, 4.5, l.x.abs())))
            }
        };
        b.mat = MaterialKind::Plastic;
        b.ellipsoid([5.5, 3.2, 4.2], &eye, &eye_col);
        b.mat = MaterialKind::Matte;
        let pad = at(side * 6.0, hy - 24.5, hz - 8.0);
        b.ellipsoid([8.0, 6.0, 6.5], &pad, &pad_col);
    }
    let cream = |s: &Surf| fur(&s.p, 0.0, 0.85);
    b.ellipsoid([9.0, 7.0, 5.0], &at(hx, hy - 21.0, hz - 15.0), &cream);
    b.mat = MaterialKind::Plastic;
    let nose = at(hx, hy - 30.0, hz - 2.5);
    b.ellipsoid([4.5, 3.0, 3.0], &nose, &|_| rgb(NOSE_PINK));
    b.mat = MaterialKind::Matte;
    // Front legs with white paws, back paws peeking out under the haunches.
    let leg_col = |s: &Surf| fur(&s.p, 0.5 * s.p.z, 1.0 - smoothstep(8.0, 22.0, s.p.z));
    for side in [-1.0, 1.0] {
        let x = side * CAT_LEG_X;
        let leg_ctrl: [Sec; 4] = [
            [x, -30.0, 8.5, 9.5, 3.0],
            [x, -29.0, 8.5, 9.5, 20.0],
            [x, -26.0, 9.0, 10.0, 45.0],
            [x, -20.0, 10.0, 11.0, 68.0],
        ];
        let leg = spline(&leg_ctrl, 5);
        b.loft(&leg, 32, (End::Pole(1.0), End::Pole(76.0)), &id, &leg_col);
        b.ellipsoid([9.5, 12.0, 6.5], &at(x, -35.0, 6.5), &cream);
        b.ellipsoid([8.0, 12.0, 5.0], &at(side * 27.0, -12.0, 5.0), &cream);
    }
    // Tail: from the back, around the right flank, ending at the right front paw.
    let tail_x = [0.0, 20.0, 40.0, 47.0, 41.0, 27.0];
    let tail_y = [36.0, 45.0, 29.0, 3.0, -22.0, -40.0];
    let tail_ctrl: Vec<[f64; 2]> = tail_x
        .into_iter()
        .zip(tail_y)
        .map(|(x, y)| [x, y])
        .collect();
    let pts = spline(&tail_ctrl, 10);
    let rad = |t: f64| CAT_TAIL_R.0 + (CAT_TAIL_R.1 - CAT_TAIL_R.0) * t;
    let last = (pts.len() - 1) as f64;
    let path: Vec<Point3<f64>> = pts
        .iter()
        .enumerate()
        .map(|(i, q)| Point3::new(q[0], q[1], rad(i as f64 / last)))
        .collect();
    let tail_col = |s: &Surf| {
        let tip = smoothstep(0.85, 0.97, s.t);
        let c = fur(&s.p, s.t * TAU * 7.0, 0.0);
        rgb(mix(c.map(f64::from), FUR_DARK, 0.8 * tip))
    };
    b.tube(&path, &rad, &tail_col);
    b.object("cat", 6, CAT_DIAMETER, false)
}

// ---------------------------------------------------------------------------------------
// Glue bottle (id 11)
// ---------------------------------------------------------------------------------------

/// Target diameter of the glue bottle, mm.
const GLUE_DIAMETER: f64 = 176.0;
/// Vertices per ring (a multiple of 8, for the cap ribs and the 180° label period).
const GLUE_SEGS: usize = 96;
/// Semi-axes of the flattened body cross-section, mm.
const GLUE_RX: f64 = 34.0;
const GLUE_RY: f64 = 19.0;
/// Radius of the rounded bottom edge, mm.
const GLUE_FOOT_R: f64 = 5.0;
/// Top of the straight wall, of the shoulders and of the neck; neck radius, mm.
const GLUE_WALL_TOP: f64 = 108.0;
const GLUE_SHOULDER_TOP: f64 = 128.0;
const GLUE_NECK_TOP: f64 = 136.0;
const GLUE_NECK_R: f64 = 11.0;
/// Cap skirt radius, mm.
const GLUE_CAP_R: f64 = 14.5;
/// Label band, mm.
const GLUE_LABEL: (f64, f64) = (22.0, 94.0);

const GLUE_WHITE: [f64; 3] = [238.0, 236.0, 226.0];
const GLUE_YELLOW: [f64; 3] = [250.0, 204.0, 36.0];
const GLUE_BLUE: [f64; 3] = [28.0, 58.0, 150.0];
const GLUE_RED: [f64; 3] = [212.0, 40.0, 36.0];
const GLUE_ORANGE: [f64; 3] = [236.0, 118.0, 24.0];

/// The label pattern; depends on the height and on the angle only modulo 180°.
fn glue_label(z: f64, j: usize, segs: usize) -> [u8; 3] {
    let half = (segs / 2).max(1);
    let u = (j % half) as f64 / half as f64;
    let (z0, z1) = GLUE_LABEL;
    if z < z0 || z > z1 {
        return rgb(GLUE_WHITE);
    }
    if z < z0 + 3.0 || z > z1 - 3.0 {
        return rgb(GLUE_BLUE);
    }
    let wave = z0 + 20.0 + 6.0 * (TAU * 2.0 * u).sin();
    if (z - wave).abs() < 4.0 {
        return rgb(GLUE_RED);
    }
    // "Lettering": groups of blocks in the upper part of the label, and a red rule.
    let col = (u * 30.0) as usize;
    let row = z - (z1 - 24.0);
    if (0.0..10.0).contains(&row) && col % 5 != 4 && (col / 5) % 3 != 2 {
        return rgb(GLUE_BLUE);
    }
    if (z - (z1 - 8.0)).abs() < 1.2 && u > 0.1 && u < 0.9 {
        return rgb(GLUE_RED);
    }
    rgb(GLUE_YELLOW)
}

/// A flat white glue bottle with a yellow label and an orange nozzle cap, 176 mm in
/// diameter, exactly symmetric (shape and colour) under a 180° turn about z.
pub fn glue() -> ProceduralObject {
    let mut b = Builder::new(MaterialKind::Plastic);
    let id = Iso::identity();
    let ell = |s: f64, z: f64| -> Sec { [0.0, 0.0, GLUE_RX - s, GLUE_RY - s, z] };
    let mut secs: Vec<Sec> = (0..=4)
        .map(|i| {
            let (s, c) = (FRAC_PI_2 * i as f64 / 4.0).sin_cos();
            ell(GLUE_FOOT_R * (1.0 - s), GLUE_FOOT_R * (1.0 - c))
        })
        .collect();
    let wall = GLUE_WALL_TOP - GLUE_FOOT_R;
    let n_wall = (wall / 2.5).ceil() as usize;
    secs.extend((1..=n_wall).map(|i| ell(0.0, GLUE_FOOT_R + wall * i as f64 / n_wall as f64)));
    let n_sh = 12;
    secs.extend((1..=n_sh).map(|i| {
        let u = i as f64 / n_sh as f64;
        let w = 0.5 * (1.0 + (PI * u).cos());
        let z = GLUE_WALL_TOP + (GLUE_SHOULDER_TOP - GLUE_WALL_TOP) * u;
        let r = |big: f64| GLUE_NECK_R + (big - GLUE_NECK_R) * w;
        [0.0, 0.0, r(GLUE_RX), r(GLUE_RY), z]
    }));
    secs.push(circ(GLUE_NECK_R, GLUE_NECK_TOP));
    let body_col = |s: &Surf| glue_label(s.p.z, s.j, s.segs);
    b.loft(&secs, GLUE_SEGS, (End::Flat, End::Flat), &id, &body_col);
    // Cap: ribbed skirt over the neck, shoulder, conical nozzle with a rounded tip.
    let z0 = GLUE_NECK_TOP - 10.0;
    let cap = [
        circ(GLUE_CAP_R, z0),
        circ(GLUE_CAP_R, z0 + 8.0),
        circ(GLUE_CAP_R, z0 + 16.0),
        circ(GLUE_CAP_R, z0 + 24.0),
        circ(GLUE_CAP_R - 1.5, z0 + 27.0),
        circ(8.5, z0 + 29.0),
        circ(7.5, z0 + 34.0),
        circ(5.0, z0 + 43.0),
        circ(2.8, z0 + 52.0),
    ];
    let cap_col = |s: &Surf| {
        let rib = if s.p.z < z0 + 25.0 && s.j % 4 < 2 {
            0.86
        } else {
            1.0
        };
        let tip = smoothstep(z0 + 44.0, z0 + 54.0, s.p.z);
        rgb(mix(GLUE_ORANGE, GLUE_RED, tip).map(|x| x * rib))
    };
    b.loft(
        &cap,
        GLUE_SEGS,
        (End::Flat, End::Pole(z0 + 54.0)),
        &id,
        &cap_col,
    );
    b.object("glue", 11, GLUE_DIAMETER, true)
}

// ---------------------------------------------------------------------------------------
// Valves (ids 16, 17)
// ---------------------------------------------------------------------------------------

const STEEL: [f64; 3] = [160.0, 164.0, 170.0];
const STEEL_BRIGHT: [f64; 3] = [205.0, 206.0, 210.0];
const STEEL_DARK: [f64; 3] = [98.0, 100.0, 106.0];
const ZINC: [f64; 3] = [178.0, 180.0, 172.0];
const CAST_IRON: [f64; 3] = [84.0, 87.0, 92.0];
const BORE_DARK: [f64; 3] = [40.0, 40.0, 43.0];
const GRIP_RED: [f64; 3] = [204.0, 34.0, 30.0];
const WHEEL_RED: [f64; 3] = [176.0, 30.0, 26.0];
const ALUMINIUM: [f64; 3] = [200.0, 200.0, 194.0];
const INK: [f64; 3] = [30.0, 30.0, 32.0];

/// A pipe flange, local z along the pipe and outwards: a disc of radius `r` from local
/// z0 to z1 with a recessed dark bore, and hex bolt heads and nuts on a bolt circle.
struct Flange {
    r: f64,
    z0: f64,
    z1: f64,
    bore: f64,
    bolt_circle: f64,
    bolts: usize,
    bolt_r: f64,
}

impl Flange {
    const fn new(r: f64, z: (f64, f64), bore: f64, circle: f64, bolts: usize, bolt_r: f64) -> Self {
        Flange {
            r,
            z0: z.0,
            z1: z.1,
            bore,
            bolt_circle: circle,
            bolts,
            bolt_r,
        }
    }

    fn build(&self, b: &mut Builder, frame: &Iso, base: [f64; 3]) {
        let (r, z0, z1, q) = (self.r, self.z0, self.z1, self.bore);
        let depth = 0.5 * (z1 - z0);
        // Rim, outer face (crease), annulus to the bore (crease), bore wall, recess floor.
        let secs = [
            circ(r, z0),
            circ(r, z1),
            circ(r, z1),
            circ(0.5 * (r + q), z1),
            circ(q, z1),
            circ(q, z1),
            circ(q, z1 - depth),
        ];
        let frame_inv = frame.inverse();
        let col = move |s: &Surf| {
            let l = frame_inv * s.p;
            if l.x.hypot(l.y) < q + 0.5 && l.z > z1 - depth - 0.5 {
                rgb(BORE_DARK)
            } else {
                metal(base, &s.p)
            }
        };
        b.loft(&secs, 64, (End::Flat, End::Flat), frame, &col);
        let bolt_col = |s: &Surf| metal(STEEL_DARK, &s.p);
        let (h, br) = (0.55 * self.bolt_r, self.bolt_r);
        for i in 0..self.bolts {
            let a = TAU * (i as f64 + 0.5) / self.bolts as f64;
            let pos = Vector3::new(self.bolt_circle * a.cos(), self.bolt_circle * a.sin(), 0.0);
            let iso = frame * Isometry3::new(pos, Vector3::z() * a);
            b.prism(br, (z1, z1 + h), 6, &iso, &bolt_col);
            b.prism(br, (z0 - h, z0), 6, &iso, &bolt_col);
            b.cyl(0.55 * br, (z0 - 1.9 * h, z0 - h), &iso, &bolt_col);
        }
    }
}

/// Target diameter of the ball valve, mm.
const BALL_VALVE_DIAMETER: f64 = 175.0;
/// Ball housing semi-axes and pipe radius, mm (construction frame).
const BV_HOUSING: [f64; 3] = [36.0, 34.0, 34.0];
const BV_PIPE_R: f64 = 22.0;
const BV_FLANGE: Flange = Flange::new(44.0, (58.0, 70.0), 16.0, 34.0, 4, 5.5);
/// Lever bar: x extent, half-width, bottom and thickness; grip x extent, mm.
const BV_LEVER_X: (f64, f64) = (-12.0, 110.0);
const BV_LEVER_HALF_W: f64 = 9.0;
const BV_LEVER_Z: f64 = 66.0;
const BV_LEVER_T: f64 = 6.0;
const BV_GRIP_X: (f64, f64) = (50.0, 120.0);

/// A flanged ball valve, 175 mm in diameter: a pipe body along x with a spherical ball
/// housing, hex union collars, four-bolt flanges, a stem with packing nut, a cast
/// flow-direction arrow on the +y side, and a flat lever along +x with a red grip.
pub fn ball_valve() -> ProceduralObject {
    let mut b = Builder::new(MaterialKind::Metal);
    let id = Iso::identity();
    let steel = |s: &Surf| metal(STEEL, &s.p);
    let bright = |s: &Surf| metal(STEEL_BRIGHT, &s.p);
    b.ellipsoid(BV_HOUSING, &id, &steel);
    let half = BV_FLANGE.z0 + 4.0;
    b.cyl(BV_PIPE_R, (-half, half), &along_x(1.0, 0.0), &steel);
    for sign in [-1.0, 1.0] {
        let frame = along_x(sign, 0.0);
        BV_FLANGE.build(&mut b, &frame, STEEL);
        b.prism(BV_PIPE_R + 3.0, (36.0, 42.0), 6, &frame, &steel);
    }
    // Flow arrow (+x) on a cast boss on the +y side of the housing.
    let arrow = |s: &Surf| {
        let (x, z) = (s.p.x, s.p.z);
        let shaft = (-12.0..6.0).contains(&x) && z.abs() < 1.6;
        let head = (6.0..14.0).contains(&x) && z.abs() < 0.7 * (14.0 - x);
        if s.dir.y > 0.9 && (shaft || head) {
            metal(STEEL_DARK, &s.p)
        } else {
            metal(STEEL, &s.p)
        }
    };
    let boss = at(0.0, BV_HOUSING[1] - 2.5, 0.0);
    b.cuboid([34.0, 8.0, 14.0], &boss, 16, &arrow);
    // Bonnet neck, packing nut, stem, lever and its nut.
    b.cyl(15.0, (20.0, 48.0), &id, &steel);
    b.prism(14.0, (48.0, 56.0), 6, &id, &bright);
    b.cyl(6.0, (56.0, BV_LEVER_Z + 1.0), &id, &bright);
    let (x0, x1) = BV_LEVER_X;
    let lever = at(0.5 * (x0 + x1), 0.0, BV_LEVER_Z + 0.5 * BV_LEVER_T);
    let size = [x1 - x0, 2.0 * BV_LEVER_HALF_W, BV_LEVER_T];
    b.cuboid(size, &lever, 10, &|s: &Surf| metal(ZINC, &s.p));
    let top = BV_LEVER_Z + BV_LEVER_T;
    b.prism(8.0, (top, top + 6.0), 6, &id, &bright);
    // Grip: a rounded elliptic sleeve over the outer end of the lever.
    let (g0, g1) = BV_GRIP_X;
    let (gv, gw, len) = (BV_LEVER_T * 0.5 + 4.5, BV_LEVER_HALF_W + 3.0, g1 - g0);
    let grip: Vec<Sec> = [(0.6, 2.0), (0.88, 4.5), (1.0, 9.0)]
        .into_iter()
        .chain([(1.0, len - 9.0), (0.88, len - 4.5), (0.6, len - 2.0)])
        .map(|(s, z)| [0.0, 0.0, gv * s, gw * s, g0 + z])
        .collect();
    let grip_col = |s: &Surf| {
        let ridged = s.p.x > g0 + 10.0 && s.p.x < g0 + 30.0 && (s.p.x as i64) % 4 < 2;
        let shade = if ridged { 0.85 } else { 1.0 };
        rgb(GRIP_RED.map(|x| x * shade * (1.0 + 0.02 * noise(s.p.coords / 3.0))))
    };
    let grip_frame = along_x(1.0, BV_LEVER_Z + 0.5 * BV_LEVER_T);
    b.mat = MaterialKind::Plastic;
    let ends = (End::Pole(g0), End::Pole(g1));
    b.loft(&grip, 32, ends, &grip_frame, &grip_col);
    b.object("ballvalve", 16, BALL_VALVE_DIAMETER, false)
}

/// Target diameter of the globe valve, mm.
const GLOBE_VALVE_DIAMETER: f64 = 200.0;
/// Globe body semi-axes and pipe radius, mm (construction frame).
const GV_BODY: [f64; 3] = [42.0, 38.0, 40.0];
const GV_PIPE_R: f64 = 20.0;
const GV_FLANGE: Flange = Flange::new(48.0, (68.0, 80.0), 17.0, 38.0, 4, 5.5);
/// Handwheel rim radius, rim tube radius, height and spoke angles.
const GV_WHEEL_R: f64 = 52.0;
const GV_WHEEL_TUBE: f64 = 5.5;
const GV_WHEEL_Z: f64 = 128.0;
const GV_SPOKES_DEG: [f64; 3] = [15.0, 135.0, 255.0];
/// Top of the bonnet and of the stem, mm.
const GV_BONNET_TOP: f64 = 86.0;
const GV_STEM_TOP: f64 = 141.0;

/// A flanged globe valve, 200 mm in diameter: a cast globe body, flanged inlet and
/// outlet along x, a bolted bonnet, a stem and a red three-spoke handwheel; a nameplate
/// on the +y side and a drain plug low on the −y side break every symmetry.
pub fn globe_valve() -> ProceduralObject {
    let mut b = Builder::new(MaterialKind::Metal);
    let id = Iso::identity();
    let cast = |s: &Surf| metal(CAST_IRON, &s.p);
    let bright = |s: &Surf| metal(STEEL_BRIGHT, &s.p);
    let dark = |s: &Surf| metal(STEEL_DARK, &s.p);
    b.ellipsoid(GV_BODY, &id, &cast);
    let half = GV_FLANGE.z0 + 4.0;
    b.cyl(GV_PIPE_R, (-half, half), &along_x(1.0, 0.0), &cast);
    for sign in [-1.0, 1.0] {
        GV_FLANGE.build(&mut b, &along_x(sign, 0.0), CAST_IRON);
    }
    // Bonnet: flange with gland bolts, tapering neck, packing nut, stem.
    let bonnet = [
        circ(33.0, 30.0),
        circ(33.0, 40.0),
        circ(33.0, 40.0),
        circ(24.0, 40.0),
        circ(24.0, 40.0),
        circ(22.0, 55.0),
        circ(17.0, 75.0),
        circ(15.0, GV_BONNET_TOP),
    ];
    b.loft(&bonnet, 56, (End::Flat, End::Flat), &id, &cast);
    for i in 0..4 {
        let a = TAU * (i as f64 + 0.5) / 4.0;
        let pos = Vector3::new(28.0 * a.cos(), 28.0 * a.sin(), 0.0);
        let iso = Isometry3::new(pos, Vector3::z() * a);
        b.prism(4.0, (40.0, 45.0), 6, &iso, &dark);
    }
    b.prism(14.0, (GV_BONNET_TOP, GV_BONNET_TOP + 10.0), 6, &id, &bright);
    b.cyl(6.0, (GV_BONNET_TOP + 10.0, GV_STEM_TOP - 6.0), &id, &bright);
    b.prism(8.0, (GV_STEM_TOP - 6.0, GV_STEM_TOP), 6, &id, &bright);
    // Handwheel: rim, hub and spokes, painted red.
    let paint = |s: &Surf| rgb(WHEEL_RED.map(|x| x * (1.0 + 0.04 * noise(s.p.coords / 4.0))));
    b.mat = MaterialKind::Plastic;
    b.torus(GV_WHEEL_R, GV_WHEEL_TUBE, &at(0.0, 0.0, GV_WHEEL_Z), &paint);
    b.cyl(11.0, (GV_WHEEL_Z - 6.0, GV_WHEEL_Z + 6.0), &id, &paint);
    let hub = Point3::new(0.0, 0.0, GV_WHEEL_Z);
    for deg in GV_SPOKES_DEG {
        let d = Vector3::new(deg.to_radians().cos(), deg.to_radians().sin(), 0.0);
        let (frame, len) = frame_between(hub + d * 8.0, hub + d * (GV_WHEEL_R - 2.0));
        b.cyl(3.5, (0.0, len), &frame, &paint);
    }
    b.mat = MaterialKind::Metal;
    // Nameplate with engraved lines, on a cast pad on the +y side, off-centre to +x.
    let (px, pz) = (10.0, 2.0);
    let [ax, ay, az] = GV_BODY;
    let inside = 1.0 - (px / ax).powi(2) - (pz / az).powi(2);
    let surf_y = ay * inside.max(0.0).sqrt();
    let plate_col = move |s: &Surf| {
        let (u, w) = (s.p.x - px, s.p.z - pz);
        let text = s.dir.y > 0.9
            && u.abs() < 12.0
            && [-5.0, -1.0, 3.0].iter().any(|&r| (w - r).abs() < 0.8)
            && (u + 20.0) as i64 % 5 != 0;
        if text {
            rgb(INK)
        } else {
            metal(ALUMINIUM, &s.p)
        }
    };
    let plate = at(px, surf_y - 4.0, pz);
    b.cuboid([30.0, 12.0, 18.0], &plate, 16, &plate_col);
    // Drain plug: a boss and a hex plug low on the −y side.
    let d = Vector3::new(-0.35, -0.8, -0.45).normalize();
    let p = Point3::from(d / d.component_div(&Vector3::from(GV_BODY)).norm());
    let radii_sq = Vector3::new(ax * ax, ay * ay, az * az);
    let n = p.coords.component_div(&radii_sq).normalize();
    let (boss, _) = frame_between(p, p + n);
    b.cyl(9.0, (-6.0, 4.0), &boss, &cast);
    b.prism(7.5, (4.0, 10.0), 6, &boss, &dark);
    b.object("globevalve", 17, GLOBE_VALVE_DIAMETER, false)
}

// ---------------------------------------------------------------------------------------
// Distractor primitives
// ---------------------------------------------------------------------------------------

/// Face subdivisions of a box primitive.
const PRIM_BOX_SUBDIV: usize = 4;
/// Fewest vertices around a ring of a primitive (more for large radii).
const PRIM_MIN_SEGS: usize = 48;

fn primitive() -> Builder {
    let mut b = Builder::new(MaterialKind::Matte);
    b.min_segs = PRIM_MIN_SEGS;
    b
}

/// A box of edge lengths `size` (all positive), centred at the origin, one colour.
pub fn box_mesh(size: [f64; 3], color: [u8; 3]) -> Mesh {
    let mut b = primitive();
    b.cuboid(size, &Iso::identity(), PRIM_BOX_SUBDIV, &move |_| color);
    b.finish(None).0
}

/// A closed cylinder of positive `radius` and `height` along z, centred at the origin.
pub fn cylinder_mesh(radius: f64, height: f64, color: [u8; 3]) -> Mesh {
    let mut b = primitive();
    b.cyl(
        radius,
        (-0.5 * height, 0.5 * height),
        &Iso::identity(),
        &move |_| color,
    );
    b.finish(None).0
}

/// A sphere of positive `radius` centred at the origin.
pub fn sphere_mesh(radius: f64, color: [u8; 3]) -> Mesh {
    let mut b = primitive();
    b.ellipsoid([radius; 3], &Iso::identity(), &move |_| color);
    b.finish(None).0
}

/// A torus around z with ring radius `major` and tube radius `minor` (0 < minor < major),
/// centred at the origin.
pub fn torus_mesh(major: f64, minor: f64, color: [u8; 3]) -> Mesh {
    let mut b = primitive();
    b.torus(major, minor, &Iso::identity(), &move |_| color);
    b.finish(None).0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all_objects() -> Vec<ProceduralObject> {
        NAMES.iter().map(|n| by_name(n).unwrap()).collect()
    }

    /// Each primitive with its analytic volume.
    fn primitives() -> Vec<(Mesh, f64)> {
        let (c, pi) = ([90, 90, 0], PI);
        vec![
            (box_mesh([40.0, 25.0, 60.0], c), 40.0 * 25.0 * 60.0),
            (cylinder_mesh(20.0, 50.0, c), pi * 400.0 * 50.0),
            (sphere_mesh(30.0, c), 4.0 / 3.0 * pi * 27_000.0),
            (torus_mesh(40.0, 10.0, c), 2.0 * pi * pi * 40.0 * 100.0),
        ]
    }

    fn check_mesh(name: &str, m: &Mesh) {
        let n = m.vertices.len();
        assert_eq!(m.colors.as_ref().map(Vec::len), Some(n), "{name}: colours");
        let normals = m.normals.as_ref().unwrap();
        assert_eq!(normals.len(), n, "{name}: normals");
        assert!(
            normals.iter().all(|v| (v.norm() - 1.0).abs() < 1e-5),
            "{name}: normals"
        );
        assert!(
            m.vertices.iter().all(|v| v.iter().all(|x| x.is_finite())),
            "{name}: NaN"
        );
        let mut agree = 0usize;
        for f in &m.faces {
            assert!(
                f.iter().all(|&i| (i as usize) < n),
                "{name}: index out of range"
            );
            let [a, b, c] = f.map(|i| m.vertices[i as usize]);
            let cr = (b - a).cross(&(c - a));
            assert!(cr.norm() > 1e-9, "{name}: degenerate face {f:?}");
            let vn: Vector3<f64> = f.iter().map(|&i| normals[i as usize].cast::<f64>()).sum();
            agree += usize::from(cr.dot(&vn) > 0.0);
        }
        assert!(
            agree as f64 > 0.99 * m.faces.len() as f64,
            "{name}: normals vs winding"
        );
        let c = m.aabb().unwrap().center();
        assert!(c.coords.norm() < 1e-9, "{name}: bbox centre {c:?}");
    }

    fn signed_volume(m: &Mesh) -> f64 {
        let det = |f: &[u32; 3]| {
            let [a, b, c] = f.map(|i| m.vertices[i as usize].coords);
            a.dot(&b.cross(&c)) / 6.0
        };
        m.faces.iter().map(det).sum()
    }

    fn brute_diameter(pts: &[Point3<f64>]) -> f64 {
        let mut best = 0.0f64;
        for (i, p) in pts.iter().enumerate() {
            for q in &pts[i + 1..] {
                best = best.max((p - q).norm_squared());
            }
        }
        best.sqrt()
    }

    /// Whether every vertex `v` has a vertex within `tol` of `map(v)` that `same` accepts.
    fn all_have_partners(
        pts: &[Point3<f64>],
        map: impl Fn(&Point3<f64>) -> Point3<f64>,
        tol: f64,
        same: impl Fn(usize, usize) -> bool,
    ) -> bool {
        let mut sorted: Vec<(f64, usize)> = pts.iter().map(|p| p.x).zip(0..).collect();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        pts.iter().enumerate().all(|(i, v)| {
            let q = map(v);
            let start = sorted.partition_point(|&(x, _)| x < q.x - tol);
            sorted[start..]
                .iter()
                .take_while(|&&(x, _)| x <= q.x + tol)
                .any(|&(_, k)| (pts[k] - q).norm() <= tol && same(i, k))
        })
    }

    #[test]
    fn objects_are_well_formed_and_deterministic() {
        for (o, name) in all_objects().iter().zip(NAMES) {
            assert_eq!(o.name, name);
            check_mesh(name, &o.mesh);
            let n = o.mesh.vertices.len();
            assert_eq!(o.materials.len(), n, "{name}: materials");
            assert!((4_000..=20_000).contains(&n), "{name}: {n} vertices");
            assert!(signed_volume(&o.mesh) > 0.0, "{name}: inside out");
            assert_eq!(by_name(name).unwrap(), *o, "{name}: not deterministic");
        }
        assert!(by_name("duck").is_none());
        let ids: Vec<u32> = all_objects().iter().map(|o| o.obj_id).collect();
        assert_eq!(ids, [6, 11, 16, 17]);
    }

    #[test]
    fn materials_and_orientation() {
        let has = |o: &ProceduralObject, m| o.materials.contains(&m);
        assert!(!has(&cat(), MaterialKind::Metal));
        assert!(glue().materials.iter().all(|m| *m == MaterialKind::Plastic));
        for o in all_objects() {
            // z is up: the topmost vertex is an ear tip of the cat, the nozzle tip of
            // the glue and the (metal) stem nut of a valve; all stand tall.
            let v = &o.mesh.vertices;
            let top = (0..v.len())
                .max_by(|&a, &b| v[a].z.total_cmp(&v[b].z))
                .unwrap();
            let ok = match o.name {
                "cat" => v[top].x.abs() > 8.0,
                "glue" => v[top].x.hypot(v[top].y) < 1e-6,
                _ => o.materials[top] == MaterialKind::Metal && has(&o, MaterialKind::Plastic),
            };
            assert!(ok, "{}: topmost vertex {:?}", o.name, v[top]);
            let size = o.mesh.aabb().unwrap().size();
            assert!(
                size.z > 0.5 * size.x.max(size.y),
                "{}: flat {size:?}",
                o.name
            );
        }
    }

    #[test]
    fn diameters() {
        let d = |o: ProceduralObject| brute_diameter(&o.mesh.vertices);
        assert!((d(cat()) / 155.0 - 1.0).abs() < 0.03);
        assert!((d(glue()) / 176.0 - 1.0).abs() < 0.03);
        assert!((150.0..=200.0).contains(&d(ball_valve())));
        assert!((180.0..=220.0).contains(&d(globe_valve())));
    }

    #[test]
    fn primitives_are_closed_outward_and_accurate() {
        for (k, (m, vol)) in primitives().into_iter().enumerate() {
            check_mesh(&format!("primitive {k}"), &m);
            assert_eq!(m, primitives()[k].0, "primitive {k}: not deterministic");
            let v = signed_volume(&m);
            let tol = if k == 0 { 1e-9 } else { 0.02 };
            assert!(
                (v / vol - 1.0).abs() < tol,
                "primitive {k}: volume {v} vs {vol}"
            );
        }
    }

    #[test]
    fn glue_is_symmetric_under_half_turn() {
        let g = glue();
        assert!(g.symmetric_180_z);
        let cols = g.mesh.colors.as_ref().unwrap();
        let half_turn = |v: &Point3<f64>| Point3::new(-v.x, -v.y, v.z);
        assert!(all_have_partners(
            &g.mesh.vertices,
            half_turn,
            1e-9,
            |i, k| cols[i] == cols[k]
        ));
    }

    #[test]
    fn cat_and_valves_are_not_symmetric() {
        // Half turn about z, mirror in x, mirror in y, as sign flips of (x, y).
        let maps = [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0)];
        for o in [cat(), ball_valve(), globe_valve()] {
            assert!(!o.symmetric_180_z);
            for (k, &(sx, sy)) in maps.iter().enumerate() {
                let map = |v: &Point3<f64>| Point3::new(sx * v.x, sy * v.y, v.z);
                let sym = all_have_partners(&o.mesh.vertices, map, 1.0, |_, _| true);
                assert!(!sym, "{} symmetric under map {k}", o.name);
            }
        }
    }

    #[test]
    fn cat_has_a_rich_texture() {
        let cols = cat().mesh.colors.unwrap();
        let mut distinct = cols.clone();
        distinct.sort_unstable();
        distinct.dedup();
        assert!(distinct.len() >= 20, "{} colours", distinct.len());
        let lum: Vec<f64> = cols
            .iter()
            .map(|c| 0.299 * c[0] as f64 + 0.587 * c[1] as f64 + 0.114 * c[2] as f64)
            .collect();
        let mean = lum.iter().sum::<f64>() / lum.len() as f64;
        let var = lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lum.len() as f64;
        assert!(var.sqrt() > 20.0, "luminance sd {}", var.sqrt());
    }

    #[test]
    fn noise_and_spline_behave() {
        let n = (0..500).map(|i| noise(Vector3::new(i as f64 * 0.37, i as f64 * -0.11, 3.3)));
        assert!(n.clone().all(|x| (-1.0..=1.0).contains(&x)));
        assert!(n.clone().fold(f64::MIN, f64::max) - n.fold(f64::MAX, f64::min) > 0.5);
        // Catmull-Rom reproduces a straight line away from the clamped ends.
        let s = spline(&[[0.0], [1.0], [2.0], [3.0]], 4);
        assert_eq!(s.len(), 13);
        assert!((s[6][0] - 1.5).abs() < 1e-12 && s[0][0] == 0.0 && s[12][0] == 3.0);
    }
}
