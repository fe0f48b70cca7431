//! The FFB6D-style network (burn 0.22.1): a ResNet-like RGB encoder with dilated last
//! stages and a PSP context module, an RGB decoder, a RandLA-Net point encoder/decoder,
//! bidirectional fusion after every encoder and decoder stage, and per-point heads
//! (segmentation, keypoint offsets, centre offsets).
//!
//! Point features are channels-last 2-D tensors `[B·N_l, C]` (all samples of a batch
//! stacked); every gather is a `select` on rows with indices already offset by sample,
//! so it back-propagates. RGB features are `[B, C, h, w]`.

use super::config::{PoseNetConfig, DECODER_STRIDES};
use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::activation::{leaky_relu, relu, softmax};
use burn::tensor::module::{adaptive_avg_pool2d, interpolate, max_pool2d};
use burn::tensor::ops::{InterpolateMode, InterpolateOptions, MaxPoolOptions};
use burn::tensor::{Device, Int, Tensor};

/// Size of a feature map at `stride` (a power of two) for an `n`-pixel side: each
/// stride-2 layer gives ⌈n/2⌉.
pub fn stride_size(n: usize, stride: usize) -> usize {
    let mut n = n;
    let mut s = stride;
    while s > 1 {
        n = n.div_ceil(2);
        s /= 2;
    }
    n
}

/// Gathers `k` rows of `rows` (`[R, C]`) for each output row (`idx`: `[R_out·K]`) and
/// max-pools over them: `[R_out, C]`.
pub fn gather_max(rows: Tensor<2>, idx: Tensor<1, Int>, k: usize) -> Tensor<2> {
    let c = rows.dims()[1];
    let r = idx.dims()[0] / k;
    rows.select(0, idx)
        .reshape([r, k, c])
        .max_dim(1)
        .reshape([r, c])
}

#[derive(Module, Debug)]
struct ConvBn {
    conv: Conv2d,
    bn: BatchNorm,
}

impl ConvBn {
    fn new(cin: usize, cout: usize, k: usize, stride: usize, dil: usize, dev: &Device) -> Self {
        let p = dil * (k / 2);
        ConvBn {
            conv: Conv2dConfig::new([cin, cout], [k, k])
                .with_stride([stride, stride])
                .with_dilation([dil, dil])
                .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
                .with_bias(false)
                .init(dev),
            bn: BatchNormConfig::new(cout).init(dev),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.bn.forward(self.conv.forward(x))
    }
}

/// ResNet basic block.
#[derive(Module, Debug)]
struct BasicBlock {
    c1: ConvBn,
    c2: ConvBn,
    down: Option<ConvBn>,
}

impl BasicBlock {
    fn new(cin: usize, cout: usize, stride: usize, dil: usize, dev: &Device) -> Self {
        BasicBlock {
            c1: ConvBn::new(cin, cout, 3, stride, dil, dev),
            c2: ConvBn::new(cout, cout, 3, 1, dil, dev),
            down: (stride != 1 || cin != cout).then(|| ConvBn::new(cin, cout, 1, stride, 1, dev)),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let y = self.c2.forward(relu(self.c1.forward(x.clone())));
        let s = match &self.down {
            Some(d) => d.forward(x),
            None => x,
        };
        relu(y + s)
    }
}

/// PSP context module: average pools at 1, 2, 3, 6 cells, 1×1 convs, bilinear back,
/// concatenated with the input, 1×1 bottleneck + ReLU.
#[derive(Module, Debug)]
struct Psp {
    priors: Vec<Conv2d>,
    bottleneck: ConvBn,
}

const PSP_SIZES: [usize; 4] = [1, 2, 3, 6];

impl Psp {
    fn new(cin: usize, cout: usize, dev: &Device) -> Self {
        Psp {
            priors: PSP_SIZES
                .iter()
                .map(|_| {
                    Conv2dConfig::new([cin, cin], [1, 1])
                        .with_bias(false)
                        .init(dev)
                })
                .collect(),
            bottleneck: ConvBn::new(cin * (PSP_SIZES.len() + 1), cout, 1, 1, 1, dev),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let [_, _, h, w] = x.dims();
        let mut all: Vec<Tensor<4>> = self
            .priors
            .iter()
            .zip(PSP_SIZES)
            .map(|(c, s)| {
                let p = c.forward(adaptive_avg_pool2d(x.clone(), [s, s]));
                resize(p, [h, w])
            })
            .collect();
        all.push(x);
        relu(self.bottleneck.forward(Tensor::cat(all, 1)))
    }
}

/// `[B, C, H, W]` → `[B·H·W, C]` (row-major pixels of each sample).
fn rows(x: Tensor<4>) -> Tensor<2> {
    let [b, c, h, w] = x.dims();
    x.permute([0, 2, 3, 1]).reshape([b * h * w, c])
}

fn resize(x: Tensor<4>, size: [usize; 2]) -> Tensor<4> {
    let [_, _, h, w] = x.dims();
    if [h, w] == size {
        return x;
    }
    let mut o = InterpolateOptions::new(InterpolateMode::Bilinear);
    o.align_corners = false;
    o.output_size = Some(size);
    interpolate(x, o)
}

/// Linear + BatchNorm (over rows) + optional ReLU on `[rows, C]` (FFB6D's shared MLPs).
#[derive(Module, Debug)]
struct Lin {
    fc: Linear,
    bn: BatchNorm,
    act: bool,
}

impl Lin {
    fn new(cin: usize, cout: usize, act: bool, dev: &Device) -> Self {
        Lin {
            fc: LinearConfig::new(cin, cout).with_bias(false).init(dev),
            bn: BatchNormConfig::new(cout).init(dev),
            act,
        }
    }

    fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let y = self.bn.forward(self.fc.forward(x));
        if self.act {
            relu(y)
        } else {
            y
        }
    }
}

/// RandLA-Net attentive pooling: scores by a linear layer, softmax over the K
/// neighbours, weighted sum, then a shared MLP.
#[derive(Module, Debug)]
struct AttPool {
    score: Linear,
    mlp: Lin,
}

impl AttPool {
    fn new(c: usize, cout: usize, dev: &Device) -> Self {
        AttPool {
            score: LinearConfig::new(c, c).with_bias(false).init(dev),
            mlp: Lin::new(c, cout, true, dev),
        }
    }

    /// `x`: `[R, K, C]` → `[R, C_out]`.
    fn forward(&self, x: Tensor<3>) -> Tensor<2> {
        let [r, _, c] = x.dims();
        let att = softmax(self.score.forward(x.clone()), 1);
        let agg = (x * att).sum_dim(1).reshape([r, c]);
        self.mlp.forward(agg)
    }
}

/// RandLA-Net dilated residual block: MLP, two rounds of local spatial encoding +
/// attentive pooling, MLP, plus a shortcut; leaky ReLU.
#[derive(Module, Debug)]
struct ResBlock {
    mlp1: Lin,
    pos1: Lin,
    att1: AttPool,
    pos2: Lin,
    att2: AttPool,
    mlp2: Lin,
    shortcut: Lin,
}

impl ResBlock {
    fn new(cin: usize, d: usize, dev: &Device) -> Self {
        let h = d / 2;
        ResBlock {
            mlp1: Lin::new(cin, h, true, dev),
            pos1: Lin::new(10, h, true, dev),
            att1: AttPool::new(d, h, dev),
            pos2: Lin::new(h, h, true, dev),
            att2: AttPool::new(d, d, dev),
            mlp2: Lin::new(d, 2 * d, false, dev),
            shortcut: Lin::new(cin, 2 * d, false, dev),
        }
    }

