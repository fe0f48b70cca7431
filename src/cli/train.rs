//! `ra6d train`: the pose network's teacher and student.

use super::{Status, Ui};
use ra6d::dataset::Dataset;
use ra6d::nn::config::{DepthCompletion, PoseNetConfig, Role, TrainConfig, Variant};
use ra6d::nn::model::DehazeSpec;
use ra6d::nn::train::{train, TrainOptions};
use std::path::PathBuf;

/// Train the FFB6D-style pose network on CPU (burn, Flex backend).
///
/// A teacher learns from clean 9-D clouds and clean RGB with FFB6D's loss (2·focal
/// segmentation + L1 keypoint offsets + L1 centre offsets). A student learns from the
/// AGP (10-D: + attention) and the restored RGB, starts from the teacher (its first point
/// layer widened for the attention channel) and adds the distillation loss: 1 − cos
/// between its point-encoder features and the frozen teacher's on the same pixels of the
/// clean twin, over the --distill-top fraction of points with the highest attention,
/// weighted by attention. The paper's "FFB6D trained on aerosol data" baseline is
/// `--role student --no-attention --no-distill --no-dehaze --from-scratch`.
///
/// Writes MODEL_DIR/config.json, model.safetensors and train_log.csv after every epoch;
/// --resume continues from them (Adam's moments restart). Losses go to stderr.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The dataset folder.
    #[arg(long, default_value = ".")]
    dataset: PathBuf,
    /// The split to train on.
    #[arg(long, default_value = "train")]
    split: String,
    /// What to train.
    #[arg(long, value_enum)]
    role: RoleArg,
    /// Architecture preset (students take their teacher's).
    #[arg(long, default_value = "cpu", value_parser = ["cpu", "dense", "localiser", "paper", "tiny", "tiny-crop"])]
    preset: String,
    /// Objects (names or ids); default every object of the dataset.
    #[arg(long, value_name = "LIST")]
    objects: Option<String>,
    /// The teacher model directory (students).
    #[arg(long, value_name = "MODEL_DIR")]
    teacher: Option<PathBuf>,
    /// Dehazing of the aerosol frames (students): net (needs --dehaze-model), dcp or cap.
    #[arg(long, default_value = "net", value_parser = ["net", "dcp", "cap"])]
    dehaze: String,
    /// The `ra6d train-dehaze` model directory for --dehaze net (it is copied into
    /// MODEL_DIR/dehaze so that the pose model is self-contained).
    #[arg(long, value_name = "DIR")]
    dehaze_model: Option<PathBuf>,
    /// Epochs.
    #[arg(long, default_value_t = TrainConfig::default().epochs, value_parser = super::range::at_least(1))]
    epochs: usize,
    /// Frames per step.
    #[arg(long, default_value_t = TrainConfig::default().batch, value_parser = super::range::at_least(1))]
    batch: usize,
    /// Peak learning rate (Adam; short warm-up, cosine decay).
    #[arg(long, default_value_t = TrainConfig::default().lr, value_parser = super::range::positive)]
    lr: f64,
    /// Weight of the keypoint loss.
    #[arg(long, default_value_t = TrainConfig::default().lambda_kp, value_parser = super::range::non_negative)]
    lambda_kp: f64,
    /// Weight of the surface-fragment cross-entropy (models with --fragments).
    #[arg(long, default_value_t = TrainConfig::default().lambda_frag, value_parser = super::range::non_negative)]
    lambda_frag: f64,
    /// Weight of the distillation loss.
    #[arg(long, default_value_t = TrainConfig::default().lambda_distill, value_parser = super::range::non_negative)]
    lambda_distill: f64,
    /// Fraction of points (highest attention) the distillation loss uses.
    #[arg(long, default_value_t = TrainConfig::default().distill_top, value_parser = super::range::share)]
    distill_top: f64,
    /// Localisers (dense heads): the share of the segmentation loss spread over the
    /// classes present instead of the pixels (0: a plain mean, where the background's
    /// ~98 % of the pixels dominate; 1: every class present weighs the same)
    #[arg(long, default_value_t = TrainConfig::default().seg_balance, value_parser = super::range::fraction)]
    seg_balance: f64,
    /// No distillation loss.
    #[arg(long)]
    no_distill: bool,
    /// Distillation loss alone (the heads stay the teacher's).
    #[arg(long)]
    no_kp_loss: bool,
    /// Raw aerosol RGB instead of the restored image.
    #[arg(long)]
    no_dehaze: bool,
    /// 9-D points (no attention channel).
    #[arg(long)]
    no_attention: bool,
    /// Do not start from the teacher's weights.
    #[arg(long)]
    from_scratch: bool,
    /// Students: complete the aerosol depth before the network sees it, in training and
    /// at inference (the restoration-first baseline after Son et al., with
    /// `--no-attention --no-distill` and the dehazed RGB): `ipbasic`, or `guided` (the
    /// fill guided by the network's RGB).
    #[arg(long, value_enum, value_name = "METHOD")]
    depth_completion: Option<CompletionArg>,
    /// Students of a crop model: fill the holes of each crop's aerosol depth, in training
    /// and at inference, and mark the filled points as unreliable (attention 1 in the
    /// AGP's tenth channel; with `--no-attention` they are plain points).
    #[arg(long)]
    fill_crop_holes: bool,
    /// Students of a crop model: smooth each crop's aerosol depth (5 × 5, readings within
    /// 30 mm of each other; edges kept), in training and at inference.
    #[arg(long)]
    smooth_crop_depth: bool,
    /// Students of a whole-frame model (a localiser): smooth the whole frame's aerosol
    /// depth as --smooth-crop-depth smooths a crop's, in training and at inference.
    #[arg(long)]
    smooth_frame_depth: bool,
    /// No colour / blur augmentation.
    #[arg(long)]
    no_augment: bool,
    /// Zoom-in jitter of a crop preset's training crops, `SCALE,SHIFT`: side ×
    /// U[1 − SCALE, 1 + SCALE], centre shifted by up to ± SHIFT × the projected diameter
    /// per axis (default 0.25,0.25, GDR-Net's). Not for students (they take the
    /// teacher's architecture).
    #[arg(long, value_name = "SCALE,SHIFT")]
    crop_jitter: Option<String>,
    /// Points per cloud instead of the preset's N (a multiple of 256; not for students).
    /// With --resume: the run goes on with this N (default: the checkpoint's).
    #[arg(long)]
    points: Option<usize>,
    /// The network image's scale of the frame instead of the preset's, in (0, 1] (a crop
    /// preset resamples each crop's RGB from it: 1 is full resolution; not for
    /// students). With --resume: the run goes on with this scale (default: the
    /// checkpoint's).
    #[arg(long, value_name = "SCALE")]
    image_scale: Option<f64>,
    /// Surface fragments per object for a fragment head (EPOS's classification of the
    /// model surface, for crop presets; a preset without the coordinate head gets one;
    /// not for students). With --resume: default the checkpoint's.
    #[arg(long, value_name = "N")]
    fragments: Option<usize>,
    /// Farthest-point draws: K·N pixels drawn, the cloud the first N of their
    /// farthest-point order in the image plane, so that every point level (a prefix of
    /// the cloud) covers the crop evenly (1: the plain draw reordered; 0: the plain draw;
    /// not for students: they take their teacher's). With --resume: default the
    /// checkpoint's.
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u32).range(0..=16))]
    fps_pool: Option<u32>,
    /// Teachers: start from this model's weights instead of fresh ones (a new run,
    /// Adam afresh). It may differ in image scale, points and crop, and lack the
    /// coordinate or fragment head (which then start afresh).
    #[arg(long, value_name = "MODEL_DIR", conflicts_with_all = ["resume", "teacher"])]
    init: Option<PathBuf>,
    /// Use at most this many frames (evenly spaced; 0: all).
    #[arg(long, default_value_t = 0, value_parser = super::range::at_least(0))]
    max_frames: usize,
    /// Seed.
    #[arg(long, default_value_t = 0, value_parser = super::range::at_least_u64(0))]
    seed: u64,
    /// Compute device: cpu (Flex) or cuda (needs a build with --features cuda).
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Continue from the checkpoint in MODEL_DIR.
    #[arg(long)]
    resume: bool,
    /// Students: keep the restored images and attention maps in DIR (keyed by the
    /// dehazer and the exact input image), so that the next training on the same frames
    /// — the other stage, a resumed run, another student of a study — reads them
    /// instead of dehazing again. About 0.5 MB a frame at the crop network's scale.
    #[arg(long, value_name = "DIR")]
    dehaze_cache: Option<PathBuf>,
    /// Crop presets: the first stage of the two-stage model, a whole-frame model of the
    /// same role (`--preset localiser`), copied into MODEL_DIR/localiser/ when the
    /// training ends, so that one MODEL_DIR holds both stages.
    #[arg(long, value_name = "DIR")]
    localiser: Option<PathBuf>,
    /// Output model directory.
    #[arg(long, value_name = "MODEL_DIR")]
    out: PathBuf,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum CompletionArg {
    Ipbasic,
    Guided,
}

