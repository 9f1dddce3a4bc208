#!/usr/bin/python3
"""A same-window baseline for diffusion_bench's VAE encoder rows (BENCHMARKS.md "diffusion_bench").

The SD VAE encoder (block_out 128, 256, 512, 512; 2 resnets per block; one single-head attention in
the mid-block; double_z; then quant_conv and a sample of the diagonal Gaussian) in eager PyTorch,
module for module and operator for operator as diffusers 0.24 runs it on torch 1.13: nn.Conv2d,
nn.GroupNorm(32, eps 1e-6), F.silu, each resnet's sum divided by its output_scale_factor (1.0,
still a division), the down-samplers' (0, 1, 0, 1) pad before a stride-2 conv, the classic
AttnProcessor (GroupNorm, three nn.Linear, baddbmm with beta 0, a float32 softmax, bmm, the output
nn.Linear, the residual, the division by rescale_output_factor), and DiagonalGaussianDistribution
(clamp, std and var, a fresh normal sample). Checked against diffusers' ResnetBlock2D.forward,
AttnProcessor.__call__ and DiagonalGaussianDistribution of that release. diffusers itself is not
installable here (not in Debian, no PyPI), so this stands in for it: the time of both is that of
the same torch operators. bench/vae_encoder_diffusers.py times diffusers' own AutoencoderKL where
it is installed.

    MALLOC_MMAP_THRESHOLD_=1073741824 MALLOC_TRIM_THRESHOLD_=2147483648 MALLOC_TOP_PAD_=268435456 \\
      python3 bench/vae_encoder_eager.py [--size 512] [--threads 2] [--iters 2] [--backward]

Prints one line: size, mode, mean seconds of --iters timed calls after one warm-up call.
"""
import argparse
import math
import time

import torch
import torch.nn.functional as F
from torch import nn


class Resnet(nn.Module):
    def __init__(self, cin, cout):
        super().__init__()
        self.norm1 = nn.GroupNorm(32, cin, eps=1e-6)
        self.conv1 = nn.Conv2d(cin, cout, 3, padding=1)
        self.norm2 = nn.GroupNorm(32, cout, eps=1e-6)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1)
        self.conv_shortcut = nn.Conv2d(cin, cout, 1) if cin != cout else None

    def forward(self, x):
        h = self.conv1(F.silu(self.norm1(x)))
        h = self.conv2(F.silu(self.norm2(h)))  # dropout 0: a no-op
        if self.conv_shortcut is not None:
            x = self.conv_shortcut(x)
        return (x + h) / 1.0  # ResnetBlock2D: (input + hidden) / output_scale_factor


class Attention(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.group_norm = nn.GroupNorm(32, c, eps=1e-6)
        self.to_q, self.to_k, self.to_v, self.to_out = (nn.Linear(c, c) for _ in range(4))
        self.scale = 1 / math.sqrt(c)  # one head of c channels

    def forward(self, x):
        b, c, h, w = x.shape
        t = x.view(b, c, h * w).transpose(1, 2)
        t = self.group_norm(t.transpose(1, 2)).transpose(1, 2)
        q, k, v = self.to_q(t), self.to_k(t), self.to_v(t)  # heads = 1: head_to_batch_dim is a reshape
        scores = torch.baddbmm(torch.empty(b, q.shape[1], k.shape[1], dtype=q.dtype), q, k.transpose(-1, -2),
                               beta=0, alpha=self.scale)
        probs = scores.float().softmax(dim=-1).to(q.dtype)
        out = self.to_out(torch.bmm(probs, v))
        return (out.transpose(-1, -2).reshape(b, c, h, w) + x) / 1.0  # / rescale_output_factor


class Encoder(nn.Module):
    def __init__(self, widths=(128, 256, 512, 512)):
        super().__init__()
        self.conv_in = nn.Conv2d(3, widths[0], 3, padding=1)
        self.blocks = nn.ModuleList()
        cin = widths[0]
        for i, cout in enumerate(widths):
            block = nn.Module()
            block.resnets = nn.ModuleList([Resnet(cin, cout), Resnet(cout, cout)])
            block.down = nn.Conv2d(cout, cout, 3, stride=2) if i + 1 < len(widths) else None
            self.blocks.append(block)
            cin = cout
        self.mid = nn.ModuleList([Resnet(cin, cin), Attention(cin), Resnet(cin, cin)])
        self.conv_norm_out = nn.GroupNorm(32, cin, eps=1e-6)
        self.conv_out = nn.Conv2d(cin, 8, 3, padding=1)
        self.quant_conv = nn.Conv2d(8, 8, 1)

    def forward(self, x):
        h = self.conv_in(x)
        for block in self.blocks:
            for r in block.resnets:
                h = r(h)
            if block.down is not None:
                h = block.down(F.pad(h, (0, 1, 0, 1)))
        for m in self.mid:
            h = m(h)
        moments = self.quant_conv(self.conv_out(F.silu(self.conv_norm_out(h))))
        mean, logvar = moments.chunk(2, dim=1)
        logvar = torch.clamp(logvar, -30.0, 20.0)
        std, var = torch.exp(0.5 * logvar), torch.exp(logvar)  # noqa: F841 (diffusers computes both)
        return mean + std * torch.randn(mean.shape, dtype=mean.dtype)


def time_encoder(description, make_encode, label):
    """The timing both VAE baselines share: parse the flags, build `make_encode()` (a function of
    the image to the sampled latents) after seeding, time --iters calls after one warm-up, print."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--iters", type=int, default=2)
    ap.add_argument("--backward", action="store_true", help="forward + backward to the image, as the prior")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    encode = make_encode()
    x = torch.rand(1, 3, a.size, a.size) * 2 - 1
    g = torch.randn(1, 4, a.size // 8, a.size // 8)

    def call():
        if a.backward:
            xi = x.detach().requires_grad_(True)
            (encode(xi) * 0.18215).backward(g)
        else:
            with torch.no_grad():
                encode(x)

    call()  # warm-up
    t0 = time.perf_counter()
    for _ in range(a.iters):
        call()
    s = (time.perf_counter() - t0) / a.iters
    print(f"{label} VAE encoder {a.size}² {'forward+backward' if a.backward else 'forward, no gradient'}: "
          f"{s:.3f} s/call (torch {torch.__version__}, {torch.get_num_threads()} threads)")


def main():
    time_encoder(__doc__.split("\n")[0], lambda: Encoder().eval().requires_grad_(False), "eager")


if __name__ == "__main__":
    main()