    /// `f`: `[R, C_in]`; `relpos`: `[R·K, 10]`; `neigh`: `[R·K]` global rows.
    fn forward(
        &self,
        f: Tensor<2>,
        relpos: Tensor<2>,
        neigh: Tensor<1, Int>,
        k: usize,
    ) -> Tensor<2> {
        let [r, _] = f.dims();
        let fp = self.mlp1.forward(f.clone());
        let h = fp.dims()[1];
        let enc = self.pos1.forward(relpos);
        let nb = fp.select(0, neigh.clone());
        let agg = self
            .att1
            .forward(Tensor::cat(vec![nb, enc.clone()], 1).reshape([r, k, 2 * h]));
        let enc2 = self.pos2.forward(enc);
        let nb2 = agg.select(0, neigh);
        let agg2 = self
            .att2
            .forward(Tensor::cat(vec![nb2, enc2], 1).reshape([r, k, 2 * h]));
        leaky_relu(self.mlp2.forward(agg2) + self.shortcut.forward(f), 0.2)
    }
}

/// Bidirectional fusion of one stage: pixel→point (max-pool over the K nearest pixels,
/// MLP, concat, MLP) and point→pixel (MLP, nearest point of every pixel, concat, 1×1
/// conv); each direction uses the other modality's pre-fusion features.
#[derive(Module, Debug)]
struct Fuse {
    p2r_pre: Lin,
    p2r_fuse: ConvBn,
    r2p_pre: Lin,
    r2p_fuse: Lin,
}

impl Fuse {
    fn new(rgb_c: usize, pt_c: usize, dev: &Device) -> Self {
        Fuse {
            p2r_pre: Lin::new(pt_c, rgb_c, true, dev),
            p2r_fuse: ConvBn::new(2 * rgb_c, rgb_c, 1, 1, 1, dev),
            r2p_pre: Lin::new(rgb_c, pt_c, true, dev),
            r2p_fuse: Lin::new(2 * pt_c, pt_c, true, dev),
        }
    }

    fn forward(
        &self,
        rgb: Tensor<4>,
        pts: Tensor<2>,
        r2p: Tensor<1, Int>,
        p2r: Tensor<1, Int>,
        k: usize,
    ) -> (Tensor<4>, Tensor<2>) {
        let [b, c, h, w] = rgb.dims();
        let rgb_rows = rgb.clone().permute([0, 2, 3, 1]).reshape([b * h * w, c]);
        let p = self.p2r_pre.forward(pts.clone()).select(0, p2r);
        let p = p.reshape([b, h, w, c]).permute([0, 3, 1, 2]);
        let rgb_out = relu(self.p2r_fuse.forward(Tensor::cat(vec![rgb, p], 1)));
        let g = self.r2p_pre.forward(gather_max(rgb_rows, r2p, k));
        let pts_out = self.r2p_fuse.forward(Tensor::cat(vec![pts, g], 1));
        (rgb_out, pts_out)
    }
}

/// Per-point MLP head: 3 × (linear + BN + ReLU), then a linear output.
#[derive(Module, Debug)]
struct Head {
    layers: Vec<Lin>,
    out: Linear,
}

impl Head {
    fn new(cin: usize, width: usize, cout: usize, dev: &Device) -> Self {
        Head {
            layers: vec![
                Lin::new(cin, width, true, dev),
                Lin::new(width, width, true, dev),
                Lin::new(width, width, true, dev),
            ],
            out: LinearConfig::new(width, cout).init(dev),
        }
    }

    fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let mut y = x;
        for l in &self.layers {
            y = l.forward(y);
        }
        self.out.forward(y)
    }
}

/// Dense head on an RGB feature map: a 3×3 conv + BN + ReLU, then a 1×1 conv (light:
/// it runs on every pixel of the network image).
#[derive(Module, Debug)]
struct PixHead {
    layers: Vec<ConvBn>,
    out: Conv2d,
}

impl PixHead {
    fn new(cin: usize, width: usize, cout: usize, dev: &Device) -> Self {
        PixHead {
            layers: vec![ConvBn::new(cin, width, 3, 1, 1, dev)],
            out: Conv2dConfig::new([width, cout], [1, 1]).init(dev),
        }
    }

    /// `[B, C, H, W]` → `[B·H·W, cout]`.
    fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        let mut y = x;
        for l in &self.layers {
            y = relu(l.forward(y));
        }
        let y = self.out.forward(y);
        let [b, c, h, w] = y.dims();
        y.permute([0, 2, 3, 1]).reshape([b * h * w, c])
    }
}

