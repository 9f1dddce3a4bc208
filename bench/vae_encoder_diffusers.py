#!/usr/bin/python3
"""The diffusers reference for diffusion_bench's VAE encoder rows (BENCHMARKS.md, issue 30).

diffusers' own AutoencoderKL with the SD 2.1-base VAE's configuration and PyTorch's default random
weights (the time does not depend on them), timed as diffusion_bench times `VAE_encoder_forward`
(encode, then a sample of the posterior) and `VAE_encoder_forward_backward` (the same times the
scaling factor, backpropagated to the image). Run it beside the bench, in the same window, with
the malloc tuning the issue names:

    MALLOC_MMAP_THRESHOLD_=1073741824 MALLOC_TRIM_THRESHOLD_=2147483648 MALLOC_TOP_PAD_=268435456 \\
      python3 bench/vae_encoder_diffusers.py [--size 512] [--threads 2] [--iters 2] [--backward]
    build/bench/diffusion_bench --benchmark_filter='VAE_encoder_forward/512' --iters=2

Prints one line like bench/vae_encoder_eager.py, which stands in for this script where diffusers is
not installed (it is neither in Debian nor reachable here); exits 2 with a message then.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from vae_encoder_eager import time_encoder  # noqa: E402 (the same flags and timing)

try:
    import diffusers
    from diffusers import AutoencoderKL
except ImportError as e:
    print(f"vae_encoder_diffusers.py: diffusers is not installed ({e}); "
          "bench/vae_encoder_eager.py runs the same operators in eager PyTorch", file=sys.stderr)
    sys.exit(2)


def sd21_base_vae():
    """stabilityai/stable-diffusion-2-1-base's vae/config.json, as constructor arguments."""
    return AutoencoderKL(in_channels=3, out_channels=3, down_block_types=("DownEncoderBlock2D",) * 4,
                         up_block_types=("UpDecoderBlock2D",) * 4, block_out_channels=(128, 256, 512, 512),
                         layers_per_block=2, act_fn="silu", latent_channels=4, norm_num_groups=32,
                         sample_size=768)


def main():
    def make_encode():
        vae = sd21_base_vae().eval().requires_grad_(False)
        return lambda x: vae.encode(x).latent_dist.sample()

    time_encoder(__doc__.split("\n")[0], make_encode, f"diffusers {diffusers.__version__}")


if __name__ == "__main__":
    main()
