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
_TO_UNIT = 1.0 / 4294967296.0


def _lattice_u32(i: np.ndarray | int) -> np.ndarray:
    """Integer (or integral float) lattice coordinates to uint32 modulo 2**32, via int64 like the hash."""
    i = np.asarray(i)
    if i.dtype != np.int64:
        i = i.astype(np.int64)
    return i.astype(np.uint32)


def _finalise(h: np.ndarray) -> np.ndarray:
    """The hash's avalanche step, in place on uint32 `h`; returns floats in [0, 1)."""
    h ^= h >> np.uint32(16)
    h *= _MIX1
    h ^= h >> np.uint32(13)
    h *= _MIX2
    h ^= h >> np.uint32(16)
    unit = h.astype(np.float64)
    unit *= _TO_UNIT
    return unit


def hash_to_unit(ix: np.ndarray, iy: np.ndarray, salt: np.ndarray | int, iz: np.ndarray | int = 0) -> np.ndarray:
    """Hash integer lattice coordinates to floats in [0, 1).

    ix, iy, iz: integer arrays (broadcastable); salt: int or integer array, decorrelates uses.
    """
    with np.errstate(over="ignore"):
        h = _lattice_u32(ix) * _M1
        h ^= _lattice_u32(iy) * _M2
        if not (np.ndim(iz) == 0 and int(iz) == 0):  # 0 * _M3 == 0: xor-ing it in is a no-op
            h ^= _lattice_u32(iz) * _M3
        h ^= _lattice_u32(salt)
        return _finalise(h)


def value_noise(x: np.ndarray, y: np.ndarray, salt: np.ndarray | int) -> np.ndarray:
    """Smooth 2-D value noise in [0, 1) with unit lattice spacing; x, y in lattice units."""
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = x - x0
    fy = y - y0
    sx = fx * fx * (3.0 - 2.0 * fx)
    sy = fy * fy * (3.0 - 2.0 * fy)
    # The four corner hashes share their terms: (i + 1) * M == i * M + M modulo 2**32.
    with np.errstate(over="ignore"):
        hx0 = _lattice_u32(x0) * _M1
        hy0 = _lattice_u32(y0) * _M2
        hx1 = hx0 + _M1
        hy1 = hy0 + _M2
        s = _lattice_u32(salt)
        h = np.empty((4,) + np.broadcast(hx0, hy0, s).shape, dtype=np.uint32)
        np.bitwise_xor(hx0, hy0, out=h[0])
        np.bitwise_xor(hx1, hy0, out=h[1])
        np.bitwise_xor(hx0, hy1, out=h[2])
        np.bitwise_xor(hx1, hy1, out=h[3])
        h ^= s
        n = _finalise(h)
    n00, n10, n01, n11 = n
    top = n00 + sx * (n10 - n00)
    bottom = n01 + sx * (n11 - n01)
    return top + sy * (bottom - top)


def _fractal_noise_dense(x, y, salt, scale, octaves, footprint, gain) -> np.ndarray:
    """fractal_noise evaluated everywhere (any shapes, non-finite inputs included)."""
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
    # Evaluated per octave only where its weight is non-zero: a zero-weight term adds +-0.0, which
    # leaves the (never negative-zero) sum unchanged, so the result is exactly the dense sum. A
    # weight is non-increasing over the octaves (the wavelength halves exactly), so each octave's
    # points are a subset of the previous octave's.
    x, y, footprint = np.asarray(x), np.asarray(y), np.asarray(footprint)
    shape = np.broadcast(x, y).shape
    plain = x.dtype == y.dtype == np.float64 and footprint.dtype in (np.float64, np.int64)
    if len(shape) != 1 or not plain or not (np.isfinite(x).all() and np.isfinite(y).all()):
        return _fractal_noise_dense(x, y, salt, scale, octaves, footprint, gain)
    x = np.broadcast_to(x, shape)
    y = np.broadcast_to(y, shape)
    salt = np.asarray(salt)
    salt_scalar = salt.ndim == 0
    if not salt_scalar:
        salt = np.broadcast_to(salt, shape)
    fp_scalar = footprint.ndim == 0
    denominator = 4.0 * footprint + 1e-9
    if not fp_scalar:
        denominator = np.broadcast_to(denominator, shape)
    total = np.zeros(shape)
    amplitude = 1.0
    wavelength = scale
    index = None  # None: all points
    for octave in range(octaves):
        if fp_scalar:
            weight = np.clip(wavelength / denominator - 1.0, 0.0, 1.0)
        else:
            d = denominator if index is None else denominator[index]
            weight = np.clip(wavelength / d - 1.0, 0.0, 1.0)
            live = weight != 0
            if not live.all():
                local = np.flatnonzero(live)
                index = local if index is None else index[local]
                weight = weight[local]
        if fp_scalar and weight == 0:
            break
        if index is not None and index.size == 0:
            break
        xs = x if index is None else x[index]
        ys = y if index is None else y[index]
        ss = salt if (salt_scalar or index is None) else salt[index]
        octave_noise = value_noise(xs / wavelength, ys / wavelength, ss + 7919 * octave)
        term = amplitude * weight * (octave_noise - 0.5)
        if index is None:
            total += term
        else:
            total[index] += term
        amplitude *= gain
        wavelength *= 0.5
    norm = 0.0
    amplitude = 1.0
    for _ in range(octaves):  # every octave counts in the normalisation, drawn or not
        norm += amplitude
        amplitude *= gain
    return total / norm * 1.6
