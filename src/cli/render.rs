//! `ra6d render`: ground-truth and estimated poses drawn over frames, with the attention
//! map (or the depth) beside them.

use super::{Status, Ui};
use ra6d::dataset::bop::{self, GtEntry};
use ra6d::dataset::results::{self, Estimate, RotationCheck};
use ra6d::dataset::{Condition, Dataset, FrameRef};
use ra6d::geometry::Mesh;
use ra6d::image::RgbImage;
use ra6d::io::{exr, mesh as mesh_io, png};
use ra6d::metrics::eval::ObjectModel;
use ra6d::metrics::Metric;
use ra6d::report::annotate;
use ra6d::report::render::{self as draw, PoseOverlay, Style, Verdict};
use ra6d::report::sheet;
use ra6d::Error;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Draw ground-truth and estimated poses over frames of a split, one PNG per frame.
///
/// Each PNG (<out>/<scene_id:06>_<im_id:06>.png) shows the RGB with, for every GT
/// instance, the GT pose in green and the highest-scoring estimate of that object in
/// magenta: the projected 3-D bounding box of the model, the outline of the projected
/// mesh, and the model's x/y/z axes (red/green/blue, half the smallest box side long).
/// A legend names the colours; each instance is labelled with its object's name and
/// its ADD(-S) error (mm and share of the diameter, as `eval` scores it on all model
/// vertices), correct or wrong at --threshold × diameter, or "no estimate". Beside it:
/// the attention map (aerosol/attention/<im>.exr, 0–1) as a heat map when it exists,
/// else the frame's depth (near = bright, no reading = black), with its colour bar.
///
/// The RGB is that of the condition the predictions are for: --condition, else the
/// `condition` of the predictions' sidecar (<file>.json), else aerosol. Frames without
/// an estimate are drawn with the GT only. The path of every written file is printed on
/// stdout.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The dataset folder.
    #[arg(long, default_value = ".")]
    dataset: PathBuf,
    /// The split.
    #[arg(long, default_value = "test")]
    split: String,
    /// A BOP results CSV (scene_id,im_id,obj_id,score,R,t,time).
    #[arg(long, value_name = "FILE")]
    predictions: PathBuf,
    /// Image ids to draw in every scene: `all`, a list `0,5,10`, ranges `0-9`, or a mix;
    /// default the first frame of each scene.
    #[arg(long = "im-ids", alias = "frames", value_name = "SPEC", value_parser = parse_frames)]
    frames: Option<FrameSpec>,
    /// Objects to draw, by name or id (cat,glue,16); default all.
    #[arg(long, value_name = "LIST")]
    objects: Option<String>,
    /// Output folder (created when missing).
    #[arg(long, default_value = "render")]
    out: PathBuf,
    /// Whose RGB and depth to draw on; default the predictions' sidecar `condition`,
    /// else aerosol.
    #[arg(long, value_enum)]
    condition: Option<ConditionArg>,
    /// Downscale factor of the written image.
    #[arg(long, default_value_t = 1, value_parser = super::range::at_least_u32(1))]
    scale: u32,
    /// An estimate is labelled correct when its ADD(-S) error is below this fraction of
    /// the object's diameter (as `eval --threshold`).
    #[arg(long, default_value_t = 0.1, value_parser = super::range::positive)]
    threshold: f64,
    /// Draw the poses only: no legend, labels or colour bar.
    #[arg(long)]
    plain: bool,
    /// Replace rotations that are not orthonormal, estimated or ground truth, by the
    /// nearest rotation (with a warning) instead of refusing the file.
    #[arg(long)]
    fix_rotations: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ConditionArg {
    Aerosol,
    Clean,
}

impl From<ConditionArg> for Condition {
    fn from(c: ConditionArg) -> Self {
        match c {
            ConditionArg::Aerosol => Condition::Aerosol,
            ConditionArg::Clean => Condition::Clean,
        }
    }
}

/// Which image ids `--im-ids` selects.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FrameSpec {
    /// Every frame.
    All,
    /// Inclusive ranges of image ids (a single id is a range of one).
    Ids(Vec<(u32, u32)>),
}