/// Inputs of one batch, with every index offset by sample (see [`super::data`]).
#[derive(Debug, Clone)]
pub struct NetInput {
    /// Images `[B, 3, H, W]`, normalised.
    pub rgb: Tensor<4>,
    /// Point features `[B·N, in_dim]`.
    pub feats: Tensor<2>,
    /// Relative-position encodings per level (`[B·N_l·K, 10]`, levels 0–3).
    pub relpos: Vec<Tensor<2>>,
    /// Self-kNN rows per level (`[B·N_l·K]`, levels 0–3).
    pub neigh: Vec<Tensor<1, Int>>,
    /// Sub-sampling rows (`[B·N_{l+1}·K]` into level `l`).
    pub sub: Vec<Tensor<1, Int>>,
    /// Nearest level-`l+1` point of each level-`l` point (`[B·N_l]`).
    pub interp: Vec<Tensor<1, Int>>,
    /// Encoder pixel→point rows (`[B·N_{i+1}·K]`).
    pub enc_r2p: Vec<Tensor<1, Int>>,
    /// Encoder point→pixel rows (`[B·h_i·w_i]`).
    pub enc_p2r: Vec<Tensor<1, Int>>,
    /// Decoder pixel→point rows (`[B·N_{3-j}·K]`).
    pub dec_r2p: Vec<Tensor<1, Int>>,
    /// Decoder point→pixel rows (`[B·h_j·w_j]`).
    pub dec_p2r: Vec<Tensor<1, Int>>,
    /// Pixel of every point in the full-resolution decoder output (`[B·N]`).
    pub choose: Tensor<1, Int>,
    /// Batch size.
    pub batch: usize,
}

/// What the network returns.
#[derive(Debug, Clone)]
pub struct NetOutput {
    /// Segmentation logits `[B·N, classes]`.
    pub seg: Tensor<2>,
    /// Offsets point → keypoint `[B·N, 3·keypoints]` (metres).
    pub kp: Tensor<2>,
    /// Offsets point → centre `[B·N, 3]` (metres).
    pub ctr: Tensor<2>,
    /// Fused point-encoder features at levels 1–4 (`[B·N_l, C_l]`), for distillation.
    pub features: Vec<Tensor<2>>,
    /// Dense heads (`pixel_heads`): segmentation logits `[B·H·W, classes]` and centre
    /// offsets `[B·H·W, 3]` of every pixel of the network image.
    pub pixels: Option<(Tensor<2>, Tensor<2>)>,
    /// Model-frame position of every point (`coord_head`): `[B·N, 3]` (metres).
    pub coord: Option<Tensor<2>>,
    /// Surface-fragment logits of every point (`fragments`): `[B·N, fragments]`.
    pub frag: Option<Tensor<2>>,
}

/// The pose network.
#[derive(Module, Debug)]
pub struct PoseNet {
    fc0: Lin,
    stem: ConvBn,
    rgb_stages: Vec<Vec<BasicBlock>>,
    psp: Psp,
    rgb_up: Vec<ConvBn>,
    pt_enc: Vec<ResBlock>,
    pt_dec: Vec<Lin>,
    fuse_enc: Vec<Fuse>,
    fuse_dec: Vec<Fuse>,
    seg: Head,
    kp: Head,
    ctr: Head,
    pix_seg: Option<PixHead>,
    pix_ctr: Option<PixHead>,
    coord: Option<Head>,
    frag: Option<Head>,
    knn: usize,
    offset_skip: bool,
    head_scale: f64,
    dense: bool,
}

