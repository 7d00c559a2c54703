#!/usr/bin/env python3
"""Finds the f32 constants of irv_sh::rotate::rotate_l2.

The band-2 constants C2, C2/2 and C3 = C2/(2 sqrt 3) appear in rotate_l2 only paired with
their reciprocals, so they may all be scaled by a common factor lambda (which cancels).
This searches lambda (over f32 values of lambda*C2) for constants whose f32 products with
their f32 reciprocals are 1 to within ~4e-11, so compounding many rotations has no bias.
Prints the constants as rotate_l2 uses them. Run: python3 l2_rotation_constants.py
"""
import math
import struct


def f32(v):
    return struct.unpack("<f", struct.pack("<f", v))[0]


def main():
    c2 = math.sqrt(15 / (4 * math.pi))
    base = struct.unpack("<I", struct.pack("<f", f32(c2)))[0]
    ratio = 1 / (2 * math.sqrt(3))
    best = None
    for k in range(-600_000, 600_000):
        x = struct.unpack("<f", struct.pack("<I", base + k))[0]
        k1 = f32(1.0 / x)
        e1 = abs(x * k1 - 1.0)
        if e1 > 2e-10:
            continue
        c3 = f32(x * ratio)
        k3 = f32(1.0 / (2 * c3))
        err = max(e1, abs(2 * c3 * k3 - 1.0))
        if best is None or err < best[0]:
            best = (err, x, k1, c3, k3)
    err, x, k1, c3, k3 = best
    print(f"lambda = {x / c2!r}, max |constant * reciprocal - 1| = {err:.3e}")
    print(f"C2 = {x!r}\nC3 = {c3!r}\nK1 = {k1!r}\nK3 = {k3!r}")


if __name__ == "__main__":
    main()
