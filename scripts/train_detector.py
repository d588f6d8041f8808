#!/usr/bin/env python3
"""Trains the project's small detector for the simulated world and exports it to ONNX.

Data: one or more folders of `svm sim dataset [--world mujoco] --n N --out DIR` (YOLO labels,
robot not in view); every 10th image of each folder is held out for validation.
Model: a small anchor-free detector (FCOS-style: per cell, distances to the four box edges and
per-class scores) at strides 8 and 16 on a 320x320 letterboxed RGB input.
Export: the Ultralytics layout the perception stage decodes (`detector:onnx`, layout `yolo`):
input `images` [1, 3, 320, 320] float32 RGB in [0, 1], letterboxed with gray 114;
output `output0` [1, 4 + nc, N]: cx, cy, w, h in input pixels, then per-class scores in [0, 1].

CPU only, fixed seed:
    python scripts/train_detector.py --data out/dataset out/dataset-mujoco --out models/sim-detector
Needs torch, onnx, onnxruntime, numpy, pillow (an offline training environment, not CI).
"""

import argparse
import json
import math
import os
import random
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from PIL import Image

INPUT = 320
STRIDES = (8, 16)
# Boxes whose longer side (input pixels) falls in a level's range are that level's positives.
SIZE_RANGES = ((0, 80), (48, 1e9))


def letterbox_params(w, h, size=INPUT):
    scale = min(size / w, size / h)
    nw, nh = round(w * scale), round(h * scale)
    return scale, (size - nw) // 2, (size - nh) // 2, nw, nh


def load_dataset(root):
    classes = [c.strip() for c in open(os.path.join(root, "classes.txt")) if c.strip()]
    names = sorted(f[:-4] for f in os.listdir(os.path.join(root, "images")) if f.endswith(".png"))
    images, boxes = [], []
    for name in names:
        im = Image.open(os.path.join(root, "images", name + ".png")).convert("RGB")
        w, h = im.size
        scale, px, py, nw, nh = letterbox_params(w, h)
        canvas = np.full((INPUT, INPUT, 3), 114, np.uint8)
        canvas[py:py + nh, px:px + nw] = np.asarray(im.resize((nw, nh), Image.BILINEAR))
        images.append(canvas.transpose(2, 0, 1))
        b = []
        for line in open(os.path.join(root, "labels", name + ".txt")):
            c, cx, cy, bw, bh = line.split()
            cx, cy, bw, bh = float(cx) * w, float(cy) * h, float(bw) * w, float(bh) * h
            b.append([
                (cx - bw / 2) * scale + px, (cy - bh / 2) * scale + py,
                (cx + bw / 2) * scale + px, (cy + bh / 2) * scale + py, int(c),
            ])
        boxes.append(np.array(b, np.float32).reshape(-1, 5))
    return classes, np.stack(images), boxes


def conv(cin, cout, stride=1):
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.SiLU())