impl PoseNet {
    /// A freshly initialised network for `in_dim` point channels (9 or 10) and `classes`
    /// segmentation classes (background + objects).
    pub fn new(cfg: &PoseNetConfig, in_dim: usize, classes: usize, dev: &Device) -> Self {
        let d = cfg.point_widths;
        let rw = cfg.rgb_widths;
        let uw = cfg.rgb_up_widths;
        let blocks = |cin: usize, cout: usize, n: usize, stride: usize, dil: usize| {
            (0..n.max(1))
                .map(|i| {
                    if i == 0 {
                        BasicBlock::new(cin, cout, stride, dil, dev)
                    } else {
                        BasicBlock::new(cout, cout, 1, dil, dev)
                    }
                })
                .collect::<Vec<_>>()
        };
        let rgb_stages = vec![
            blocks(cfg.rgb_stem, rw[0], cfg.rgb_blocks[0], 1, 1),
            blocks(rw[0], rw[1], cfg.rgb_blocks[1], 2, 1),
            blocks(rw[1], rw[2], cfg.rgb_blocks[2], 1, 2),
        ];
        // the dense network's image channels (RGB, position, valid, attention) and its
        // decoder's U-Net skips (stride 8, 4, 2, 1)
        let img_c = if !cfg.dense {
            3
        } else if in_dim >= 10 {
            8
        } else {
            7
        };
        let skip_c = if cfg.dense {
            [rw[2], rw[0], cfg.rgb_stem, img_c]
        } else {
            [0; 4]
        };
        let mut rgb_up = Vec::new();
        let mut prev = rw[3];
        for (&w, sc) in uw.iter().zip(skip_c) {
            rgb_up.push(ConvBn::new(prev + sc, w, 3, 1, 1, dev));
            prev = w;
        }
        // the point branch and the fusion (none in the dense network)
        let (mut pt_enc, mut pt_dec, mut fuse_enc, mut fuse_dec) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        // decoder: target levels 3, 2, 1, 0 with skips of widths 2d2, 2d1, 2d0, 2d0
        let dec_w = [2 * d[2], 2 * d[1], 2 * d[0], 2 * d[0]];
        if !cfg.dense {
            let mut cin = cfg.point_fc0;
            for &di in &d {
                pt_enc.push(ResBlock::new(cin, di, dev));
                cin = 2 * di;
            }
            let mut prev_p = 2 * d[3];
            for &w in &dec_w {
                pt_dec.push(Lin::new(w + prev_p, w, true, dev));
                prev_p = w;
            }
            fuse_enc = (0..4).map(|i| Fuse::new(rw[i], 2 * d[i], dev)).collect();
            fuse_dec = (0..4).map(|j| Fuse::new(uw[j], dec_w[j], dev)).collect();
        }
        let head_in = if cfg.dense { uw[3] } else { uw[3] + dec_w[3] };
        PoseNet {
            fc0: Lin::new(in_dim, cfg.point_fc0, true, dev),
            stem: ConvBn::new(img_c, cfg.rgb_stem, 7, 2, 1, dev),
            rgb_stages,
            psp: Psp::new(rw[2], rw[3], dev),
            rgb_up,
            pt_enc,
            pt_dec,
            fuse_enc,
            fuse_dec,
            seg: Head::new(head_in, cfg.head_width, classes, dev),
            kp: Head::new(head_in, cfg.head_width, 3 * cfg.keypoints, dev),
            ctr: Head::new(head_in, cfg.head_width, 3, dev),
            pix_seg: cfg
                .pixel_heads
                .then(|| PixHead::new(uw[3], cfg.head_width / 2, classes, dev)),
            pix_ctr: cfg
                .pixel_heads
                .then(|| PixHead::new(uw[3], cfg.head_width / 2, 3, dev)),
            coord: cfg
                .coord_head
                .then(|| Head::new(head_in, cfg.head_width, 3, dev)),
            frag: (cfg.fragments > 0)
                .then(|| Head::new(head_in, cfg.head_width, cfg.fragments, dev)),
            knn: cfg.knn,
            offset_skip: cfg.offset_skip,
            head_scale: cfg.head_scale,
            dense: cfg.dense,
        }
    }

    fn rgb_stage(&self, i: usize, x: Tensor<4>) -> Tensor<4> {
        let mut y = x;
        match i {
            0 => {
                y = relu(self.stem.forward(y));
                y = max_pool2d(
                    y,
                    MaxPoolOptions::new([3, 3])
                        .with_stride([2, 2])
                        .with_padding([1, 1]),
                );
                for b in &self.rgb_stages[0] {
                    y = b.forward(y);
                }
            }
            1 | 2 => {
                for b in &self.rgb_stages[i] {
                    y = b.forward(y);
                }
            }
            _ => y = self.psp.forward(y),
        }
        y
    }

