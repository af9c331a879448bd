#!/usr/bin/env python3
"""An independent instant-ngp recipe in PyTorch, to check Pleno's per-step learning against.

Issue 15 asks why Pleno learns less per step than the published instant-ngp curves. Those
curves are for 800x800 lego on a GPU, with step counts estimated from the run's rate. This
script trains the same recipe on the same data (lego_half, 400x400) with nothing shared with
Pleno's C++ code: a hash grid of 8 levels x 4 features (2^18 rows, 16..2048), a 1x64 density
MLP with a truncated exp, SH degree 4 and a 2x64 colour MLP with a sigmoid, no biases (as
tiny-cuda-nn's fused MLPs); an occupancy grid of 128^3 refreshed every 16 steps as
instant-ngp (every cell for 256 steps, then a quarter at random and as many occupied ones;
decay 0.95 of every cell; threshold min(0.01, mean) of sigma * sqrt(3)/1024); a march of
sqrt(3)/1024 in the unit cube with a random offset a ray; compaction (a density pass without
gradient, training only on samples before transmittance 1e-4), rays sized so the compacted
samples fill the batch; random backgrounds, L2 loss, Adam lr 1e-2, betas 0.9/0.99, eps 1e-15,
weight decay 1e-6 on the MLP weights (dense Adam, as nerfacc's torch examples). Evaluation:
the mean PSNR over test views spread evenly over the split (Pleno's --max-views), on white.

Needs python3-torch, python3-numpy, python3-pil (Debian packages); not part of the build.
Usage: ngp_torch.py DATA/lego_half --steps 250,500,1000 [--batch 262144] [--views 20]
Prints one line per checkpoint: steps, seconds, test PSNR. Deterministic for a seed and
thread count only as far as torch's CPU kernels are.
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np
import torch
from PIL import Image

PRIMES = (1, 2654435761, 805459861)


def load_split(root, split, max_views=0):
    with open(os.path.join(root, f"transforms_{split}.json")) as f:
        meta = json.load(f)
    frames = meta["frames"]
    if max_views and max_views < len(frames):
        frames = [frames[i * len(frames) // max_views] for i in range(max_views)]
    imgs, poses = [], []
    for fr in frames:
        im = np.asarray(Image.open(os.path.join(root, fr["file_path"] + ".png")), dtype=np.float32) / 255.0
        imgs.append(im)
        poses.append(np.array(fr["transform_matrix"], dtype=np.float32))
    h, w = imgs[0].shape[:2]
    focal = 0.5 * w / math.tan(0.5 * float(meta["camera_angle_x"]))
    return torch.from_numpy(np.stack(imgs)), torch.from_numpy(np.stack(poses)), focal


def camera_rays(poses, focal, w, h, px, py, view):
    """World-space rays through pixel positions (px, py) (continuous, pixel centre = +0.5)."""
    d = torch.stack([(px - 0.5 * w) / focal, -(py - 0.5 * h) / focal, -torch.ones_like(px)], -1)
    rot = poses[view, :3, :3]
    dirs = torch.einsum("nij,nj->ni", rot, d)
    dirs = dirs / dirs.norm(dim=-1, keepdim=True)
    return poses[view, :3, 3], dirs


class TruncExp(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x):
        ctx.save_for_backward(x)
        return torch.exp(x.clamp(max=15))

    @staticmethod
    def backward(ctx, g):
        (x,) = ctx.saved_tensors
        return g * torch.exp(x.clamp(-15, 15))


def sh4(d):
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    x2, y2, z2 = x * x, y * y, z * z
    return torch.stack([
        torch.full_like(x, 0.28209479177387814), -0.48860251190291987 * y, 0.48860251190291987 * z,
        -0.48860251190291987 * x, 1.0925484305920792 * x * y, -1.0925484305920792 * y * z,
        0.94617469575755997 * z2 - 0.31539156525251999, -1.0925484305920792 * x * z,
        0.54627421529603959 * x2 - 0.54627421529603959 * y2, 0.59004358992664352 * y * (-3.0 * x2 + y2),
        2.8906114426405538 * x * y * z, 0.45704579946446572 * y * (1.0 - 5.0 * z2),
        0.3731763325901154 * z * (5.0 * z2 - 3.0), 0.45704579946446572 * x * (1.0 - 5.0 * z2),
        1.4453057213202769 * z * (x2 - y2), 0.59004358992664352 * x * (-x2 + 3.0 * y2)], -1)


class HashGrid(torch.nn.Module):
    def __init__(self, levels=8, feats=4, log2_t=18, base=16, finest=2048):
        super().__init__()
        self.levels, self.feats, self.t = levels, feats, 1 << log2_t
        b = math.exp((math.log(finest) - math.log(base)) / (levels - 1))
        self.res = [int(math.floor(base * b ** l + 1e-6)) for l in range(levels)]
        self.sizes = [min(self.t, (r + 1) ** 3) for r in self.res]
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).tolist()
        self.table = torch.nn.Parameter(torch.empty(self.offsets[-1], feats).uniform_(-1e-4, 1e-4))

    def forward(self, x):  # x [n, 3] in [0, 1]
        out = []
        for l, r in enumerate(self.res):
            p = x.clamp(0, 1) * r
            c = p.floor().clamp(max=r - 1)
            f = p - c
            c = c.long()
            acc = 0
            for k in range(8):
                bits = [(k >> j) & 1 for j in range(3)]
                v = [c[:, j] + bits[j] for j in range(3)]
                if (r + 1) ** 3 <= self.t:
                    idx = v[0] + (r + 1) * (v[1] + (r + 1) * v[2])
                else:
                    idx = (v[0] * PRIMES[0]) ^ (v[1] * PRIMES[1]) ^ (v[2] * PRIMES[2])
                    idx = idx & (self.t - 1)
                w = 1.0
                for j in range(3):
                    w = w * (f[:, j] if bits[j] else 1 - f[:, j])
                acc = acc + w[:, None] * self.table[self.offsets[l] + idx]
            out.append(acc)
        return torch.cat(out, -1)


def mlp(sizes, out_act=None):
    layers = []
    for i in range(len(sizes) - 1):
        lin = torch.nn.Linear(sizes[i], sizes[i + 1], bias=False)
        torch.nn.init.xavier_uniform_(lin.weight)
        layers.append(lin)
        if i < len(sizes) - 2:
            layers.append(torch.nn.ReLU())
    if out_act:
        layers.append(out_act)
    return torch.nn.Sequential(*layers)


class Field(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.grid = HashGrid()
        self.density = mlp([32, 64, 16])
        self.colour = mlp([32, 64, 64, 3], torch.nn.Sigmoid())

    def sigma(self, x):
        return TruncExp.apply(self.density(self.grid(x))[:, 0])

    def forward(self, x, d):
        h = self.density(self.grid(x))
        return TruncExp.apply(h[:, 0]), self.colour(torch.cat([h, sh4(d)], -1))


STEP = math.sqrt(3) / 1024  # instant-ngp's march step in the unit cube
RES = 128


def box_interval(o, d):
    inv = 1.0 / torch.where(d.abs() < 1e-9, torch.full_like(d, 1e-9), d)
    t0, t1 = (0 - o) * inv, (1 - o) * inv
    tmin = torch.minimum(t0, t1).amax(-1).clamp(min=0)
    tmax = torch.maximum(t0, t1).amin(-1)
    return tmin, tmax


def march(o, d, jitter, bits, chunk=256):
    """Samples on each ray's lattice tmin + (k + jitter) STEP inside occupied cells.
    Returns ray index, t, points (unit cube), ray-major and in t order. In small chunks of rays,
    so each chunk's [rays, steps] tensors stay in cache, and with flat int32 cell indices."""
    tmin, tmax = box_interval(o, d)
    flat_bits = bits.flatten()
    ks = torch.arange(int(math.ceil(math.sqrt(3) / STEP)) + 1, dtype=torch.float32)
    a, b = o * RES, d * (RES * STEP)  # cell coordinates at t = 0, and their change a step
    rays, ks_out = [], []
    for c0 in range(0, o.shape[0], chunk):
        c1 = min(o.shape[0], c0 + chunk)
        k0 = tmin[c0:c1] / STEP + jitter[c0:c1]  # lattice position of the first step, in steps
        n_k = int(((tmax[c0:c1] - tmin[c0:c1]) / STEP).max().clamp(min=0)) + 1
        kk = k0[:, None] + ks[None, :n_k]  # [rays, steps], t / STEP
        flat = None
        for j in range(3):
            ij = (a[c0:c1, j, None] + kk * b[c0:c1, j, None]).to(torch.int32).clamp_(0, RES - 1)
            flat = ij if flat is None else flat.mul_(RES).add_(ij)
        ok = flat_bits[flat.long()]
        ok &= kk * STEP < tmax[c0:c1, None]
        r, k = ok.nonzero(as_tuple=True)
        rays.append(r + c0)
        ks_out.append(kk[r, k])
    r = torch.cat(rays)
    t = torch.cat(ks_out) * STEP
    return r, t, o[r] + t[:, None] * d[r]


