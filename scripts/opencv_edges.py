"""Times OpenCV's structured edge detector (ximgproc) on a folder of images, one thread.

Usage: python opencv_edges.py MODEL.yml IMAGE_FOLDER OUT_FOLDER

MODEL.yml is a forest written by `cargo run --release --example opencv_model`. Each image is
detected once to warm up and then 3 times; the fastest of the 3 counts. The edge maps are
written as 16-bit PNGs (value * 65535), the input of `tod eval-edges`.
"""
import os
import sys
import time

import cv2
import numpy as np


def main():
    model, folder, out = sys.argv[1:4]
    cv2.setNumThreads(1)
    detector = cv2.ximgproc.createStructuredEdgeDetection(model)
    os.makedirs(out, exist_ok=True)
    names = sorted(f for f in os.listdir(folder) if f.lower().endswith((".jpg", ".png")))
    if not names:
        sys.exit(f"{folder}: no .jpg or .png images")
    total = 0.0
    for name in names:
        bgr = cv2.imread(os.path.join(folder, name))
        if bgr is None:
            sys.exit(f"{os.path.join(folder, name)}: cannot read")
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0
        edges = detector.detectEdges(rgb)
        best = float("inf")
        for _ in range(3):
            start = time.perf_counter()
            edges = detector.detectEdges(rgb)
            best = min(best, time.perf_counter() - start)
        total += best
        png = np.clip(np.round(edges * 65535.0), 0, 65535).astype(np.uint16)
        cv2.imwrite(os.path.join(out, os.path.splitext(name)[0] + ".png"), png)
    n = len(names)
    print(
        f"{n} images, OpenCV {cv2.__version__} detectEdges, threads {cv2.getNumThreads()}, "
        f"fastest of 3 per image: mean {total / n * 1e3:.1f} ms ({n / total:.1f} frames/s)"
    )


if __name__ == "__main__":
    main()