    /// The fused trunk (FFB6D): RGB and point branches with bidirectional fusion; returns
    /// the per-point embedding, the last RGB decoder map and the distillation features.
    fn fused_trunk(&self, x: &NetInput) -> (Tensor<2>, Tensor<4>, Vec<Tensor<2>>) {
        let k = self.knn;
        let [_, _, hh, ww] = x.rgb.dims();
        let mut rgb = x.rgb.clone();
        let mut p = self.fc0.forward(x.feats.clone());
        let mut skips = Vec::with_capacity(5);
        let mut features = Vec::with_capacity(4);
        for i in 0..4 {
            let f = self.pt_enc[i].forward(p, x.relpos[i].clone(), x.neigh[i].clone(), k);
            if i == 0 {
                skips.push(f.clone());
            }
            let p0 = gather_max(f, x.sub[i].clone(), k);
            rgb = self.rgb_stage(i, rgb);
            let (r, q) =
                self.fuse_enc[i].forward(rgb, p0, x.enc_r2p[i].clone(), x.enc_p2r[i].clone(), k);
            rgb = r;
            p = q;
            skips.push(p.clone());
            features.push(p.clone());
        }
        for (j, &stride) in DECODER_STRIDES.iter().enumerate() {
            let l = 3 - j;
            let up = p.select(0, x.interp[l].clone());
            let p0 = self.pt_dec[j].forward(Tensor::cat(vec![skips[l].clone(), up], 1));
            let size = [stride_size(hh, stride), stride_size(ww, stride)];
            rgb = relu(self.rgb_up[j].forward(resize(rgb, size)));
            let (r, q) =
                self.fuse_dec[j].forward(rgb, p0, x.dec_r2p[j].clone(), x.dec_p2r[j].clone(), k);
            rgb = r;
            p = q;
        }
        let rgb_pts = rows(rgb.clone()).select(0, x.choose.clone());
        (Tensor::cat(vec![rgb_pts, p], 1), rgb, features)
    }

    /// The dense trunk: the organised crop through the RGB encoder, PSP and a U-Net
    /// decoder; the embedding of each point is the last map at its pixel, the
    /// distillation features the encoder maps at each level's points.
    fn dense_trunk(&self, x: &NetInput) -> (Tensor<2>, Tensor<4>, Vec<Tensor<2>>) {
        let [_, _, hh, ww] = x.rgb.dims();
        let x0 = x.rgb.clone();
        let s2 = relu(self.stem.forward(x0.clone()));
        let mut y = max_pool2d(
            s2.clone(),
            MaxPoolOptions::new([3, 3])
                .with_stride([2, 2])
                .with_padding([1, 1]),
        );
        let mut maps = Vec::with_capacity(4);
        for stage in &self.rgb_stages {
            for b in stage {
                y = b.forward(y);
            }
            maps.push(y.clone());
        }
        y = self.psp.forward(y);
        maps.push(y.clone());
        let features = maps
            .iter()
            .zip(&x.enc_r2p)
            .map(|(m, idx)| rows(m.clone()).select(0, idx.clone()))
            .collect();
        let skips = [maps[2].clone(), maps[0].clone(), s2, x0];
        for (j, (&stride, sk)) in DECODER_STRIDES.iter().zip(skips).enumerate() {
            let size = [stride_size(hh, stride), stride_size(ww, stride)];
            let up = Tensor::cat(vec![resize(y, size), resize(sk, size)], 1);
            y = relu(self.rgb_up[j].forward(up));
        }
        let emb = rows(y.clone()).select(0, x.choose.clone());
        (emb, y, features)
    }

    /// Runs the network.
    pub fn forward(&self, x: &NetInput) -> NetOutput {
        let (emb, rgb, features) = if self.dense {
            self.dense_trunk(x)
        } else {
            self.fused_trunk(x)
        };
        let pixels = match (&self.pix_seg, &self.pix_ctr) {
            (Some(s), Some(c)) => Some((s.forward(rgb.clone()), c.forward(rgb))),
            _ => None,
        };
        let sc = self.head_scale;
        let mut kp = self.kp.forward(emb.clone()) * sc;
        let mut ctr = self.ctr.forward(emb.clone()) * sc;
        if self.offset_skip {
            let xyz = x.feats.clone().narrow(1, 0, 3);
            let n_kp = kp.dims()[1] / 3;
            kp = kp - xyz.clone().repeat_dim(1, n_kp);
            ctr = ctr - xyz;
        }
        NetOutput {
            coord: self.coord.as_ref().map(|h| h.forward(emb.clone()) * sc),
            frag: self.frag.as_ref().map(|h| h.forward(emb.clone())),
            seg: self.seg.forward(emb),
            kp,
            ctr,
            features,
            pixels,
        }
    }

