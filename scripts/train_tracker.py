#!/usr/bin/env python3
"""Trains a small learned point tracker on the simulated world and exports it in the online
TAPIR layout that `tracker:onnx` runs. The model it made did not beat KLT (docs/models.md, "A
learned tracker trained here"), so none ships; this is the script that made it.

The model is a correlation tracker with learned features: a small CNN gives a coarse feature
grid (a quarter of the input resolution) and a fine one (full resolution); a query point's
features are sampled from the query frame's grids; on every later frame the point is searched
for around where it was last, first on the coarse grid (+-24 input pixels), then on the fine
one (+-4 pixels), each by a soft-argmax over the correlation with the query's features, and
a small head turns the two correlation peaks into a visibility. Everything but the search is
learned, end to end, from the simulated world's true tracks.

Data: `svm sim track-dataset` (scripted approaches painted by `reproject`, as the stage sees
them; the true track and visibility of 32 scene points per sequence from the true camera):

    svm sim track-dataset --n 800 --out /tmp/track-data
    python scripts/train_tracker.py --data /tmp/track-data --out /tmp/sim-tracker
    svm bench models --tracker TRACKER_FILE     # a tracker file naming the two models

Export (opset 17, IR 10): `tapir_encoder.onnx` (query_points [1, N, 2] as normalised (y, x),
feature_grid, hires_feats_grid -> query_feats, hires_query_feats) and `tapir.onnx`
(input_frame [1, 3, H, W] in [-1, 1], query_feats, hires_query_feats, causal_state
[1, 1, N, 2, 4] -> tracks [1, N, 2] (x, y input pixels), visibles bool [1, N],
new_causal_state, feature_grid, hires_feats_grid). The state holds each point's last position
and whether it has one.

Needs torch, numpy, onnx, onnxruntime (CPU is enough: 8 epochs took 29 minutes on two cores).
"""

import argparse
import json
import os
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

COARSE_RADIUS = 6     # cells of 4 input pixels
FINE_RADIUS = 4       # input pixels
COARSE_STRIDE = 4


