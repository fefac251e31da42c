"""Deterministic procedural noise: integer lattice hashing, value noise and fractal sums.

Everything here is a pure function of its inputs (no global random state), so textures are
identical in both cameras and in every process, whatever the thread count.
"""

from __future__ import annotations

import numpy as np

_M1 = np.uint32(0x8DA6B343)
_M2 = np.uint32(0xD8163841)
_M3 = np.uint32(0xCB1AB31F)
_MIX1 = np.uint32(0x85EBCA6B)
_MIX2 = np.uint32(0xC2B2AE35)


def hash_to_unit(ix: np.ndarray, iy: np.ndarray, salt: np.ndarray | int, iz: np.ndarray | int = 0) -> np.ndarray:
    """Hash integer lattice coordinates to floats in [0, 1).

    ix, iy, iz: integer arrays (broadcastable); salt: int or integer array, decorrelates uses.
    """
    with np.errstate(over="ignore"):
        h = np.asarray(ix).astype(np.int64).astype(np.uint32) * _M1
        h ^= np.asarray(iy).astype(np.int64).astype(np.uint32) * _M2
        h ^= np.asarray(iz).astype(np.int64).astype(np.uint32) * _M3
        h ^= np.asarray(salt).astype(np.int64).astype(np.uint32)
        h ^= h >> np.uint32(16)
        h *= _MIX1
        h ^= h >> np.uint32(13)
        h *= _MIX2
        h ^= h >> np.uint32(16)
    return h.astype(np.float64) * (1.0 / 4294967296.0)


def value_noise(x: np.ndarray, y: np.ndarray, salt: np.ndarray | int) -> np.ndarray:
    """Smooth 2-D value noise in [0, 1) with unit lattice spacing; x, y in lattice units."""
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = x - x0
    fy = y - y0
    sx = fx * fx * (3.0 - 2.0 * fx)
    sy = fy * fy * (3.0 - 2.0 * fy)
    ix = x0.astype(np.int64)
    iy = y0.astype(np.int64)
    n00 = hash_to_unit(ix, iy, salt)
    n10 = hash_to_unit(ix + 1, iy, salt)
    n01 = hash_to_unit(ix, iy + 1, salt)
    n11 = hash_to_unit(ix + 1, iy + 1, salt)
    top = n00 + sx * (n10 - n00)
    bottom = n01 + sx * (n11 - n01)
    return top + sy * (bottom - top)


def fractal_noise(
    x: np.ndarray,
    y: np.ndarray,
    salt: np.ndarray | int,
    *,
    scale: float,
    octaves: int,
    footprint: np.ndarray | float = 0.0,
    gain: float = 0.5,
) -> np.ndarray:
    """Sum of `octaves` value-noise octaves, zero-mean, roughly in [-0.5, 0.5].

    x, y: surface coordinates in metres; scale: wavelength of the coarsest octave in metres;
    footprint: size of one pixel on the surface in metres. Octaves finer than about four
    footprints fade out, which keeps distant textures from aliasing into noise that differs
    between the two cameras.
    """
    total = np.zeros(np.broadcast(x, y).shape)
    amplitude = 1.0
    norm = 0.0
    wavelength = scale
    for octave in range(octaves):
        weight = np.clip(wavelength / (4.0 * np.asarray(footprint) + 1e-9) - 1.0, 0.0, 1.0)
        octave_noise = value_noise(x / wavelength, y / wavelength, np.asarray(salt) + 7919 * octave)
        total += amplitude * weight * (octave_noise - 0.5)
        norm += amplitude
        amplitude *= gain
        wavelength *= 0.5
    return total / norm * 1.6