fn parse_frames(s: &str) -> Result<FrameSpec, String> {
    let s = s.trim();
    if s.eq_ignore_ascii_case("all") {
        return Ok(FrameSpec::All);
    }
    if s.starts_with('-') {
        return Err(format!(
            "expected image ids ≥ 0 (`all`, a list `0,5,10`, ranges `0-9`), got {s}"
        ));
    }
    let num = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| format!("expected an image id, got \"{}\"", t.trim()))
    };
    let mut out = Vec::new();
    for item in s.split(',').map(str::trim) {
        if item.is_empty() {
            return Err("expected `all`, ids (0,5,10) or ranges (0-9)".into());
        }
        let range = match item.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (num(a)?, num(b)?);
                if a > b {
                    return Err(format!(
                        "range {item}: the first id is larger than the last"
                    ));
                }
                (a, b)
            }
            None => {
                let n = num(item)?;
                (n, n)
            }
        };
        out.push(range);
    }
    Ok(FrameSpec::Ids(out))
}

/// The frames `spec` selects from `all` (split order) that show one of `objects` (all
/// frames when `None`); an id or range that matches no frame of the split is an error.
fn select_frames(
    all: &[FrameRef],
    spec: Option<&FrameSpec>,
    objects: Option<&[u32]>,
    split_dir: &Path,
    split: &str,
) -> anyhow::Result<Vec<FrameRef>> {
    let shows = |f: &FrameRef| objects.is_none_or(|o| f.objects.iter().any(|id| o.contains(id)));
    match spec {
        None => {
            let mut seen = BTreeSet::new();
            Ok(all
                .iter()
                .filter(|f| shows(f) && seen.insert(f.scene.id))
                .cloned()
                .collect())
        }
        Some(FrameSpec::All) => Ok(all.iter().filter(|f| shows(f)).cloned().collect()),
        Some(FrameSpec::Ids(ranges)) => {
            for &(a, b) in ranges {
                if !all.iter().any(|f| (a..=b).contains(&f.im_id)) {
                    let what = if a == b {
                        format!("image id {a} is in no scene_camera.json")
                    } else {
                        format!("no image id of {a}-{b} is in a scene_camera.json")
                    };
                    return Err(Error::invalid(
                        split_dir,
                        "--im-ids",
                        format!("{what} of split {split}"),
                    )
                    .into());
                }
            }
            Ok(all
                .iter()
                .filter(|f| shows(f) && ranges.iter().any(|&(a, b)| (a..=b).contains(&f.im_id)))
                .cloned()
                .collect())
        }
    }
}

/// The condition to draw on: the flag, else the sidecar's, else aerosol.
fn choose_condition(args: &Args, ui: &Ui) -> anyhow::Result<(Condition, bool)> {
    let sidecar = results::Sidecar::read(&args.predictions)?
        .map(|m| m.condition.to_ascii_lowercase())
        .filter(|c| !c.is_empty());
    let from_sidecar = match sidecar.as_deref() {
        Some("aerosol") => Some(Condition::Aerosol),
        Some("clean") => Some(Condition::Clean),
        Some(other) => {
            ui.warn(format!(
                "{}: condition: expected \"aerosol\" or \"clean\", got \"{other}\"; ignored",
                results::sidecar_path(&args.predictions).display()
            ));
            None
        }
        None => None,
    };
    Ok(match (args.condition.map(Condition::from), from_sidecar) {
        (Some(c), side) => {
            if side.is_some_and(|s| s != c) {
                ui.warn(format!(
                    "drawing on {c} frames, but the predictions' sidecar says they are for {} frames",
                    side.unwrap_or(c)
                ));
            }
            (c, true)
        }
        (None, Some(c)) => (c, false),
        (None, None) => (Condition::Aerosol, false),
    })
}

/// What one frame needs, loaded before anything is written.
struct Inputs<'a> {
    gt: BTreeMap<u32, BTreeMap<u32, Vec<GtEntry>>>,
    estimates: BTreeMap<(u32, u32), Vec<&'a Estimate>>,
    meshes: BTreeMap<u32, Mesh>,
    /// Per object: name, diameter, metric and the points that score it.
    scorers: BTreeMap<u32, ObjectModel>,
    threshold: f64,
    plain: bool,
    objects: Option<Vec<u32>>,
    condition: Condition,
    explicit_condition: bool,
    scale: usize,
}

