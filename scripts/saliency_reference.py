#!/usr/bin/env python3
"""The stored reference for the saliency model's test (tests/saliency.rs), made once with
onnxruntime, an independent runtime: `python3 scripts/saliency_reference.py` (needs
onnxruntime, numpy and pillow from PyPI).

It writes fixtures/saliency/coffee-320.png, the coffee photo resized by Pillow to the model's
320 x 320 input (so neither side resizes: both read the same pixels), and
fixtures/saliency/coffee-320-d0.png, the model's fused output d0 (after its sigmoid, before any
normalisation) as a 16-bit grey PNG, value x 65535. The input is made as sld makes it
(generate::saliency::input): RGB divided by its largest value, ImageNet mean and deviation.
"""
import os

import numpy as np
import onnxruntime
from PIL import Image

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
SIDE = 320
MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)


def main():
    out_dir = os.path.join(ROOT, "fixtures", "saliency")
    os.makedirs(out_dir, exist_ok=True)
    photo = Image.open(os.path.join(ROOT, "fixtures", "coffee.png")).convert("RGB")
    small = photo.resize((SIDE, SIDE), Image.BILINEAR)
    small.save(os.path.join(out_dir, "coffee-320.png"))
    rgb = np.asarray(small, dtype=np.float32) / 255.0
    rgb = rgb / max(rgb.max(), 1e-6)
    x = ((rgb - MEAN) / STD).transpose(2, 0, 1)[None].astype(np.float32)
    session = onnxruntime.InferenceSession(
        os.path.join(ROOT, "models", "u2netp", "u2netp.onnx"),
        providers=["CPUExecutionProvider"],
    )
    d0 = session.run(None, {session.get_inputs()[0].name: x})[0][0, 0]
    levels = np.round(np.clip(d0, 0.0, 1.0) * 65535.0).astype(np.uint16)
    Image.fromarray(levels).save(os.path.join(out_dir, "coffee-320-d0.png"))
    print(f"d0: min {d0.min():.5f} max {d0.max():.5f} mean {d0.mean():.5f}")


if __name__ == "__main__":
    main()