    /// Point channels of the first layer.
    pub fn in_dim(&self) -> usize {
        self.fc0.fc.weight.dims()[0]
    }

    /// The same network taking `in_dim` ≥ its current point channels: the first layer
    /// gets zero weights for the new channels (a teacher's 9-D network becomes a 10-D
    /// student that starts out computing exactly what the teacher does).
    pub fn widen_input(mut self, in_dim: usize) -> Self {
        let w = self.fc0.fc.weight.val();
        let [din, c] = w.dims();
        if in_dim > din {
            let dev = w.device();
            let extra = Tensor::<2>::zeros([in_dim - din, c], &dev);
            // a fresh leaf (the concatenation itself is not one on an autodiff device)
            let wide = Tensor::<2>::from_data(Tensor::cat(vec![w, extra], 0).into_data(), &dev);
            self.fc0.fc.weight = Param::from_tensor(wide);
            if self.dense {
                // the attention image channel of the dense network
                let w = self.stem.conv.weight.val();
                let [co, ci, kh, kw] = w.dims();
                let extra = Tensor::<4>::zeros([co, in_dim - din, kh, kw], &dev);
                let wide = Tensor::<4>::from_data(Tensor::cat(vec![w, extra], 1).into_data(), &dev);
                self.stem.conv.weight = Param::from_tensor(wide);
                // the decoder's last skip is the image itself
                let w = self.rgb_up[3].conv.weight.val();
                let [co, ci2, kh, kw] = w.dims();
                let extra = Tensor::<4>::zeros([co, in_dim - din, kh, kw], &dev);
                let wide = Tensor::<4>::from_data(Tensor::cat(vec![w, extra], 1).into_data(), &dev);
                self.rgb_up[3].conv.weight = Param::from_tensor(wide);
                let _ = (ci, ci2);
            }
        }
        self
    }
}

/// Setting the momentum of every batch norm (for re-estimating the running statistics
/// after training, see [`PoseNet::set_bn_momentum`]).
trait BnMomentum {
    fn set_momentum(&mut self, m: f64);
}

impl BnMomentum for BatchNorm {
    fn set_momentum(&mut self, m: f64) {
        self.momentum = m;
    }
}

impl<T: BnMomentum> BnMomentum for Vec<T> {
    fn set_momentum(&mut self, m: f64) {
        for x in self {
            x.set_momentum(m);
        }
    }
}

impl<T: BnMomentum> BnMomentum for Option<T> {
    fn set_momentum(&mut self, m: f64) {
        if let Some(x) = self {
            x.set_momentum(m);
        }
    }
}

macro_rules! bn_fields {
    ($t:ty: $($f:ident),+) => {
        impl BnMomentum for $t {
            fn set_momentum(&mut self, m: f64) {
                $(self.$f.set_momentum(m);)+
            }
        }
    };
}

bn_fields!(ConvBn: bn);
bn_fields!(BasicBlock: c1, c2, down);
bn_fields!(Psp: bottleneck);
bn_fields!(Lin: bn);
bn_fields!(AttPool: mlp);
bn_fields!(ResBlock: mlp1, pos1, att1, pos2, att2, mlp2, shortcut);
bn_fields!(Fuse: p2r_pre, p2r_fuse, r2p_pre, r2p_fuse);
bn_fields!(Head: layers);
bn_fields!(PixHead: layers);
bn_fields!(PoseNet: fc0, stem, rgb_stages, psp, rgb_up, pt_enc, pt_dec, fuse_enc, fuse_dec, seg, kp, ctr, pix_seg, pix_ctr, coord);

impl PoseNet {
    /// Sets the momentum of every batch norm: running = (1 − m)·running + m·batch. With
    /// m = 1/(k + 1) on the k-th of a series of training-mode forward passes the running
    /// statistics become the plain average over the series ("precise BN").
    pub fn set_bn_momentum(&mut self, m: f64) {
        BnMomentum::set_momentum(self, m);
    }
}
