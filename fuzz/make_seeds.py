#!/usr/bin/env python3
"""Writes the seed inputs into fuzz/corpus/TARGET/: the project's real files (cut down where
they are large) and a few small files in the formats' other variants. The checked-in corpus
is these seeds plus what fuzzing found, minimised with `cargo fuzz cmin`; rerun this to put
the seeds back."""

import json
import os
import struct
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "fuzz", "corpus")


def read(rel):
    with open(os.path.join(ROOT, rel), "rb") as f:
        return f.read()


def put(target, name, data):
    d = os.path.join(OUT, target)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def colmap_text():
    sparse = "samples/bunny-small/sparse/0/"
    put("colmap_text", "cameras", b"\x00" + read(sparse + "cameras.txt"))
    params = {
        "SIMPLE_PINHOLE": 3, "PINHOLE": 4, "SIMPLE_RADIAL": 4, "RADIAL": 5,
        "OPENCV": 8, "OPENCV_FISHEYE": 8, "FULL_OPENCV": 12,
    }
    lines = [
        f"{i + 1} {m} 640 480 " + " ".join(["320.5"] * 3 + ["0.01"] * (n - 3))
        for i, (m, n) in enumerate(params.items())
    ]
    put("colmap_text", "cameras-all-models", "\x00" + "\n".join(lines) + "\n")
    # images.txt: the header and the first three images, each with its first 20 points.
    text = read(sparse + "images.txt").decode().splitlines()
    head = [l for l in text[:4] if l.startswith("#")]
    body = [l for l in text if not l.startswith("#")][:6]
    for k in range(1, len(body), 2):
        body[k] = " ".join(body[k].split()[:60])
    put("colmap_text", "images", "\x01" + "\n".join(head + body) + "\n")
    put("colmap_text", "images-no-points",
        "\x01" + "1 1 0 0 0 0 0 0 1 a b.png\n\n2 1 0 0 0 1 2 3 1 c.png\n")
    text = read(sparse + "points3D.txt").decode().splitlines()
    put("colmap_text", "points", "\x02" + "\n".join(text[:40]) + "\n")


def colmap_binary():
    sparse = "worker/tests/fixtures/colmap-fused/sparse/"
    for i, f in enumerate(["cameras.bin", "images.bin", "points3D.bin"]):
        put("colmap_binary", f, bytes([i]) + read(sparse + f))


def transforms_json():
    base = "core/tests/fixtures/transforms/"
    for name, rel in [
        ("blender-synthetic", "blender-synthetic/transforms_train.json"),
        ("instant-ngp", "instant-ngp/transforms.json"),
        ("nerfstudio", "nerfstudio/transforms.json"),
        ("ns-process-data", "nerfstudio/ns-process-data/transforms.json"),
    ]:
        doc = json.loads(read(base + rel))
        doc["frames"] = doc["frames"][:3]
        put("transforms_json", name, json.dumps(doc, indent=1))
    # Per-frame intrinsics, a fisheye camera, masks, and a 3×4 matrix.
    doc = {
        "camera_model": "OPENCV_FISHEYE", "w": 64.0, "h": 48, "fl_x": 50, "k1": 0.1, "k4": 0.01,
        "frames": [
            {"file_path": "images/a.png", "mask_path": "./masks/a.png", "cx": 30, "fl_y": 51,
             "transform_matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 2]]},
            {"file_path": "./img", "camera_model": "PINHOLE", "camera_angle_y": 0.7,
             "transform_matrix": [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 2], [0, 0, 0, 1]]},
        ],
    }
    put("transforms_json", "fisheye-per-frame", json.dumps(doc))


def ply_header(fmt, elements):
    s = f"ply\nformat {fmt} 1.0\ncomment written by comvs\n"
    for name, count, props in elements:
        s += f"element {name} {count}\n" + "".join(f"property {p}\n" for p in props)
    return (s + "end_header\n").encode()


def fused_ply_vis():
    fx = "worker/tests/fixtures/colmap-fused/"
    put("fused_ply_vis", "fused.ply", b"\x00" + read(fx + "fused.ply"))
    put("fused_ply_vis", "fused.ply.vis", b"\x01" + read(fx + "fused.ply.vis"))
    put("fused_ply_vis", "ascii-mesh", b"\x00" + ply_header("ascii", [
        ("vertex", 3, ["float x", "float y", "float z", "uchar red", "uchar green", "uchar blue"]),
        ("face", 1, ["list uchar int vertex_indices"]),
    ]) + b"0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 0 0 255\n3 0 1 2\n")
    body = struct.pack(">B3i", 3, 0, 1, 2) + b"".join(
        struct.pack(">3d3h", x, y, z, 1, 2, 3) for x, y, z in [(0, 0, 0), (1, 0, 0), (0, 1, 0)])
    put("fused_ply_vis", "big-endian", b"\x00" + ply_header("binary_big_endian", [
        ("face", 1, ["list uchar int vertex_indices"]),
        ("vertex", 3, ["double x", "double y", "double z", "short nx", "short ny", "short nz"]),
    ]) + body)
    put("fused_ply_vis", "vis-small",
        b"\x01" + struct.pack("<Q", 3) + struct.pack("<I", 2) + struct.pack("<2I", 0, 4)
        + struct.pack("<I", 0) + struct.pack("<I", 1) + struct.pack("<I", 7))


def gaussian_ply():
    for degree in [0, 1, 3]:
        k = (degree + 1) ** 2
        props = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
        props += [f"f_rest_{i}" for i in range(3 * (k - 1))]
        props += ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
        n = 2
        body = b"".join(
            struct.pack(f"<{len(props)}f", *[(i + j) * 0.125 for j in range(len(props))])
            for i in range(n))
        put("gaussian_ply", f"degree{degree}",
            ply_header("binary_little_endian", [("vertex", n, [f"float {p}" for p in props])])
            + body)
    props = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1",
             "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    put("gaussian_ply", "ascii-degree0",
        ply_header("ascii", [("vertex", 1, [f"float {p}" for p in props])])
        + (" ".join(["0.5"] * len(props)) + "\n").encode())


def pfm():
    w, h = 3, 2
    put("pfm", "depth-le", f"Pf\n{w} {h}\n-1.0\n".encode()
        + struct.pack(f"<{w * h}f", *[i * 0.5 for i in range(w * h)]))
    put("pfm", "normals-be", f"PF\n{w} {h}\n1.0\n".encode()
        + struct.pack(f">{w * h * 3}f", *[i * 0.25 - 1 for i in range(w * h * 3)]))


def content_range():
    for i, s in enumerate(["bytes 0-99/100", "bytes */100", "bytes 100-199/1000",
                           "bytes 0-0/1", "bytes 18446744073709551614-18446744073709551614/18446744073709551615"]):
        put("content_range", f"seed{i}", s)


def relative_path():
    for i, s in enumerate(["images/0001.png", "sparse/0/cameras.txt", "a b/c-d_e.JPG", "x..y",
                           "..x", "é/ü.png", "../x", "a/./b", "C:/x.png", "a\\b", "a//b"]):
        put("relative_path", f"seed{i}", s)


if __name__ == "__main__":
    for f in [colmap_text, colmap_binary, transforms_json, fused_ply_vis, gaussian_ply, pfm,
              content_range, relative_path]:
        f()
    print("seeds written to", OUT, file=sys.stderr)