def transmittance(sigma, ray, n_rays):
    """Exclusive transmittance of each sample along its ray (samples ray-major)."""
    x = sigma * STEP
    # In float64: a float32 running sum over a whole batch loses the per-ray differences.
    incl = torch.cumsum(x.double(), 0)
    excl = incl - x.double()
    counts = torch.bincount(ray, minlength=n_rays)
    first = torch.cumsum(counts, 0) - counts
    start = torch.zeros(n_rays, dtype=excl.dtype)
    has = counts > 0
    start[has] = excl[first[has]]
    return torch.exp(-(excl - start[ray])).float(), x


def composite(sigma, rgb, ray, n_rays, bg):
    T, x = transmittance(sigma, ray, n_rays)
    w = T * (1 - torch.exp(-x))
    col = torch.zeros(n_rays, 3).index_add(0, ray, w[:, None] * rgb)
    acc = torch.zeros(n_rays).index_add(0, ray, w)
    return col + (1 - acc[:, None]) * bg


class Occupancy:
    def __init__(self):
        self.val = torch.zeros(RES, RES, RES)
        self.bits = torch.ones(RES, RES, RES, dtype=torch.bool)
        self.g = torch.Generator().manual_seed(7)

    @torch.no_grad()
    def update(self, field, step):
        n = RES ** 3
        if step < 256:
            idx = torch.arange(n)
        else:
            uni = torch.randint(0, n, (n // 4,), generator=self.g)
            occ = self.bits.flatten().nonzero()[:, 0]
            pick = occ[torch.randint(0, occ.numel(), (n // 4,), generator=self.g)] if occ.numel() else uni[:0]
            idx = torch.cat([uni, pick])
        ijk = torch.stack([idx // (RES * RES), (idx // RES) % RES, idx % RES], -1).float()
        p = (ijk + torch.rand(idx.shape[0], 3, generator=self.g)) / RES
        sig = torch.cat([field.sigma(p[b:b + 65536]) for b in range(0, p.shape[0], 65536)])
        fresh = torch.zeros(n)
        fresh.scatter_reduce_(0, idx, sig * STEP, reduce="amax")
        v = torch.maximum(self.val.flatten() * 0.95, fresh)
        self.val = v.view(RES, RES, RES)
        thr = min(0.01, float(v.mean()))
        self.bits = self.val > thr


@torch.no_grad()
def render_view(field, occ, pose, focal, w, h, chunk=4096):
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    px, py = xs.flatten() + 0.5, ys.flatten() + 0.5
    out = torch.empty(px.shape[0], 3)
    view = torch.zeros(px.shape[0], dtype=torch.long)
    o, d = camera_rays(pose[None], focal, w, h, px, py, view)
    o = ((o + 1.5) / 3.0).expand(px.shape[0], 3)
    for b in range(0, px.shape[0], chunk):
        e = min(px.shape[0], b + chunk)
        r, t, p = march(o[b:e], d[b:e], torch.full((e - b,), 0.5), occ.bits)
        if r.numel() == 0:
            out[b:e] = 1.0
            continue
        sig = field.sigma(p)
        T, _ = transmittance(sig, r, e - b)
        keep = T >= 1e-4  # the samples training would keep (early termination)
        r, p = r[keep], p[keep]
        sigma, rgb = field(p, d[b:e][r])
        out[b:e] = composite(sigma, rgb, r, e - b, torch.ones(e - b, 3))
    return out.view(h, w, 3)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--steps", default="250,500,1000")
    ap.add_argument("--batch", type=int, default=1 << 18, help="compacted samples a step")
    ap.add_argument("--max-rays", type=int, default=1 << 17)
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=100, help="linear lr warm-up steps (nerfacc: 100)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=0)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    checkpoints = sorted(int(s) for s in args.steps.split(","))
    imgs, poses, focal = load_split(args.data, "train")
    test_imgs, test_poses, _ = load_split(args.data, "test", args.views)
    n_views, h, w = imgs.shape[:3]
    field = Field()
    mlp_params = list(field.density.parameters()) + list(field.colour.parameters())
    opt = torch.optim.Adam([{"params": [field.grid.table], "weight_decay": 0.0},
                            {"params": mlp_params, "weight_decay": 1e-6}],
                           lr=1e-2, betas=(0.9, 0.99), eps=1e-15)
    occ = Occupancy()
    spr = 256.0  # running estimate of compacted samples a ray
    g = torch.Generator().manual_seed(args.seed + 1)
    t_train = 0.0
    step = 0
    for stop in checkpoints:
        while step < stop:
            t0 = time.time()
            lr = 1e-2 * (0.01 + 0.99 * min(1.0, step / args.warmup)) if args.warmup else 1e-2
            for grp in opt.param_groups:
                grp["lr"] = lr
            n_rays = int(min(args.max_rays, max(64, args.batch / spr)))
            view = torch.randint(0, n_views, (n_rays,), generator=g)
            xi = torch.randint(0, w, (n_rays,), generator=g)
            yi = torch.randint(0, h, (n_rays,), generator=g)
            px = xi.float() + torch.rand(n_rays, generator=g)
            py = yi.float() + torch.rand(n_rays, generator=g)
            o, d = camera_rays(poses, focal, w, h, px, py, view)
            o = (o + 1.5) / 3.0
            pix = imgs[view, yi, xi]
            bg = torch.rand(n_rays, 3, generator=g)
            target = pix[:, :3] * pix[:, 3:] + bg * (1 - pix[:, 3:])
            r, t, p = march(o, d, torch.rand(n_rays, generator=g), occ.bits)
            with torch.no_grad():
                sig = torch.cat([field.sigma(p[b:b + 65536]) for b in range(0, p.shape[0], 65536)])
                T, _ = transmittance(sig, r, n_rays)
            keep = T >= 1e-4
            r, p = r[keep], p[keep]
            counts = torch.bincount(r, minlength=n_rays)
            cum = torch.cumsum(counts, 0)
            n_use = max(1, int((cum <= args.batch).sum()))
            m = r < n_use
            r, p = r[m], p[m]
            sigma, rgb = field(p, d[r])
            pred = composite(sigma, rgb, r, n_use, bg[:n_use])
            loss = ((pred - target[:n_use]) ** 2).mean()
            opt.zero_grad(set_to_none=False)
            loss.backward()
            opt.step()
            step += 1
            spr = 0.8 * spr + 0.2 * max(1.0, r.numel() / n_use)
            if step % 16 == 0:
                occ.update(field, step)
            t_train += time.time() - t0
            if step % 25 == 0:
                print(f"step {step} loss {loss.item():.5f} psnr {-10 * math.log10(loss.item()):.2f} rays {n_use} "
                      f"samples {r.numel()} {t_train / step:.2f} s/step occupied {occ.bits.float().mean():.4f}",
                      file=sys.stderr, flush=True)
        psnrs = []
        for i in range(test_imgs.shape[0]):
            pred = render_view(field, occ, test_poses[i], focal, w, h)
            gt = test_imgs[i]
            gt = gt[..., :3] * gt[..., 3:] + (1 - gt[..., 3:])
            psnrs.append(-10 * math.log10(float(((pred.clamp(0, 1) - gt) ** 2).mean())))
        print(f"{step} steps, {t_train:.0f} s: test PSNR {np.mean(psnrs):.2f} dB ({len(psnrs)} views)", flush=True)


if __name__ == "__main__":
    main()
