#!/usr/bin/env python3
"""Export a Stable Diffusion model for `sld generate --prompt "…" --sds-model DIR`.

Run it on your own machine, where the weights are (nothing is downloaded by sld, ever):

    pip install torch==2.15.0 diffusers transformers numpy
    python scripts/export_sds.py --model runwayml/stable-diffusion-v1-5 \
        --prompt "a single line drawing of a cat" --out cat-model

It writes the files sld's `generate::sds` module documents:
  encoder.pt        TorchScript: image [B, 3, H, W] in [-1, 1] -> scaled VAE latents
                    (resized to the model's resolution inside, so any H, W work)
  unet.pt           TorchScript: (x_t [B, C, h, w], t [B] int64, context [B, L, D]) -> noise
  embeddings.npy    float32 [2, L, D]: the empty prompt's and the prompt's text embeddings
  alphas_cumprod.npy float32 [1000]: the scheduler's cumulative alphas
  prompt.txt        the prompt, so sld can refuse a mismatched directory

Stable Diffusion 1.x and 2.x pipelines (a UNet conditioned on one text encoder) are supported.
The paper used SD 3.5 with a depth ControlNet and a LoRA; exporting those needs a different
wrapper around the transformer (pooled and T5 embeddings), not written yet.
"""

import argparse
import pathlib

import numpy
import torch


class Encoder(torch.nn.Module):
    def __init__(self, vae, size):
        super().__init__()
        self.vae = vae
        self.size = size
        self.scale = float(vae.config.scaling_factor)

    def forward(self, image):
        x = torch.nn.functional.interpolate(
            image, size=(self.size, self.size), mode="bilinear", align_corners=False
        )
        return self.vae.encode(x).latent_dist.mean * self.scale


class Unet(torch.nn.Module):
    def __init__(self, unet):
        super().__init__()
        self.unet = unet

    def forward(self, x_t, t, context):
        return self.unet(x_t, t, encoder_hidden_states=context).sample


def embed(pipe, text):
    tokens = pipe.tokenizer(
        text,
        padding="max_length",
        max_length=pipe.tokenizer.model_max_length,
        truncation=True,
        return_tensors="pt",
    )
    with torch.no_grad():
        return pipe.text_encoder(tokens.input_ids)[0]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True, help="diffusers model id or local path")
    parser.add_argument("--prompt", required=True)
    parser.add_argument("--out", required=True, type=pathlib.Path)
    args = parser.parse_args()

    from diffusers import StableDiffusionPipeline

    pipe = StableDiffusionPipeline.from_pretrained(args.model, torch_dtype=torch.float32)
    pipe = pipe.to("cpu")
    size = pipe.unet.config.sample_size * pipe.vae_scale_factor
    channels = pipe.unet.config.in_channels
    latent = pipe.unet.config.sample_size
    args.out.mkdir(parents=True, exist_ok=True)

    context = torch.cat([embed(pipe, ""), embed(pipe, args.prompt)], 0)
    encoder = torch.jit.trace(Encoder(pipe.vae, size).eval(), torch.zeros(1, 3, 128, 128))
    unet = torch.jit.trace(
        Unet(pipe.unet).eval(),
        (
            torch.zeros(2, channels, latent, latent),
            torch.tensor([500, 500], dtype=torch.int64),
            context,
        ),
    )
    encoder.save(str(args.out / "encoder.pt"))
    unet.save(str(args.out / "unet.pt"))
    numpy.save(args.out / "embeddings.npy", context.numpy().astype("float32"))
    numpy.save(
        args.out / "alphas_cumprod.npy",
        pipe.scheduler.alphas_cumprod.numpy().astype("float32"),
    )
    (args.out / "prompt.txt").write_text(args.prompt + "\n")
    print(f"wrote {args.out}: encoder.pt unet.pt embeddings.npy alphas_cumprod.npy prompt.txt")


if __name__ == "__main__":
    main()
