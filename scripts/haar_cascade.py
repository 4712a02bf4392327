#!/usr/bin/env python3
"""Converts an OpenCV Haar cascade (the XML of opencv-python's cv2/data) to the JSON that
sld's face finder reads (generate::subject::faces), keeping every number as OpenCV wrote it:

    pip download --no-deps opencv-python-headless==4.10.0.84    # 5.x no longer ships them
    unzip -j opencv_python_headless-*.whl cv2/data/haarcascade_frontalface_alt2.xml \
        cv2/data/haarcascade_profileface.xml
    python3 scripts/haar_cascade.py haarcascade_frontalface_alt2.xml \
        models/haar/frontalface_alt2.json
    python3 scripts/haar_cascade.py haarcascade_profileface.xml models/haar/profileface.json

The JSON holds the window size, and per stage its threshold and weak classifiers (each a
small tree: nodes [left, right, feature, threshold], a child <= 0 naming leaf -child, and its
leaf values), and per feature its rectangles [x, y, w, h, weight]. The cascade's licence (the
Intel License Agreement, in the XML's header comment) goes with it: models/haar/README.md.

With --reference it instead writes what OpenCV itself (opencv-python-headless 4.10, PyPI)
finds with each cascade on the fixture photos and their mirror images — detectMultiScale
with scaleFactor 1.1, minNeighbors 3, minSize 40 x 40 on the grey image — the independent
word tests/faces.rs checks sld's evaluation against:

    python3 scripts/haar_cascade.py --reference haarcascade_frontalface_alt2.xml \
        haarcascade_profileface.xml fixtures/faces/opencv-haar.json
"""
import json
import sys
import xml.etree.ElementTree as ET


def numbers(text):
    return [float(v) for v in text.split()]


def main(src, dst):
    cascade = ET.parse(src).getroot().find("cascade")
    if cascade.findtext("featureType").strip() != "HAAR":
        sys.exit(f"{src}: not a Haar cascade")
    stages = []
    for stage in cascade.find("stages"):
        weak = []
        for classifier in stage.find("weakClassifiers"):
            raw = numbers(classifier.findtext("internalNodes"))
            nodes = [
                [int(raw[i]), int(raw[i + 1]), int(raw[i + 2]), raw[i + 3]]
                for i in range(0, len(raw), 4)
            ]
            weak.append({"nodes": nodes, "leaves": numbers(classifier.findtext("leafValues"))})
        stages.append({"threshold": float(stage.findtext("stageThreshold")), "weak": weak})
    features = []
    for feature in cascade.find("features"):
        if feature.findtext("tilted", "0").strip() not in ("0", ""):
            sys.exit(f"{src}: tilted features are not supported")
        features.append([numbers(r.text) for r in feature.find("rects")])
    out = {
        "source": src.split("/")[-1],
        "width": int(cascade.findtext("width")),
        "height": int(cascade.findtext("height")),
        "stages": stages,
        "features": features,
    }
    with open(dst, "w") as f:
        json.dump(out, f, separators=(",", ":"))
        f.write("\n")


PHOTOS = ["astronaut", "camera", "chelsea", "coffee", "eagle", "jet", "parrots"]
MIN_SIDE = 40


def reference(srcs, dst):
    import cv2

    out = {
        "opencv": cv2.__version__,
        "scale_factor": 1.1,
        "min_neighbours": 3,
        "min_side": MIN_SIDE,
        "cascades": {},
    }
    for src in srcs:
        cascade = cv2.CascadeClassifier(src)
        faces = {}
        for name in PHOTOS:
            grey = cv2.imread(f"fixtures/{name}.png", cv2.IMREAD_GRAYSCALE)
            for suffix, image in [("", grey), (" (mirrored)", cv2.flip(grey, 1))]:
                found = cascade.detectMultiScale(image, 1.1, 3, minSize=(MIN_SIDE, MIN_SIDE))
                faces[f"{name}.png{suffix}"] = [[int(v) for v in f] for f in found]
        out["cascades"][src.split("/")[-1]] = faces
    with open(dst, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    if sys.argv[1] == "--reference":
        reference(sys.argv[2:-1], sys.argv[-1])
    else:
        main(sys.argv[1], sys.argv[2])