def conv(i, o, k=3, s=1):
    return nn.Conv2d(i, o, k, s, k // 2)


class Backbone(nn.Module):
    """[B, 3, H, W] in [-1, 1] -> coarse [B, 48, H/4, W/4], fine [B, 24, H, W]."""

    def __init__(self):
        super().__init__()
        self.stem = nn.Sequential(conv(3, 16), nn.ReLU(), conv(16, 16), nn.ReLU())
        self.down1 = nn.Sequential(conv(16, 32, s=2), nn.ReLU(), conv(32, 32), nn.ReLU())
        self.down2 = nn.Sequential(conv(32, 48, s=2), nn.ReLU(), conv(48, 48), nn.ReLU())
        self.coarse = conv(48, 48, 1)
        self.fine = conv(16, 24, 1)
        self.context = conv(32, 24, 1)

    def forward(self, x):
        f1 = self.stem(x)
        f2 = self.down1(f1)
        f3 = self.down2(f2)
        coarse = F.normalize(self.coarse(f3), dim=1)
        up = F.interpolate(self.context(f2), size=f1.shape[2:], mode="bilinear", align_corners=False)
        fine = F.normalize(self.fine(f1) + up, dim=1)
        return coarse, fine


def sample(grid, points, size):
    """Features of `grid` [B, C, h, w] at `points` [B, N, P, 2] ((x, y) input pixels of an
    input `size` (H, W)): [B, C, N, P]. Both grids span the whole input."""
    h, w = size
    norm = torch.stack([(points[..., 0] + 0.5) / w * 2 - 1, (points[..., 1] + 0.5) / h * 2 - 1], dim=-1)
    return F.grid_sample(grid, norm, mode="bilinear", padding_mode="zeros", align_corners=False)


def offsets(radius, step):
    r = torch.arange(-radius, radius + 1, dtype=torch.float32) * step
    yy, xx = torch.meshgrid(r, r, indexing="ij")
    return torch.stack([xx.flatten(), yy.flatten()], dim=-1)  # [P, 2] (x, y)


class Tracker(nn.Module):
    def __init__(self, size):
        super().__init__()
        self.size = size
        self.backbone = Backbone()
        self.coarse_temp = nn.Parameter(torch.tensor(10.0))
        self.fine_temp = nn.Parameter(torch.tensor(10.0))
        self.visibility = nn.Sequential(nn.Linear(4, 16), nn.ReLU(), nn.Linear(16, 1))
        self.register_buffer("coarse_offsets", offsets(COARSE_RADIUS, COARSE_STRIDE))
        self.register_buffer("fine_offsets", offsets(FINE_RADIUS, 1))

    def query(self, coarse, fine, points):
        """Query features at `points` [B, N, 2] ((x, y) input pixels)."""
        qc = sample(coarse, points[:, :, None], self.size)[..., 0].permute(0, 2, 1)  # [B, N, C]
        qf = sample(fine, points[:, :, None], self.size)[..., 0].permute(0, 2, 1)
        return qc, qf

    def search(self, grid, query, centre, offs, temp):
        pts = centre[:, :, None] + offs[None, None]                        # [B, N, P, 2]
        feats = sample(grid, pts, self.size)                                # [B, C, N, P]
        corr = (feats * query.permute(0, 2, 1)[..., None]).sum(1)           # [B, N, P]
        weights = torch.softmax(corr * temp, dim=-1)
        found = (weights[..., None] * pts).sum(2)
        return found, corr, weights

    def step(self, coarse, fine, qc, qf, previous):
        p1, corr_c, w_c = self.search(coarse, qc, previous, self.coarse_offsets, self.coarse_temp)
        p2, corr_f, w_f = self.search(fine, qf, p1, self.fine_offsets, self.fine_temp)
        entropy = -(w_f * torch.log(w_f + 1e-9)).sum(-1)
        stats = torch.stack([corr_c.max(-1).values, corr_f.max(-1).values, corr_f.mean(-1), entropy], dim=-1)
        return p1, p2, self.visibility(stats)[..., 0]


class Predictor(nn.Module):
    """The TAPIR-layout step model around [`Tracker`]."""

    def __init__(self, tracker):
        super().__init__()
        self.t = tracker

    def forward(self, input_frame, query_feats, hires_query_feats, causal_state):
        coarse, fine = self.t.backbone(input_frame)
        qc, query_xy = query_feats[..., :-2], query_feats[..., -2:]
        started = causal_state[0, 0, :, 0, 2][None, :, None]                # [1, N, 1]
        previous = started * causal_state[0, 0, :, 0, 0:2][None] + (1 - started) * query_xy
        _, found, logit = self.t.step(coarse, fine, qc, hires_query_feats, previous)
        visibles = torch.sigmoid(logit) > 0.5
        ones = torch.ones_like(found[..., :1])
        row = torch.cat([found, ones, torch.zeros_like(ones)], dim=-1)      # [1, N, 4]
        new_state = torch.stack([row[0], torch.zeros_like(row[0])], dim=1)[None, None]
        return found, visibles, new_state, coarse.permute(0, 2, 3, 1), fine.permute(0, 2, 3, 1)


class Encoder(nn.Module):
    def __init__(self, tracker):
        super().__init__()
        self.t = tracker

    def forward(self, query_points, feature_grid, hires_feats_grid):
        h, w = self.t.size
        xy = torch.stack([query_points[..., 1] * w, query_points[..., 0] * h], dim=-1)
        qc, qf = self.t.query(feature_grid.permute(0, 3, 1, 2), hires_feats_grid.permute(0, 3, 1, 2), xy)
        return torch.cat([qc, xy], dim=-1), qf


def load(data):
    meta = json.load(open(os.path.join(data, "index.json")))
    s, t, k, h, w = meta["sequences"], meta["views"], meta["points"], meta["height"], meta["width"]
    frames = np.fromfile(os.path.join(data, "frames.u8"), np.uint8).reshape(s, t, 3, h, w)
    tracks = np.fromfile(os.path.join(data, "tracks.f32"), np.float32).reshape(s, k, t, 2)
    visible = np.fromfile(os.path.join(data, "visible.u8"), np.uint8).reshape(s, k, t)
    return meta, frames, tracks, visible


def batch(frames, tracks, visible, idx, length, rng, augment):
    f, tr, vi = [], [], []
    for i in idx:
        t = frames.shape[1]
        start = rng.integers(0, t - length + 1)
        order = np.arange(start, start + length)
        if augment and rng.random() < 0.5:
            order = order[::-1]
        fr = frames[i, order].astype(np.float32) / 255.0
        if augment:
            fr = np.clip(fr * rng.uniform(0.8, 1.2) + rng.uniform(-0.08, 0.08), 0, 1)
        f.append(fr * 2 - 1)
        tr.append(tracks[i][:, order])
        vi.append(visible[i][:, order])
    return torch.from_numpy(np.stack(f)), torch.from_numpy(np.stack(tr)), torch.from_numpy(np.stack(vi).astype(np.float32))


def run_sequences(model, f, tr, vi, teacher=0.0, rng=None):
    """Tracks every point from frame 0 on; returns per-frame predictions and the valid mask."""
    b, t = f.shape[:2]
    coarse, fine = model.backbone(f.flatten(0, 1))
    coarse = coarse.unflatten(0, (b, t))
    fine = fine.unflatten(0, (b, t))
    q0 = torch.nan_to_num(tr[:, :, 0])
    qc, qf = model.query(coarse[:, 0], fine[:, 0], q0)
    previous = q0
    outs = []
    for step in range(1, t):
        p1, p2, logit = model.step(coarse[:, step], fine[:, step], qc, qf, previous)
        outs.append((p1, p2, logit))
        nxt = p2.detach()
        if teacher > 0 and rng is not None and rng.random() < teacher:
            truth = tr[:, :, step]
            noisy = truth + torch.randn_like(truth) * 1.0
            nxt = torch.where(torch.isfinite(noisy), noisy, nxt)
        previous = nxt
    return outs


def losses(outs, tr, vi):
    total, pos_err = 0.0, []
    query_ok = vi[:, :, 0] > 0
    for step, (p1, p2, logit) in enumerate(outs, start=1):
        truth = tr[:, :, step]
        finite = torch.isfinite(truth).all(-1)
        seen = (vi[:, :, step] > 0) & finite & query_ok
        t = torch.nan_to_num(truth)
        if seen.any():
            total = total + F.huber_loss(p2[seen], t[seen], delta=2.0) + 0.5 * F.huber_loss(p1[seen], t[seen], delta=4.0)
            pos_err.append(torch.linalg.norm(p2[seen] - t[seen], dim=-1).detach())
        valid = finite & query_ok
        total = total + 0.2 * F.binary_cross_entropy_with_logits(logit[valid], vi[:, :, step][valid])
    return total, (torch.cat(pos_err) if pos_err else torch.zeros(1))


def export(model, out_dir, n_points, size):
    import onnx
    h, w = size
    model.eval()
    pred, enc = Predictor(model), Encoder(model)
    frame = torch.zeros(1, 3, h, w)
    qc_dim = model.backbone.coarse.out_channels
    qf_dim = model.backbone.fine.out_channels
    qfeat = torch.zeros(1, n_points, qc_dim + 2)
    hfeat = torch.zeros(1, n_points, qf_dim)
    state = torch.zeros(1, 1, n_points, 2, 4)
    step_path = os.path.join(out_dir, "tapir.onnx")
    enc_path = os.path.join(out_dir, "tapir_encoder.onnx")
    with torch.no_grad():
        _, _, _, grid, hires = pred(frame, qfeat, hfeat, state)
        torch.onnx.export(pred, (frame, qfeat, hfeat, state), step_path,
                          input_names=["input_frame", "query_feats", "hires_query_feats", "causal_state"],
                          output_names=["tracks", "visibles", "new_causal_state", "feature_grid", "hires_feats_grid"],
                          opset_version=17, dynamo=False)
        torch.onnx.export(enc, (torch.zeros(1, n_points, 2), grid, hires), enc_path,
                          input_names=["query_points", "feature_grid", "hires_feats_grid"],
                          output_names=["query_feats", "hires_query_feats"], opset_version=17, dynamo=False)
    for path in (step_path, enc_path):
        m = onnx.load(path)
        m.ir_version = 10
        onnx.checker.check_model(m)
        onnx.save(m, path)


def check_export(model, out_dir, f, tr, n_points, size):
    """The exported pair, run as the stage runs it, against PyTorch on one sequence."""
    import onnxruntime as ort
    h, w = size
    step = ort.InferenceSession(os.path.join(out_dir, "tapir.onnx"))
    enc = ort.InferenceSession(os.path.join(out_dir, "tapir_encoder.onnx"))
    q = np.nan_to_num(tr[0, :, 0].numpy())
    k = q.shape[0]
    qp = np.zeros((1, n_points, 2), np.float32)
    qp[0, :k] = np.stack([q[:, 1] / h, q[:, 0] / w], -1)
    qp[0, k:] = qp[0, 0]
    state = np.zeros((1, 1, n_points, 2, 4), np.float32)
    qc_dim = model.backbone.coarse.out_channels + 2
    qf_dim = model.backbone.fine.out_channels
    outs = step.run(None, {"input_frame": f[0, :1].numpy(), "query_feats": np.zeros((1, n_points, qc_dim), np.float32),
                           "hires_query_feats": np.zeros((1, n_points, qf_dim), np.float32), "causal_state": state})
    qf, hq = enc.run(None, {"query_points": qp, "feature_grid": outs[3], "hires_feats_grid": outs[4]})
    with torch.no_grad():
        ref = run_sequences(model, f[:1], tr[:1], None)
    worst = 0.0
    for t in range(1, f.shape[1]):
        tracks, _, state, _, _ = step.run(None, {"input_frame": f[0, t:t + 1].numpy(), "query_feats": qf,
                                                 "hires_query_feats": hq, "causal_state": state})
        worst = max(worst, float(np.abs(tracks[0, :k] - ref[t - 1][1][0].numpy()).max()))
    return worst


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--length", type=int, default=6, help="views per training sequence")
    ap.add_argument("--points", type=int, default=48, help="N of the export")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(max(1, os.cpu_count() or 1))
    rng = np.random.default_rng(args.seed)
    meta, frames, tracks, visible = load(args.data)
    size = (meta["height"], meta["width"])
    n = meta["sequences"]
    val = np.arange(n - max(1, n // 10), n)
    train = np.arange(0, val[0])
    model = Tracker(size)
    opt = torch.optim.Adam(model.parameters(), lr=2e-3)
    steps = args.epochs * (len(train) // args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=2e-3, total_steps=steps)
    started = time.time()
    done = 0
    for epoch in range(args.epochs):
        model.train()
        order = rng.permutation(train)
        errs = []
        for b in range(len(train) // args.batch):
            idx = order[b * args.batch:(b + 1) * args.batch]
            f, tr, vi = batch(frames, tracks, visible, idx, args.length, rng, augment=True)
            teacher = max(0.0, 0.5 * (1 - done / (0.6 * steps)))
            outs = run_sequences(model, f, tr, vi, teacher, rng)
            loss, err = losses(outs, tr, vi)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            done += 1
            errs.append(err.median().item())
        v = evaluate(model, frames, tracks, visible, val, meta["views"])
        print(f"epoch {epoch + 1}: train median error {np.median(errs):.2f} px, val {v} ({time.time() - started:.0f} s)", flush=True)
    os.makedirs(args.out, exist_ok=True)
    v = evaluate(model, frames, tracks, visible, val, meta["views"])
    export(model, args.out, args.points, size)
    f, tr, vi = batch(frames, tracks, visible, val[:1], meta["views"], np.random.default_rng(1), augment=False)
    worst = check_export(model, args.out, f, tr, args.points, size)
    metrics = {"validation": v, "export_max_abs_diff_px": worst, "train_seconds": round(time.time() - started),
               "epochs": args.epochs, "sequences": n, "validation_sequences": len(val), "input_hw": list(size),
               "points": args.points, "parameters": sum(p.numel() for p in model.parameters()),
               "data_first_seed": meta.get("first_seed"), "torch": torch.__version__, "seed": args.seed}
    json.dump(metrics, open(os.path.join(args.out, "metrics.json"), "w"), indent=1)
    print(json.dumps(metrics, indent=1))


def evaluate(model, frames, tracks, visible, idx, views):
    model.eval()
    errs = []
    with torch.no_grad():
        for i in idx:
            f, tr, vi = batch(frames, tracks, visible, [i], views, np.random.default_rng(0), augment=False)
            outs = run_sequences(model, f, tr, vi)
            _, e = losses(outs, tr, vi)
            errs.append(e.numpy())
    e = np.concatenate(errs)
    scale = 640 / model.size[1]
    return {"median_error_px_input": round(float(np.median(e)), 3), "p90_error_px_input": round(float(np.percentile(e, 90)), 3),
            "median_error_px_frame": round(float(np.median(e) * scale), 2), "within_25px_frame": round(float((e * scale < 25).mean()), 4)}


if __name__ == "__main__":
    main()