class Block(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.a, self.b = conv(c, c), conv(c, c)

    def forward(self, x):
        return x + self.b(self.a(x))


class Detector(nn.Module):
    def __init__(self, nc, width=(12, 24, 40, 64, 96)):
        super().__init__()
        w0, w1, w2, w3, w4 = width
        self.stem = nn.Sequential(conv(3, w0, 2), conv(w0, w1, 2), Block(w1))   # stride 4
        self.s8 = nn.Sequential(conv(w1, w2, 2), Block(w2))                       # stride 8
        self.s16 = nn.Sequential(conv(w2, w3, 2), Block(w3))                      # stride 16
        self.s32 = nn.Sequential(conv(w3, w4, 2), Block(w4))                      # stride 32
        self.up32 = conv(w4 + w3, w3)
        self.up16 = conv(w3 + w2, w2)
        self.head8 = nn.Sequential(conv(w2, w2), nn.Conv2d(w2, 4 + nc, 1))
        self.head16 = nn.Sequential(conv(w3, w3), nn.Conv2d(w3, 4 + nc, 1))
        self.nc = nc
        for head in (self.head8, self.head16):
            nn.init.constant_(head[-1].bias[4:], -4.0)

    def forward(self, x):
        x = self.stem(x)
        p8 = self.s8(x)
        p16 = self.s16(p8)
        p32 = self.s32(p16)
        f16 = self.up32(torch.cat([F.interpolate(p32, scale_factor=2.0, mode="nearest"), p16], 1))
        f8 = self.up16(torch.cat([F.interpolate(f16, scale_factor=2.0, mode="nearest"), p8], 1))
        # Per level [B, 4 + nc, H*W]: raw edge distances (log, in strides) and class logits.
        return [self.head8(f8).flatten(2), self.head16(f16).flatten(2)]


def grid_centres():
    centres, strides = [], []
    for s in STRIDES:
        n = INPUT // s
        ys, xs = torch.meshgrid(torch.arange(n), torch.arange(n), indexing="ij")
        centres.append(torch.stack([(xs.flatten() + 0.5) * s, (ys.flatten() + 0.5) * s], 1))
        strides.append(torch.full((n * n,), float(s)))
    return torch.cat(centres), torch.cat(strides)


CENTRES, CELL_STRIDE = grid_centres()
LEVEL = torch.cat([torch.full(((INPUT // s) ** 2,), i) for i, s in enumerate(STRIDES)])


def decode(raw):
    """raw: list of [B, 4+nc, n] -> boxes xyxy [B, N, 4], logits [B, N, nc]."""
    r = torch.cat(raw, 2).permute(0, 2, 1)
    ltrb = torch.exp(r[..., :4].clamp(max=8.0)) * CELL_STRIDE[None, :, None]
    c = CENTRES[None]
    boxes = torch.cat([c - ltrb[..., :2], c + ltrb[..., 2:]], -1)
    return boxes, r[..., 4:]


def assign(gt):
    """One image's [M, 5] boxes -> per cell the matched box index (-1 none)."""
    n = CENTRES.shape[0]
    match = torch.full((n,), -1, dtype=torch.long)
    if len(gt) == 0:
        return match
    g = torch.as_tensor(gt)
    x, y = CENTRES[:, 0:1], CENTRES[:, 1:2]
    inside = (x > g[:, 0]) & (x < g[:, 2]) & (y > g[:, 1]) & (y < g[:, 3])
    gcx, gcy = (g[:, 0] + g[:, 2]) / 2, (g[:, 1] + g[:, 3]) / 2
    radius = 1.5 * CELL_STRIDE[:, None]
    central = ((x - gcx).abs() < radius) & ((y - gcy).abs() < radius)
    side = torch.maximum(g[:, 2] - g[:, 0], g[:, 3] - g[:, 1])
    lo = torch.tensor([r[0] for r in SIZE_RANGES], dtype=torch.float32)[LEVEL][:, None]
    hi = torch.tensor([r[1] for r in SIZE_RANGES], dtype=torch.float32)[LEVEL][:, None]
    in_range = (side[None] >= lo) & (side[None] <= hi)
    # Small boxes: the cell nearest the centre always counts, so that no box goes unmatched.
    ok = inside & central & in_range
    area = ((g[:, 2] - g[:, 0]) * (g[:, 3] - g[:, 1]))[None].expand(n, -1).clone()
    area[~ok] = float("inf")
    best_area, best = area.min(1)
    match[best_area < float("inf")] = best[best_area < float("inf")]
    for j in range(len(g)):
        if not (match == j).any():
            level = 0 if side[j] <= SIZE_RANGES[0][1] else 1
            cand = (LEVEL == level).nonzero().flatten()
            d = (CENTRES[cand, 0] - gcx[j]) ** 2 + (CENTRES[cand, 1] - gcy[j]) ** 2
            match[cand[d.argmin()]] = j
    return match


def giou_loss(a, b):
    ix0, iy0 = torch.maximum(a[:, 0], b[:, 0]), torch.maximum(a[:, 1], b[:, 1])
    ix1, iy1 = torch.minimum(a[:, 2], b[:, 2]), torch.minimum(a[:, 3], b[:, 3])
    inter = (ix1 - ix0).clamp(min=0) * (iy1 - iy0).clamp(min=0)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a + area_b - inter + 1e-6
    ex0, ey0 = torch.minimum(a[:, 0], b[:, 0]), torch.minimum(a[:, 1], b[:, 1])
    ex1, ey1 = torch.maximum(a[:, 2], b[:, 2]), torch.maximum(a[:, 3], b[:, 3])
    enclose = (ex1 - ex0) * (ey1 - ey0) + 1e-6
    iou = inter / union
    return 1 - (iou - (enclose - union) / enclose)


def loss_fn(raw, targets, nc):
    boxes, logits = decode(raw)
    cls_t = torch.zeros_like(logits)
    box_losses, npos = [], 0
    for i, gt in enumerate(targets):
        match = assign(gt)
        pos = match >= 0
        if pos.any():
            g = torch.as_tensor(gt)[match[pos]]
            cls_t[i, pos, g[:, 4].long()] = 1.0
            box_losses.append(giou_loss(boxes[i, pos], g[:, :4]))
            npos += int(pos.sum())
    p = torch.sigmoid(logits)
    ce = F.binary_cross_entropy_with_logits(logits, cls_t, reduction="none")
    pt = p * cls_t + (1 - p) * (1 - cls_t)
    alpha = 0.25 * cls_t + 0.75 * (1 - cls_t)
    focal = (alpha * (1 - pt) ** 2 * ce).sum() / max(npos, 1)
    box = torch.cat(box_losses).sum() / max(npos, 1) if box_losses else logits.sum() * 0
    return focal + 2.0 * box


class Export(nn.Module):
    """The Ultralytics output layout: [1, 4 + nc, N] with cx, cy, w, h and class scores."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, images):
        boxes, logits = decode(self.model(images))
        cxcy = (boxes[..., :2] + boxes[..., 2:]) / 2
        wh = boxes[..., 2:] - boxes[..., :2]
        return torch.cat([cxcy, wh, torch.sigmoid(logits)], -1).permute(0, 2, 1)


def nms(boxes, scores, iou=0.5):
    order = np.argsort(-scores)
    keep = []
    while len(order):
        i = order[0]
        keep.append(i)
        rest = order[1:]
        ix0 = np.maximum(boxes[i, 0], boxes[rest, 0])
        iy0 = np.maximum(boxes[i, 1], boxes[rest, 1])
        ix1 = np.minimum(boxes[i, 2], boxes[rest, 2])
        iy1 = np.minimum(boxes[i, 3], boxes[rest, 3])
        inter = np.clip(ix1 - ix0, 0, None) * np.clip(iy1 - iy0, 0, None)
        area = lambda b: (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])
        ov = inter / (area(boxes[i]) + area(boxes[rest]) - inter + 1e-9)
        order = rest[ov < iou]
    return keep


def iou_matrix(a, b):
    ix0 = np.maximum(a[:, None, 0], b[None, :, 0])
    iy0 = np.maximum(a[:, None, 1], b[None, :, 1])
    ix1 = np.minimum(a[:, None, 2], b[None, :, 2])
    iy1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(ix1 - ix0, 0, None) * np.clip(iy1 - iy0, 0, None)
    area = lambda x: (x[:, 2] - x[:, 0]) * (x[:, 3] - x[:, 1])
    return inter / (area(a)[:, None] + area(b)[None, :] - inter + 1e-9)


def evaluate(export, images, targets, nc, threshold, iou_match=0.5):
    """Precision and recall per class at `threshold`, a detection matching a box at IoU 0.5."""
    tp, fp, fn = np.zeros(nc), np.zeros(nc), np.zeros(nc)
    export.eval()
    with torch.no_grad():
        for start in range(0, len(images), 64):
            out = export(torch.as_tensor(images[start:start + 64]).float() / 255.0).numpy()
            for k, o in enumerate(out):
                gt = targets[start + k]
                o = o.T
                for c in range(nc):
                    s = o[:, 4 + c]
                    sel = s >= threshold
                    b = np.concatenate([o[sel, :2] - o[sel, 2:4] / 2, o[sel, :2] + o[sel, 2:4] / 2], 1)
                    keep = nms(b, s[sel]) if sel.any() else []
                    det = b[keep]
                    g = gt[gt[:, 4] == c][:, :4]
                    if len(det) and len(g):
                        m = iou_matrix(det, g)
                        matched = set()
                        for d in np.argsort(-s[sel][keep]):
                            j = int(np.argmax(m[d]))
                            if m[d, j] >= iou_match and j not in matched:
                                matched.add(j)
                                tp[c] += 1
                            else:
                                fp[c] += 1
                        fn[c] += len(g) - len(matched)
                    else:
                        fp[c] += len(det)
                        fn[c] += len(g)
    return [
        {"precision": float(tp[c] / max(tp[c] + fp[c], 1)), "recall": float(tp[c] / max(tp[c] + fn[c], 1)),
         "boxes": int(tp[c] + fn[c])}
        for c in range(nc)
    ]


class OnnxExport:
    """An exported detector through onnxruntime, called as `Export` is (one image at a time:
    the export's batch is 1)."""

    def __init__(self, path):
        import onnxruntime as ort
        self.session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])

    def eval(self):
        return self

    def __call__(self, images):
        out = [self.session.run(None, {"images": images[k:k + 1].numpy()})[0] for k in range(len(images))]
        return torch.as_tensor(np.concatenate(out))


def evaluate_per_source(args, export, images, boxes, source, val_idx, classes):
    """Validation precision and recall of each dataset folder's held-out images."""
    per_source = {}
    for i, root in enumerate(args.data):
        idx = val_idx[source[val_idx] == i]
        part = evaluate(export, images[idx], [boxes[k] for k in idx], len(classes), args.threshold)
        per_source[root] = {c: m for c, m in zip(classes, part)}
        for c, m in zip(classes, part):
            print(f"validation {root} {c}: precision {m['precision']:.3f} recall {m['recall']:.3f} "
                  f"({m['boxes']} boxes)")
    return per_source


def evaluate_model(args, export, images, boxes, source, val_idx, classes):
    """`--evaluate MODEL`: a shipped export on the held-out images, nothing trained."""
    per_source = evaluate_per_source(args, export, images, boxes, source, val_idx, classes)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "evaluation.json"), "w") as f:
            json.dump({"model": args.evaluate, "score_threshold": args.threshold,
                       "validation_per_data": per_source}, f, indent=2)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, nargs="+",
                    help="dataset folders (e.g. the Rust world's and MuJoCo's); their classes must agree")
    ap.add_argument("--out", help="where model.onnx and metrics.json go (with --evaluate: evaluation.json)")
    ap.add_argument("--evaluate", metavar="MODEL.onnx",
                    help="train nothing: report this export's precision and recall on each folder's held-out images")
    ap.add_argument("--epochs", type=int, default=24)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threshold", type=float, default=0.4, help="score threshold of the reported precision/recall")
    args = ap.parse_args()
    if not args.out and not args.evaluate:
        ap.error("--out is required unless --evaluate is given")

    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    started = time.time()
    parts = [load_dataset(root) for root in args.data]
    classes = parts[0][0]
    for root, part in zip(args.data, parts):
        if part[0] != classes:
            raise SystemExit(f"{root}/classes.txt lists {part[0]}, {args.data[0]}'s lists {classes}")
    images = np.concatenate([p[1] for p in parts])
    boxes = [b for p in parts for b in p[2]]
    source = np.concatenate([np.full(len(p[1]), i) for i, p in enumerate(parts)])
    nc = len(classes)
    # Every 10th image of each folder is held out.
    val = np.concatenate([np.arange(len(p[1])) % 10 == 0 for p in parts])
    if args.evaluate:
        evaluate_model(args, OnnxExport(args.evaluate), images, boxes, source, np.nonzero(val)[0], classes)
        return
    train_idx = np.nonzero(~val)[0]
    val_idx = np.nonzero(val)[0]
    print(f"{len(images)} images ({len(train_idx)} train, {len(val_idx)} validation), classes {classes}, "
          f"loaded in {time.time() - started:.0f} s", flush=True)

    model = Detector(nc)
    params = sum(p.numel() for p in model.parameters())
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=5e-4)
    steps = args.epochs * math.ceil(len(train_idx) / args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=steps, pct_start=0.1)
    for epoch in range(args.epochs):
        model.train()
        perm = np.random.permutation(train_idx)
        total, count = 0.0, 0
        for start in range(0, len(perm), args.batch):
            idx = perm[start:start + args.batch]
            x = torch.as_tensor(images[idx]).float() / 255.0
            t = [boxes[i].copy() for i in idx]
            # Augment: horizontal flip, brightness and contrast.
            for k in range(len(idx)):
                if random.random() < 0.5:
                    x[k] = x[k].flip(-1)
                    b = t[k]
                    b[:, [0, 2]] = INPUT - b[:, [2, 0]]
                gain = random.uniform(0.7, 1.3)
                bias = random.uniform(-0.1, 0.1)
                x[k] = ((x[k] - 0.5) * gain + 0.5 + bias).clamp(0, 1)
            loss = loss_fn(model(x), t, nc)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss) * len(idx)
            count += len(idx)
        print(f"epoch {epoch + 1}/{args.epochs} loss {total / count:.3f} ({time.time() - started:.0f} s)", flush=True)

    export = Export(model).eval()
    metrics = evaluate(export, images[val_idx], [boxes[i] for i in val_idx], nc, args.threshold)
    for c, m in zip(classes, metrics):
        print(f"validation {c}: precision {m['precision']:.3f} recall {m['recall']:.3f} ({m['boxes']} boxes)")
    per_source = evaluate_per_source(args, export, images, boxes, source, val_idx, classes)

    os.makedirs(args.out, exist_ok=True)
    onnx_path = os.path.join(args.out, "model.onnx")
    dummy = torch.zeros(1, 3, INPUT, INPUT)
    torch.onnx.export(export, dummy, onnx_path, input_names=["images"], output_names=["output0"],
                      opset_version=17, dynamo=False)
    # The exported graph must give what PyTorch gives.
    import onnxruntime as ort
    sess = ort.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])
    probe = torch.as_tensor(images[val_idx[:1]]).float() / 255.0
    diff = np.abs(sess.run(None, {"images": probe.numpy()})[0] - export(probe).detach().numpy()).max()
    print(f"onnx export {onnx_path}: max |onnxruntime - torch| = {diff:.2e}")
    report = {
        "classes": classes,
        "input": [1, 3, INPUT, INPUT],
        "parameters": params,
        "epochs": args.epochs,
        "images": {"train": int(len(train_idx)), "validation": int(len(val_idx)),
                   "per_data": {root: int(len(p[1])) for root, p in zip(args.data, parts)}},
        "data": args.data,
        "validation": {c: m for c, m in zip(classes, metrics)},
        "validation_per_data": per_source,
        "score_threshold": args.threshold,
        "seed": args.seed,
        "training_seconds": round(time.time() - started),
        "torch": torch.__version__,
        "onnx_max_abs_diff": float(diff),
    }
    with open(os.path.join(args.out, "metrics.json"), "w") as f:
        json.dump(report, f, indent=2)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