/// What was drawn on one frame.
#[derive(Default)]
struct Drawn {
    gt: usize,
    estimates: usize,
    attention: bool,
}

fn render_frame(inp: &Inputs<'_>, f: &FrameRef, ui: &Ui) -> anyhow::Result<(RgbImage, Drawn)> {
    let (scene, im) = (&f.scene, f.im_id);
    let mut cond = inp.condition;
    let have = scene.conditions();
    if !inp.explicit_condition && !have.contains(&cond) {
        if let Some(&c) = have.first() {
            ui.detail(format!(
                "scene {}: no {cond} frames; drawing on {c}",
                scene.id
            ));
            cond = c;
        }
    }
    let k = f.camera.intrinsics_of(&scene.camera_path(), im)?;
    let mut img = png::read_rgb(&scene.rgb_path(cond, im))?;
    let wanted = |obj: u32| inp.objects.as_ref().is_none_or(|o| o.contains(&obj));
    let gt: Vec<&GtEntry> = inp
        .gt
        .get(&scene.id)
        .and_then(|m| m.get(&im))
        .map_or(Vec::new(), |l| {
            l.iter().filter(|g| wanted(g.obj_id)).collect()
        });
    let ests: Vec<&Estimate> = inp.estimates.get(&(scene.id, im)).map_or(Vec::new(), |l| {
        l.iter().copied().filter(|e| wanted(e.obj_id)).collect()
    });
    // Without GT, draw the best estimate of each object named in the estimates.
    let drawn_objects: Vec<u32> = if gt.is_empty() {
        ests.iter()
            .map(|e| e.obj_id)
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect()
    } else {
        gt.iter().map(|g| g.obj_id).collect()
    };
    let best = draw::best_estimates(&drawn_objects, &ests);
    let mut overlays = Vec::new();
    for g in &gt {
        if let Some(mesh) = inp.meshes.get(&g.obj_id) {
            overlays.push(PoseOverlay {
                mesh,
                pose: g.pose(),
                color: draw::GT_COLOR,
            });
        }
    }
    let n_gt = overlays.len();
    // (anchor in full-resolution pixels, label lines) per drawn instance
    let mut labels: Vec<((f64, f64), annotate::Lines)> = Vec::new();
    let name = |obj: u32| {
        inp.scorers
            .get(&obj)
            .map_or_else(|| format!("object {obj}"), |m| m.name.clone())
    };
    if gt.is_empty() {
        for e in best.iter().flatten() {
            if let Some(a) = inp
                .meshes
                .get(&e.obj_id)
                .and_then(|m| draw::label_anchor(&k, &e.pose, m))
            {
                let v = Verdict::Unscored { score: e.score };
                labels.push((a, draw::verdict_lines(&name(e.obj_id), &v)));
            }
        }
    } else {
        for (g, e) in gt.iter().zip(&best) {
            let Some(mesh) = inp.meshes.get(&g.obj_id) else {
                continue;
            };
            let Some(a) = draw::label_anchor(&k, &g.pose(), mesh) else {
                continue;
            };
            let v = match (e, inp.scorers.get(&g.obj_id)) {
                (None, _) => Verdict::NoEstimate,
                (Some(e), Some(m)) => {
                    let error_mm = m.points.error(m.metric, &e.pose, &g.pose());
                    Verdict::Scored {
                        metric: match m.metric {
                            Metric::Add => "ADD",
                            Metric::Adds => "ADD-S",
                        },
                        error_mm,
                        diameter_mm: m.diameter,
                        correct: error_mm < inp.threshold * m.diameter,
                    }
                }
                (Some(e), None) => Verdict::Unscored { score: e.score },
            };
            labels.push((a, draw::verdict_lines(&name(g.obj_id), &v)));
        }
    }
    for e in best.iter().flatten() {
        if let Some(mesh) = inp.meshes.get(&e.obj_id) {
            overlays.push(PoseOverlay {
                mesh,
                pose: e.pose,
                color: draw::ESTIMATE_COLOR,
            });
        }
    }
    let drawn = Drawn {
        gt: n_gt,
        estimates: overlays.len() - n_gt,
        attention: scene.attention_path(im).exists(),
    };
    draw::draw_overlays(&mut img, &k, &overlays, &Style::default());

    let (panel, panel_path, range) = if drawn.attention {
        let p = scene.attention_path(im);
        let map = exr::read_float_map(&p)?;
        (sheet::map_to_rgb(&map, 0.0, 1.0), p, Some((0.0, 1.0)))
    } else {
        let p = scene.depth_path(cond, im);
        let (panel, range) = draw::depth_panel_ranged(&png::read_depth(&p, f.camera.depth_scale)?);
        (panel, p, range)
    };
    if panel.size() != img.size() {
        return Err(Error::invalid(
            &panel_path,
            "size",
            format!(
                "{} but the RGB {} is {}",
                panel.size(),
                scene.rgb_path(cond, im).display(),
                img.size()
            ),
        )
        .into());
    }
    let shrink = |i: RgbImage| {
        if inp.scale > 1 {
            ra6d::image::downscale(&i, inp.scale)
        } else {
            i
        }
    };
    for (_, lines) in &labels {
        let text: Vec<&str> = lines.iter().map(|l| l.0.as_str()).collect();
        ui.detail(format!(
            "scene {} image {im}: {}",
            scene.id,
            text.join(": ")
        ));
    }
    // text goes on after the downscale, so that it stays sharp at every --scale
    let (mut img, panel) = (shrink(img), shrink(panel));
    if inp.plain {
        return Ok((draw::side_by_side(&img, &panel), drawn));
    }
    let px = (img.height() as u32 / 30).clamp(11, 20);
    let s = inp.scale as f64;
    let legend = annotate::legend(
        &mut img,
        &[
            ("ground truth", draw::GT_COLOR),
            ("estimate (highest score)", draw::ESTIMATE_COLOR),
        ],
        px,
    );
    let h = img.height() as i64;
    let caption = format!("scene {}, image {im}, {cond} RGB", scene.id);
    let caption = annotate::label(&mut img, 0, h, &[(caption, [255, 255, 255])], px);
    // each label just above its instance's box, none covering another
    let above = i64::from(px) * 3;
    let items: Vec<_> = labels
        .into_iter()
        .map(|((u, v), lines)| (((u / s) as i64, (v / s) as i64 - above), lines))
        .collect();
    annotate::place_labels(&mut img, &items, px, &[legend, caption]);
    let bar = match (drawn.attention, range) {
        (true, _) => annotate::colour_bar(
            panel.height(),
            sheet::ramp,
            0.0,
            1.0,
            false,
            "attention",
            px,
        ),
        (false, Some((near, far))) => annotate::colour_bar(
            panel.height(),
            sheet::ramp,
            near,
            far,
            true,
            &format!("{cond} depth (mm)"),
            px,
        ),
        (false, None) => annotate::caption(80, panel.height(), "no depth", px),
    };
    let out = draw::side_by_side(&img, &annotate::beside(&panel, &bar));
    Ok((out, drawn))
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let ds = Dataset::open(&args.dataset)?;
    let objects = match &args.objects {
        Some(s) => Some(ds.resolve_objects(s)?),
        None => None,
    };
    // Read every input before writing anything.
    let rotations = if args.fix_rotations {
        RotationCheck::Repair
    } else {
        RotationCheck::Strict
    };
    let set = results::read_estimates(&args.predictions, rotations)?;
    for w in &set.warnings {
        ui.warn(w);
    }
    let (condition, explicit_condition) = choose_condition(&args, &ui)?;
    let all = ds.frames(&args.split, &[])?;
    let split_dir = args.dataset.join(&args.split);
    let frames = select_frames(
        &all,
        args.frames.as_ref(),
        objects.as_deref(),
        &split_dir,
        &args.split,
    )?;
    if frames.is_empty() {
        anyhow::bail!(
            "{}: no frames to draw in split {}{}",
            split_dir.display(),
            args.split,
            if objects.is_some() {
                " showing the --objects"
            } else {
                ""
            }
        );
    }

    let mut gt: BTreeMap<u32, BTreeMap<u32, Vec<GtEntry>>> = BTreeMap::new();
    for f in &frames {
        if let std::collections::btree_map::Entry::Vacant(slot) = gt.entry(f.scene.id) {
            let p = f.scene.gt_path();
            slot.insert(if p.exists() {
                let mut g = bop::read_scene_gt(&p)?;
                for w in bop::check_gt_rotations(&p, &mut g, rotations)? {
                    ui.warn(&w);
                }
                g
            } else {
                BTreeMap::new()
            });
        }
    }
    let selected: BTreeSet<(u32, u32)> = frames.iter().map(|f| (f.scene.id, f.im_id)).collect();
    let mut estimates: BTreeMap<(u32, u32), Vec<&Estimate>> = BTreeMap::new();
    let in_split: BTreeSet<(u32, u32)> = all.iter().map(|f| (f.scene.id, f.im_id)).collect();
    let mut elsewhere = 0usize;
    for e in &set.estimates {
        let key = (e.scene_id, e.im_id);
        if !in_split.contains(&key) {
            elsewhere += 1;
        }
        if selected.contains(&key) {
            estimates.entry(key).or_default().push(e);
        }
    }
    if elsewhere > 0 {
        ui.detail(format!(
            "{}: {elsewhere} estimate(s) for images not in split {} are not drawn",
            args.predictions.display(),
            args.split
        ));
    }
    let wanted = |obj: u32| objects.as_ref().is_none_or(|o| o.contains(&obj));
    let mut needed: BTreeSet<u32> = BTreeSet::new();
    for f in &frames {
        if let Some(list) = gt.get(&f.scene.id).and_then(|m| m.get(&f.im_id)) {
            needed.extend(list.iter().map(|g| g.obj_id).filter(|&o| wanted(o)));
        }
        if let Some(list) = estimates.get(&(f.scene.id, f.im_id)) {
            needed.extend(list.iter().map(|e| e.obj_id).filter(|&o| wanted(o)));
        }
    }
    let mut meshes = BTreeMap::new();
    let mut scorers = BTreeMap::new();
    for id in needed {
        if !ds.models.contains_key(&id) {
            ui.warn(format!(
                "object {id} is not in {}; not drawn",
                ds.models_info_path().display()
            ));
            continue;
        }
        let mesh = mesh_io::load_mesh(&ds.mesh_path(id))?;
        if let Some(m) = ObjectModel::of(&ds, id, mesh.vertices.clone(), false) {
            scorers.insert(id, m);
        }
        meshes.insert(id, mesh);
    }
    let inputs = Inputs {
        gt,
        estimates,
        meshes,
        scorers,
        threshold: args.threshold,
        plain: args.plain,
        objects,
        condition,
        explicit_condition,
        scale: args.scale as usize,
    };

    std::fs::create_dir_all(&args.out).map_err(|e| Error::io(&args.out, e))?;
    let (mut written, mut failed) = (0usize, 0usize);
    let (mut n_gt, mut n_est, mut n_att) = (0usize, 0usize, 0usize);
    for f in &frames {
        let path = args
            .out
            .join(format!("{:06}_{:06}.png", f.scene.id, f.im_id));
        let result = render_frame(&inputs, f, &ui)
            .and_then(|(img, d)| png::write_rgb(&path, &img).map(|_| d).map_err(Into::into));
        match result {
            Ok(d) => {
                if d.estimates == 0 {
                    ui.detail(format!(
                        "scene {} image {}: no estimate; GT only",
                        f.scene.id, f.im_id
                    ));
                }
                n_gt += d.gt;
                n_est += d.estimates;
                n_att += usize::from(d.attention);
                written += 1;
                super::print_stdout(&format!("{}\n", path.display()))?;
            }
            Err(e) => {
                failed += 1;
                eprintln!("error: {}", super::error_message(&e));
            }
        }
    }
    ui.info(format!(
        "wrote {written} image(s) to {} ({condition} frames; {n_gt} GT pose(s), {n_est} estimate(s); {} with attention, {} with depth)",
        args.out.display(),
        n_att,
        written - n_att,
    ));
    if failed > 0 {
        anyhow::bail!("{failed} of {} frame(s) could not be drawn", frames.len());
    }
    Ok(Status::Ok)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_specs() {
        assert_eq!(parse_frames("all"), Ok(FrameSpec::All));
        assert_eq!(
            parse_frames("0,5, 7-9"),
            Ok(FrameSpec::Ids(vec![(0, 0), (5, 5), (7, 9)]))
        );
        assert!(parse_frames("3-1").is_err());
        assert!(parse_frames("x").is_err());
        assert!(parse_frames("1,,2").is_err());
    }
}
