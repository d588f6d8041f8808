#!/usr/bin/env python3
"""Trains the project's small inpainter for the simulated world and exports it to ONNX.

Data: `svm sim inpaint-dataset --n N --size 128 --out DIR`: per crop the raw wrist frame with
the hand-drawn gripper mask's pixels black, the mask (255 = known) and the gripper-free render
of the same true camera, cut exactly as `inpainter:onnx` cuts its crops.
Model: a small U-Net (six 2x downsamplings, skip connections, 3x3 convolutions, leaky ReLU) on
MI-GAN's input (the mask - 0.5 and the known image in [-1, 1]); it predicts the RGB of the
holes; the known pixels are kept.
Half the training masks are the full gripper mask (what `onnx` asks of it); the other half
have random parts of the hole revealed from the target (what `reproject+onnx` asks: earlier
frames filled some of it).
Export: the MI-GAN pipeline layout `inpainter:onnx` reads (layout `migan`): inputs `image`
uint8 [1, 3, H, W] RGB and `mask` uint8 [1, 1, H, W] (255 = known), output `result` uint8
[1, 3, H, W] (the known pixels unchanged), H and W dynamic (multiples of 16 are what it was
trained on; the stage sends `input_size` squares: 128 for the shipped model). ONNX IR version 10, opset 17.

CPU only, fixed seed:
    python scripts/train_inpainter.py --data out/inpaint --out models/sim-inpainter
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


def load(root, limit=None):
    names = sorted(f[: -len("_image.png")] for f in os.listdir(root) if f.endswith("_image.png"))
    if limit:
        names = names[:limit]
    images, masks, targets = [], [], []
    for n in names:
        images.append(np.asarray(Image.open(os.path.join(root, n + "_image.png")).convert("RGB")))
        masks.append(np.asarray(Image.open(os.path.join(root, n + "_mask.png")).convert("L")))
        targets.append(np.asarray(Image.open(os.path.join(root, n + "_target.png")).convert("RGB")))
    return (
        names,
        torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).contiguous(),
        torch.from_numpy(np.stack(masks))[:, None].contiguous(),
        torch.from_numpy(np.stack(targets)).permute(0, 3, 1, 2).contiguous(),
    )


def conv(cin, cout, stride=1):
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride=stride, padding=1), nn.LeakyReLU(0.2))


class UNet(nn.Module):
    """The work at 1/2 to 1/64 of the input (a CPU budget); one convolution at full size mixes
    the upsampled features with the input."""

    def __init__(self, widths=(24, 40, 56, 72, 96, 128)):
        super().__init__()
        self.inc = conv(4, widths[0], stride=2)
        self.down = nn.ModuleList(
            nn.Sequential(conv(widths[i], widths[i + 1], stride=2), conv(widths[i + 1], widths[i + 1]))
            for i in range(len(widths) - 1))
        self.up = nn.ModuleList(
            conv(widths[i + 1] + widths[i], widths[i]) for i in reversed(range(len(widths) - 1)))
        self.out = nn.Conv2d(widths[0] + 4, 3, 3, padding=1)

    def forward(self, x):
        skips = [self.inc(x)]
        for d in self.down:
            skips.append(d(skips[-1]))
        y = skips.pop()
        for u in self.up:
            s = skips.pop()
            y = F.interpolate(y, size=s.shape[-2:], mode="bilinear", align_corners=False)
            y = u(torch.cat([y, s], 1))
        y = F.interpolate(y, size=x.shape[-2:], mode="bilinear", align_corners=False)
        return torch.tanh(self.out(torch.cat([y, x], 1)))


def model_input(image_u8, known):
    """MI-GAN's input: mask - 0.5 and the known image in [-1, 1]."""
    image = image_u8.float() / 127.5 - 1.0
    return torch.cat([known - 0.5, image * known], 1)


