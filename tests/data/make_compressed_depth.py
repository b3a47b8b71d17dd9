#!/usr/bin/env python3
"""Writes compressed_depth_image_transport payloads with the published formula, independently
of physquant: a 12-byte ConfigHeader (int32 format, float32 depthParam[2], little endian),
then a 16-bit grayscale PNG.

- "32FC1; compressedDepth": the PNG holds quantised inverse depth,
  v = depthQuantA / depth + depthQuantB (0 = invalid), with
  depthQuantA = q * (q + 1), depthQuantB = 1 - depthQuantA / depth_max
  (q = depth_quantization = 100, depth_max = 10 m, the transport's defaults).
- "16UC1; compressedDepth": the PNG holds millimetres; the header's parameters are unused.

Also writes the depths (metres, 0 = invalid) each payload encodes, as JSON.
Run from this folder: python3 make_compressed_depth.py
"""
import json, struct, zlib

W, H = 8, 6
# Depths in metres: a ramp from 0.3 m to 9 m, with invalid pixels (0) in a column.
depth = [[0.0 if x == 5 else round(0.3 + (y * W + x) * (8.7 / (W * H - 1)), 4) for x in range(W)] for y in range(H)]

def png16(rows):
    raw = b"".join(b"\x00" + b"".join(struct.pack(">H", v) for v in row) for row in rows)
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", len(rows[0]), len(rows), 16, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")

INV_DEPTH = 0
q, depth_max = 100.0, 10.0
a = q * (q + 1.0)
b = 1.0 - a / depth_max
a32, b32 = struct.unpack("<ff", struct.pack("<ff", a, b))  # as the float32 header holds them
inv = [[0 if d == 0 else min(65535, int(a32 / d + b32)) for d in row] for row in depth]
with open("compressed_depth_32fc1.bin", "wb") as f:
    f.write(struct.pack("<iff", INV_DEPTH, a32, b32) + png16(inv))
# What the 32FC1 payload decodes to by the formula depth = A / (v - B).
decoded32 = [[0.0 if v == 0 else a32 / (v - b32) for v in row] for row in inv]

mm = [[int(round(d * 1000)) for d in row] for row in depth]
with open("compressed_depth_16uc1.bin", "wb") as f:
    f.write(struct.pack("<iff", INV_DEPTH, 0.0, 0.0) + png16(mm))

with open("compressed_depth.json", "w") as f:
    json.dump({"width": W, "height": H, "depth_m": depth, "decoded_32fc1_m": decoded32,
               "depth_quant_a": a32, "depth_quant_b": b32}, f, indent=1)