impl CompletionArg {
    fn method(self) -> DepthCompletion {
        match self {
            CompletionArg::Ipbasic => DepthCompletion::Ipbasic,
            CompletionArg::Guided => DepthCompletion::Guided,
        }
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum RoleArg {
    Teacher,
    Student,
}

fn copy_dir(from: &std::path::Path, to: &std::path::Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(to)?;
    for name in ["config.json", "model.safetensors"] {
        let src = from.join(name);
        let bytes = std::fs::read(&src).map_err(|e| anyhow::anyhow!("{}: {e}", src.display()))?;
        ra6d::io::write_bytes_atomic(&to.join(name), &bytes)?;
    }
    Ok(())
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    // no partial output: a run refused or failed before its first checkpoint removes
    // the model directory it made (the dehazer's copy); one with a checkpoint keeps it
    // for --resume
    let out = args.out.clone();
    let made = !out.exists();
    let result = run_checked(args, ui);
    if result.is_err() && made && out.is_dir() && !out.join("config.json").exists() {
        let _ = std::fs::remove_dir_all(&out);
    }
    result
}

fn run_checked(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let ds = Dataset::open(&args.dataset)?;
    let objects = match &args.objects {
        Some(s) => ds.resolve_objects(s)?,
        None => Vec::new(),
    };
    let role = match args.role {
        RoleArg::Teacher => Role::Teacher,
        RoleArg::Student => Role::Student,
    };
    let variant = Variant {
        no_dehaze: args.no_dehaze,
        no_distill: args.no_distill,
        no_kp_loss: args.no_kp_loss,
        no_attention: args.no_attention,
        from_scratch: args.from_scratch,
        depth_completion: args.depth_completion.map(CompletionArg::method),
        crop_fill: args.fill_crop_holes,
        crop_smooth: args.smooth_crop_depth,
        frame_smooth: args.smooth_frame_depth,
    };
    if role == Role::Teacher && (variant != Variant::default() || args.teacher.is_some()) {
        anyhow::bail!(
            "--teacher and the variant flags (--no-…, --from-scratch, --depth-completion, --fill-crop-holes, --smooth-crop-depth, --smooth-frame-depth) are for --role student"
        );
    }
    // a crop model (the second stage) or a whole-frame one, known before anything is
    // written (the dehazer's copy below)
    let crop = match &args.teacher {
        Some(t) => ra6d::nn::model::read_info(t)?.net.crop.is_some(),
        None => PoseNetConfig::preset(&args.preset).is_some_and(|n| n.crop.is_some()),
    };
    if (args.smooth_crop_depth || args.fill_crop_holes) && !crop {
        anyhow::bail!(
            "--smooth-crop-depth, --fill-crop-holes: only a crop model (the second stage) smooths or fills its crops' depth; a whole-frame model (a localiser): --smooth-frame-depth"
        );
    }
    if args.smooth_frame_depth && crop {
        anyhow::bail!(
            "--smooth-frame-depth: only a whole-frame model (a localiser) smooths the whole frame's depth; a crop model: --smooth-crop-depth"
        );
    }
    if let Some(dir) = &args.localiser {
        let l = ra6d::nn::model::read_info(dir)?;
        if !crop {
            anyhow::bail!(
                "--localiser: only a crop model (--preset cpu, tiny-crop) has a first stage"
            );
        }
        if l.net.crop.is_some() || l.is_student() != (role == Role::Student) {
            anyhow::bail!(
                "{}: net: the localiser must be a whole-frame model of the same role",
                dir.join("config.json").display()
            );
        }
    }
    let dehaze = if role == Role::Student && !(args.no_dehaze && args.no_attention) {
        let model = if args.dehaze == "net" {
            let src = args.dehaze_model.clone().ok_or_else(|| {
                anyhow::anyhow!("--dehaze net needs --dehaze-model DIR (a `ra6d train-dehaze` model), or use --dehaze dcp")
            })?;
            // validate it loads, then copy it into the model directory
            ra6d::attention::net::Dehazer::load(&src)?;
            copy_dir(&src, &args.out.join("dehaze"))?;
            Some(PathBuf::from("dehaze"))
        } else {
            None
        };
        Some(DehazeSpec {
            method: args.dehaze.clone(),
            model,
        })
    } else {
        None
    };
    let mut net = PoseNetConfig::preset(&args.preset).expect("clap checked the preset");
    if let Some(n) = args.points {
        if args.teacher.is_some() {
            anyhow::bail!("--points: a student takes its teacher's N");
        }
        net.points = n;
        net.check().map_err(ra6d::error::FieldError::as_setting)?;
    }
    if let Some(s) = args.image_scale {
        if args.teacher.is_some() {
            anyhow::bail!("--image-scale: a student takes its teacher's image scale");
        }
        net.image_scale = s;
        net.check().map_err(ra6d::error::FieldError::as_setting)?;
    }
    if let Some(f) = args.fragments {
        if args.teacher.is_some() {
            anyhow::bail!("--fragments: a student takes its teacher's heads");
        }
        net.fragments = f;
        // fragments refine the coordinate head's correspondences: a preset without
        // that head gets it
        net.coord_head |= f > 0;
        net.check().map_err(ra6d::error::FieldError::as_setting)?;
    }
    if let Some(k) = args.fps_pool {
        if args.teacher.is_some() {
            anyhow::bail!("--fps-pool: a student takes its teacher's draw");
        }
        net.fps_pool = k as usize;
    }
    // a resumed run goes on with the checkpoint's N, image scale and fragments unless
    // --points, --image-scale or --fragments gives another
    if args.resume && args.out.join("config.json").exists() {
        if let Ok(prev) = ra6d::nn::model::read_info(&args.out) {
            if args.fragments.is_none() {
                net.fragments = prev.net.fragments;
                net.coord_head |= prev.net.fragments > 0;
            }
            if args.points.is_none() {
                net.points = prev.net.points;
            }
            if args.fps_pool.is_none() {
                net.fps_pool = prev.net.fps_pool;
            }
            if args.image_scale.is_none() {
                net.image_scale = prev.net.image_scale;
            }
        }
    }
    if let Some(j) = &args.crop_jitter {
        let v: Vec<f64> = j
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| anyhow::anyhow!("--crop-jitter: expected SCALE,SHIFT, got \"{j}\""))?;
        let (Some(c), [a, b]) = (net.crop.as_mut(), v.as_slice()) else {
            anyhow::bail!(
                "--crop-jitter: expected SCALE,SHIFT for a crop preset (cpu, tiny-crop), got \"{j}\" with --preset {}",
                args.preset
            );
        };
        if !(0.0..1.0).contains(a) || !(0.0..=1.0).contains(b) || args.teacher.is_some() {
            anyhow::bail!(
                "--crop-jitter: SCALE in [0, 1), SHIFT in [0, 1], and not with --teacher"
            );
        }
        c.jitter_scale = *a;
        c.jitter_shift = *b;
    }
    let opts = TrainOptions {
        net,
        train: TrainConfig {
            role,
            variant,
            epochs: args.epochs,
            batch: args.batch,
            lr: args.lr,
            lambda_kp: args.lambda_kp,
            lambda_distill: args.lambda_distill,
            distill_top: args.distill_top,
            seg_balance: args.seg_balance,
            lambda_frag: args.lambda_frag,
            seed: args.seed,
            augment: !args.no_augment,
        },
        split: args.split.clone(),
        objects,
        teacher: args.teacher.clone(),
        dehaze,
        resume: args.resume,
        init: args.init.clone(),
        dehaze_cache: args.dehaze_cache.clone(),
        max_frames: args.max_frames,
        out: args.out.clone(),
        device: args.device.clone(),
    };
    let t0 = std::time::Instant::now();
    let bar = ui.progress();
    let info = train(&ds, &opts, &|line| ui.info(line), &bar)?;
    if let Some(dir) = &args.localiser {
        let to = args.out.join(ra6d::nn::infer::LOCALISER_DIR);
        copy_dir(dir, &to)?;
        // a student's localiser dehazes with the model it was trained with: the one this
        // stage copied into MODEL_DIR/dehaze/ (infer looks there), else its own copy
        let own = dir.join("dehaze");
        if own.join("config.json").exists() {
            let shared = args.out.join("dehaze");
            let same = ["config.json", "model.safetensors"].iter().all(|f| {
                matches!(
                    (std::fs::read(own.join(f)), std::fs::read(shared.join(f))),
                    (Ok(a), Ok(b)) if a == b
                )
            });
            if !same {
                copy_dir(&own, &to.join("dehaze"))?;
            }
        }
    }
    ui.info(format!(
        "{}: {} epochs on {} in {:.0} s",
        args.out.display(),
        info.epochs_done,
        info.data,
        t0.elapsed().as_secs_f64()
    ));
    Ok(Status::Ok)
}