class Pipeline(nn.Module):
    """uint8 image and mask (255 = known) -> uint8 result, the known pixels unchanged."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, image, mask):
        known = (mask == 255).float()
        pred = self.net(model_input(image, known))
        pred = (pred * 0.5 + 0.5) * 255.0
        result = image.float() * known + pred * (1.0 - known)
        return result.round().clamp(0, 255).to(torch.uint8)


def reveal(known, target, image, rng):
    """Reveals random rectangles of each hole from the target (what reprojection would fill)."""
    known = known.clone()
    image = image.clone()
    n, _, h, w = known.shape
    for i in range(n):
        if rng.random() < 0.5:
            continue
        before = known[i].clone()
        for _ in range(rng.randint(1, 4)):
            rw, rh = rng.randint(w // 8, w // 2), rng.randint(h // 8, h // 2)
            x, y = rng.randint(0, w - rw), rng.randint(0, h - rh)
            known[i, :, y:y + rh, x:x + rw] = 1.0
        revealed = ((known[i] > 0.5) & (before < 0.5)).expand(3, -1, -1)
        image[i] = torch.where(revealed, target[i], image[i])
    return known, image


def psnr_in_holes(pred, target, holes):
    err = ((pred - target) ** 2 * holes).sum() / (3 * holes.sum()).clamp(min=1)
    return 10 * math.log10(255.0 ** 2 / max(err.item(), 1e-9))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--epochs", type=int, default=14)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    random.seed(args.seed)
    rng = random.Random(args.seed)
    torch.set_num_threads(args.threads)

    names, images, masks, targets = load(args.data, args.limit)
    # Hold out by view (a view's two crops share a scene).
    views = sorted({n.split("_")[0] for n in names})
    held = set(views[::10])
    val = [i for i, n in enumerate(names) if n.split("_")[0] in held]
    train = [i for i, n in enumerate(names) if n.split("_")[0] not in held]
    print(f"{len(names)} crops: {len(train)} train, {len(val)} validation", flush=True)

    net = UNet()
    params = sum(p.numel() for p in net.parameters())
    print(f"{params} parameters", flush=True)
    steps = args.epochs * math.ceil(len(train) / args.batch)
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=steps, pct_start=0.15)
    started = time.time()
    for epoch in range(args.epochs):
        net.train()
        order = train[:]
        rng.shuffle(order)
        total = 0.0
        for b in range(0, len(order), args.batch):
            idx = order[b:b + args.batch]
            known = (masks[idx] == 255).float()
            target = targets[idx]
            known, image = reveal(known, target, images[idx], rng)
            if rng.random() < 0.5:
                known, image, target = known.flip(3), image.flip(3), target.flip(3)
            pred = net(model_input(image, known))
            t = target.float() / 127.5 - 1.0
            holes = 1.0 - known
            diff = (pred - t) * holes
            loss = diff.abs().sum() / (3 * holes.sum()).clamp(min=1) + (diff ** 2).sum() / (3 * holes.sum()).clamp(min=1)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
            opt.step()
            sched.step()
            total += loss.item() * len(idx)
        v = evaluate(net, images, masks, targets, val)
        print(f"epoch {epoch + 1}/{args.epochs} loss {total / len(train):.4f} "
              f"val PSNR in holes {v['psnr_model']:.2f} dB (mean-colour fill {v['psnr_mean_fill']:.2f} dB) "
              f"{time.time() - started:.0f} s", flush=True)

    os.makedirs(args.out, exist_ok=True)
    net.eval()
    pipeline = Pipeline(net)
    path = os.path.join(args.out, "model.onnx")
    image = torch.zeros(1, 3, 128, 128, dtype=torch.uint8)
    mask = torch.full((1, 1, 128, 128), 255, dtype=torch.uint8)
    mask[:, :, 40:100, 30:90] = 0
    torch.onnx.export(
        pipeline, (image, mask), path, input_names=["image", "mask"], output_names=["result"],
        dynamic_axes={"image": {2: "height", 3: "width"}, "mask": {2: "height", 3: "width"},
                      "result": {2: "height", 3: "width"}},
        opset_version=17, dynamo=False)
    import onnx
    model = onnx.load(path)
    model.ir_version = 10
    onnx.checker.check_model(model)
    onnx.save(model, path)
    check = check_export(pipeline, path, images, masks, val[:8])
    v = evaluate(net, images, masks, targets, val)
    metrics = {
        "crops": len(names), "train": len(train), "validation": len(val), "parameters": params,
        "epochs": args.epochs, "seconds": round(time.time() - started),
        "validation_psnr_in_holes_db": round(v["psnr_model"], 2),
        "validation_psnr_in_holes_mean_fill_db": round(v["psnr_mean_fill"], 2),
        "export_max_abs_diff": check, "torch": torch.__version__,
    }
    with open(os.path.join(args.out, "metrics.json"), "w") as f:
        json.dump(metrics, f, indent=2)
    print(json.dumps(metrics, indent=2))


@torch.no_grad()
def evaluate(net, images, masks, targets, idx):
    net.eval()
    preds, ts, hs, means = [], [], [], []
    for b in range(0, len(idx), 32):
        i = idx[b:b + 32]
        known = (masks[i] == 255).float()
        pred = (net(model_input(images[i], known)) * 0.5 + 0.5) * 255.0
        preds.append(pred)
        ts.append(targets[i].float())
        hs.append(1.0 - known)
        # A baseline without learning: each crop's holes in the mean colour of its known pixels.
        m = (images[i].float() * known).sum((2, 3), keepdim=True) / known.sum((2, 3), keepdim=True).clamp(min=1)
        means.append(m.expand_as(pred))
    pred, t, holes, mean = (torch.cat(x) for x in (preds, ts, hs, means))
    net.train()
    return {"psnr_model": psnr_in_holes(pred, t, holes), "psnr_mean_fill": psnr_in_holes(mean, t, holes)}


def check_export(pipeline, path, images, masks, idx):
    import onnxruntime as ort
    sess = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    worst = 0
    with torch.no_grad():
        for i in idx:
            image, mask = images[i:i + 1], masks[i:i + 1]
            ref = pipeline(image, mask).numpy().astype(np.int32)
            got = sess.run(None, {"image": image.numpy(), "mask": mask.numpy()})[0].astype(np.int32)
            worst = max(worst, int(np.abs(ref - got).max()))
    return worst


if __name__ == "__main__":
    main()
