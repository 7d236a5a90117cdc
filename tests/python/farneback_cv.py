"""OpenCV's Farnebäck flow on the camera lines stmr renders, for tests/tests/camera_opencv.rs.

Reads JSON on stdin: {"pairs": [[prev, next], ...], "levels", "window", "iterations", "poly_n",
"poly_sigma"} with each line a list of P intensities; writes JSON on stdout: {"flows": [[...], ...]},
the horizontal flow (pixels per frame) of each pair's pixel k.

A ring has no border, and OpenCV's images do: each line is tiled three times side by side and the
middle copy's flow is kept, so every pixel of the ring has the neighbours it has on the ring.
OpenCV's Farnebäck solves for a 2-D displacement, and an image constant along y leaves its y
equations empty: it then returns no flow at all (a line shifted by 2 pixels, one row or 31 equal
rows, gave a median below 1e-9 pixel). So the line gets rows, each the line plus a fixed vertical
texture V(y). Moving the line by d moves that image by (d, 0) exactly, since
I(x − d, y) = L(x − d) + V(y).
"""

import json
import sys

import cv2
import numpy as np

ROWS = 31


def image(line):
    tiled = np.tile(np.asarray(line, dtype=np.float64), 3)
    y = np.arange(ROWS, dtype=np.float64)
    vertical = 0.08 * np.sin(2 * np.pi * y / 9.0) + 0.05 * np.cos(2 * np.pi * y / 5.0 + 1.0)
    img = tiled[None, :] + vertical[:, None]
    return np.clip(img * 255.0, 0.0, 255.0).astype(np.float32)


def main():
    job = json.load(sys.stdin)
    flows = []
    for prev, nxt in job["pairs"]:
        p = len(prev)
        a, b = image(prev), image(nxt)
        flow = cv2.calcOpticalFlowFarneback(
            a.astype(np.uint8),
            b.astype(np.uint8),
            None,
            0.5,
            job["levels"],
            job["window"],
            job["iterations"],
            job["poly_n"],
            job["poly_sigma"],
            0,
        )
        flows.append(flow[ROWS // 2, p : 2 * p, 0].astype(float).tolist())
    json.dump({"flows": flows, "opencv": cv2.__version__}, sys.stdout)


if __name__ == "__main__":
    main()
