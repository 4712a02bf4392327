#!/usr/bin/env python3
"""Build a Stable-Diffusion-1.x-shaped diffusers pipeline from random weights, offline.

Nothing is downloaded: the UNet, the VAE and the CLIP text encoder are made from their configs
with seeded random weights, and the CLIP tokenizer from a small vocabulary written here (single
letters, as CLIP's byte-pair encoder falls back to, so any lower-case prompt tokenizes). The
directory it writes is what `StableDiffusionPipeline.from_pretrained` reads, so
`scripts/export_sds.py --model DIR` runs on it exactly as on downloaded weights.

    python scripts/random_sd_pipeline.py --shape tiny --out tiny-sd     # the tests' pipeline
    python scripts/random_sd_pipeline.py --shape sd15 --out sd15-shape  # SD 1.5's real UNet

`tiny`: a 2-level UNet (32/64 channels, 32-px latents), a 2-level VAE (64-px images), a
2-layer text encoder of width 32 — seconds to build and to step on a CPU. `sd15`: the UNet and
VAE of Stable Diffusion 1.5 at their real sizes (860 M and 84 M parameters; 64² latents from
512² images) and its text encoder's 12 layers (85 M parameters: the vocabulary is the 54
letters here, not CLIP's 49,408), to measure what one step really costs.

With `--reference IMAGE.png` it also writes, beside the pipeline, `reference-image.npy` (the
image as the encoder's input, [1, 3, S, S] in [-1, 1] at the model's resolution S) and
`reference-latents.npy` (diffusers' own `vae.encode(image).latent_dist.mean` times the
scaling factor), so an exported encoder can be checked against diffusers itself.
"""

import argparse
import json
import pathlib

import numpy
import torch

LETTERS = "abcdefghijklmnopqrstuvwxyz"
SPECIAL = ["<|startoftext|>", "<|endoftext|>"]


def write_tokenizer(directory):
    """A CLIP tokenizer whose vocabulary is the letters, alone and word-final, and no merges."""
    from transformers import CLIPTokenizer

    tokens = list(LETTERS) + [c + "</w>" for c in LETTERS] + SPECIAL
    tokenizer = CLIPTokenizer(vocab={t: i for i, t in enumerate(tokens)}, merges=[])
    tokenizer.model_max_length = 77
    tokenizer.save_pretrained(str(directory))
    return tokenizer


# What both shapes share: SD 1.x's 4-channel latents, CLIP's 77 positions, groups of 32.
UNET = dict(in_channels=4, out_channels=4, attention_head_dim=8, norm_num_groups=32)
VAE = dict(in_channels=3, out_channels=3, latent_channels=4, norm_num_groups=32)
TEXT = dict(max_position_embeddings=77)

SHAPES = {
    "tiny": {
        "unet": dict(
            sample_size=32,
            layers_per_block=1,
            block_out_channels=(32, 64),
            down_block_types=("CrossAttnDownBlock2D", "DownBlock2D"),
            up_block_types=("UpBlock2D", "CrossAttnUpBlock2D"),
            cross_attention_dim=32,
        ),
        "vae": dict(
            block_out_channels=(32, 64),
            down_block_types=("DownEncoderBlock2D",) * 2,
            up_block_types=("UpDecoderBlock2D",) * 2,
            sample_size=64,
        ),
        "text": dict(
            hidden_size=32, intermediate_size=37, num_attention_heads=4, num_hidden_layers=2
        ),
    },
    # Stable Diffusion 1.5's configs (unet/config.json, vae/config.json,
    # text_encoder/config.json of the published pipeline), written out.
    "sd15": {
        "unet": dict(
            sample_size=64,
            layers_per_block=2,
            block_out_channels=(320, 640, 1280, 1280),
            down_block_types=("CrossAttnDownBlock2D",) * 3 + ("DownBlock2D",),
            up_block_types=("UpBlock2D",) + ("CrossAttnUpBlock2D",) * 3,
            cross_attention_dim=768,
        ),
        "vae": dict(
            block_out_channels=(128, 256, 512, 512),
            down_block_types=("DownEncoderBlock2D",) * 4,
            up_block_types=("UpDecoderBlock2D",) * 4,
            layers_per_block=2,
            sample_size=512,
        ),
        "text": dict(
            hidden_size=768,
            intermediate_size=3072,
            num_attention_heads=12,
            num_hidden_layers=12,
            hidden_act="quick_gelu",
        ),
    },
}


def components(shape, vocab_size):
    from diffusers import AutoencoderKL, UNet2DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel

    config = SHAPES[shape]
    # The tokenizer's <|startoftext|> and <|endoftext|> are its last two entries.
    text = CLIPTextConfig(
        vocab_size=vocab_size,
        bos_token_id=vocab_size - 2,
        eos_token_id=vocab_size - 1,
        pad_token_id=vocab_size - 1,
        **TEXT,
        **config["text"],
    )
    unet = UNet2DConditionModel(**UNET, **config["unet"])
    vae = AutoencoderKL(**VAE, **config["vae"])
    return unet.eval(), vae.eval(), CLIPTextModel(text).eval()


def reference(pipe, image_path, out):
    """The encoder's input and diffusers' own latents for one image."""
    from PIL import Image

    size = pipe.unet.config.sample_size * pipe.vae_scale_factor
    rgb = Image.open(image_path).convert("RGB").resize((size, size), Image.BILINEAR)
    x = torch.from_numpy(numpy.asarray(rgb, dtype=numpy.float32) / 127.5 - 1.0)
    x = x.permute(2, 0, 1).unsqueeze(0).contiguous()
    with torch.no_grad():
        latents = pipe.vae.encode(x).latent_dist.mean * pipe.vae.config.scaling_factor
    numpy.save(out / "reference-image.npy", x.numpy())
    numpy.save(out / "reference-latents.npy", latents.numpy())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shape", choices=list(SHAPES), default="tiny")
    parser.add_argument("--out", required=True, type=pathlib.Path)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reference", type=pathlib.Path, help="an image to encode with diffusers")
    args = parser.parse_args()

    from diffusers import PNDMScheduler, StableDiffusionPipeline

    torch.manual_seed(args.seed)
    tokenizer = write_tokenizer(args.out / "tokenizer")
    unet, vae, text_encoder = components(args.shape, len(tokenizer))
    scheduler = PNDMScheduler(
        beta_start=0.00085,
        beta_end=0.012,
        beta_schedule="scaled_linear",
        num_train_timesteps=1000,
        skip_prk_steps=True,
        set_alpha_to_one=False,
        steps_offset=1,
    )
    pipe = StableDiffusionPipeline(
        vae=vae,
        text_encoder=text_encoder,
        tokenizer=tokenizer,
        unet=unet,
        scheduler=scheduler,
        safety_checker=None,
        feature_extractor=None,
        requires_safety_checker=False,
    )
    pipe.save_pretrained(str(args.out))
    if args.reference:
        reference(pipe, args.reference, args.out)
    print(f"wrote {args.out}: a {args.shape} Stable Diffusion 1.x pipeline, random weights")


if __name__ == "__main__":
    main()
