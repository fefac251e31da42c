"""The procedural city: a Manhattan grid of blocks, each a raised sidewalk slab carrying buildings,
street furniture and trees, with cars parked along its kerbs.

World frame: x east, y north, z up, metres; the ground (asphalt) is the plane z = 0. Road centre
lines run along x = k * BLOCK_PITCH and y = k * BLOCK_PITCH. Every block is generated from its own
seeded numpy Generator, keyed by (world seed, block i, block j), so any part of the infinite city is
reproducible without generating the rest.

Geometry is a flat table of primitives, each described by its axis-aligned bounding box:
a box is the box itself, a cylinder (axis along x, y or z) fills the box along its axis with a
circular section, a sphere is inscribed in its (cubic) box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BLOCK_PITCH = 70.0  # m between parallel road centre lines
ROAD_WIDTH = 12.0  # m kerb to kerb: two 3.5 m lanes and two 2.5 m parking lanes
KERB_HEIGHT = 0.15  # m, the sidewalk slab height
SIDEWALK_WIDTH = 3.0  # m paved strip along the kerb; the rest of the slab is lawn
LANE_OFFSET = 1.8  # m, the ego vehicle drives this far right of the centre line

BOX, CYLINDER, SPHERE = 0, 1, 2

# Materials (the shading code in materials.py dispatches on these).
SIDEWALK, FACADE, CAR_PAINT, CAR_GLASS, TYRE, METAL, SIGN_FACE, BARK, FOLIAGE = range(1, 10)
GROUND = 0  # the plane z = 0, not in the primitive table
N_PARAMS = 8  # per-primitive material parameters: r, g, b, style, p4, p5, p6, salt


@dataclass(frozen=True)
class Primitives:
    """A table of N primitives.

    lo, hi: (N, 3) bounding-box corners in world metres; kind: (N,) BOX / CYLINDER / SPHERE;
    axis: (N,) cylinder axis 0, 1, 2 (ignored otherwise); material: (N,) material id;
    params: (N, N_PARAMS) material parameters.
    """

    lo: np.ndarray
    hi: np.ndarray
    kind: np.ndarray
    axis: np.ndarray
    material: np.ndarray
    params: np.ndarray

    def __len__(self) -> int:
        return int(self.lo.shape[0])

    @staticmethod
    def concatenate(parts: list[Primitives]) -> Primitives:
        parts = [p for p in parts if len(p)]
        if not parts:
            return _empty()
        return Primitives(
            lo=np.concatenate([p.lo for p in parts]),
            hi=np.concatenate([p.hi for p in parts]),
            kind=np.concatenate([p.kind for p in parts]),
            axis=np.concatenate([p.axis for p in parts]),
            material=np.concatenate([p.material for p in parts]),
            params=np.concatenate([p.params for p in parts]),
        )

    def subset(self, index: np.ndarray) -> Primitives:
        index = np.asarray(index)
        if index.dtype == bool:
            index = np.flatnonzero(index)
        columns = (self.lo, self.hi, self.kind, self.axis, self.material, self.params)
        return Primitives(*(take_rows(a, index) for a in columns))


def take_rows(array: np.ndarray, index: np.ndarray) -> np.ndarray:
    """array[index] for an integer index array: the same copy, several times faster for 2-D rows."""
    return np.take(array, index, axis=0)


def put_rows(out: np.ndarray, index: np.ndarray, values: np.ndarray | float) -> None:
    """out[index] = values for an integer index array (values broadcast to (len(index), ...)), writing
    the rows of a C-contiguous 2-D float array as single items, which is several times faster."""
    if out.ndim == 2 and out.flags.c_contiguous and out.shape[1] > 0:
        values = np.broadcast_to(np.asarray(values, dtype=out.dtype), (len(index), out.shape[1]))
        row = np.dtype((np.void, out.dtype.itemsize * out.shape[1]))
        np.put(out.view(row).reshape(-1), index, np.ascontiguousarray(values).view(row).reshape(-1))
    else:
        out[index] = values


def _empty() -> Primitives:
    return Primitives(
        np.zeros((0, 3)),
        np.zeros((0, 3)),
        np.zeros(0, np.int8),
        np.zeros(0, np.int8),
        np.zeros(0, np.int16),
        np.zeros((0, N_PARAMS)),
    )


class _Builder:
    """Collects primitives of one block; rows are appended, then frozen into a Primitives table."""

    def __init__(self) -> None:
        self.rows: list[tuple] = []

    def box(self, lo, hi, material: int, params) -> None:
        self.rows.append((lo, hi, BOX, 0, material, params))

    def cylinder(self, axis: int, centre, radius: float, start: float, end: float, material: int, params) -> None:
        lo = np.array(centre, dtype=float) - radius
        hi = np.array(centre, dtype=float) + radius
        lo[axis], hi[axis] = start, end
        self.rows.append((lo, hi, CYLINDER, axis, material, params))

    def sphere(self, centre, radius: float, material: int, params) -> None:
        c = np.array(centre, dtype=float)
        self.rows.append((c - radius, c + radius, SPHERE, 0, material, params))

    def build(self) -> Primitives:
        if not self.rows:
            return _empty()
        lo, hi, kind, axis, material, params = zip(*self.rows)
        table = np.zeros((len(params), N_PARAMS))
        for row, p in enumerate(params):
            table[row, : len(p)] = p
        return Primitives(
            np.array(lo, dtype=float),
            np.array(hi, dtype=float),
            np.array(kind, np.int8),
            np.array(axis, np.int8),
            np.array(material, np.int16),
            table,
        )


_FACADE_COLOURS = np.array(
    [
        [0.55, 0.25, 0.17],  # red brick
        [0.45, 0.30, 0.22],  # brown brick
        [0.75, 0.68, 0.55],  # sandstone plaster
        [0.70, 0.70, 0.68],  # grey plaster
        [0.80, 0.75, 0.62],  # cream plaster
        [0.42, 0.43, 0.45],  # concrete
        [0.62, 0.48, 0.36],  # ochre
    ]
)
_CAR_COLOURS = np.array(
    [
        [0.6, 0.05, 0.04],
        [0.05, 0.12, 0.45],
        [0.8, 0.8, 0.8],
        [0.05, 0.05, 0.05],
        [0.35, 0.36, 0.38],
        [0.1, 0.3, 0.12],
        [0.7, 0.55, 0.1],
        [0.5, 0.52, 0.55],
    ]
)


def block_bounds(i: int, j: int) -> tuple[float, float, float, float]:
    """Slab extent (x0, x1, y0, y1) in metres of block (i, j), between centre lines i, i+1 and j, j+1."""
    half = ROAD_WIDTH / 2
    return i * BLOCK_PITCH + half, (i + 1) * BLOCK_PITCH - half, j * BLOCK_PITCH + half, (j + 1) * BLOCK_PITCH - half


def block_primitives(seed: int, i: int, j: int) -> Primitives:
    """All primitives of block (i, j) of the city of `seed`, including the cars parked along its kerbs."""
    rng = np.random.default_rng([seed, 1 << 20, i + (1 << 30), j + (1 << 30)])
    x0, x1, y0, y1 = block_bounds(i, j)
    b = _Builder()
    b.box((x0, y0, 0.0), (x1, y1, KERB_HEIGHT), SIDEWALK, (0.5, 0.5, 0.5, 0, x0, x1, y0, y1))
    # The four sides, each as (origin on the kerb line, unit direction along it, inward normal).
    sides = [
        (np.array([x0, y0]), np.array([1.0, 0.0]), np.array([0.0, 1.0]), x1 - x0),
        (np.array([x1, y1]), np.array([-1.0, 0.0]), np.array([0.0, -1.0]), x1 - x0),
        (np.array([x1, y0]), np.array([0.0, 1.0]), np.array([-1.0, 0.0]), y1 - y0),
        (np.array([x0, y1]), np.array([0.0, -1.0]), np.array([1.0, 0.0]), y1 - y0),
    ]
    for side, (origin, along, inward, length) in enumerate(sides):
        _facades(b, rng, origin, along, inward, length, corner_margin=1.0 if side < 2 else 17.0)
        _street_furniture(b, rng, origin, along, inward, length)
        _parked_cars(b, rng, origin, along, inward, length)
    return b.build()


def _rect(origin, along, inward, s0, s1, d0, d1, z0, z1):
    """Axis-aligned box spanning [s0, s1] along a side and [d0, d1] inward from its kerb line."""
    p = [origin + along * s + inward * d for s in (s0, s1) for d in (d0, d1)]
    p = np.array(p)
    return (p[:, 0].min(), p[:, 1].min(), z0), (p[:, 0].max(), p[:, 1].max(), z1)


def _facades(b: _Builder, rng, origin, along, inward, length, corner_margin: float) -> None:
    s = corner_margin + rng.uniform(0.0, 4.0)
    while s < length - corner_margin - 6.0:
        width = min(rng.uniform(8.0, 24.0), length - corner_margin - s)
        setback = rng.uniform(SIDEWALK_WIDTH - 0.5, 9.0)
        depth = rng.uniform(8.0, 15.0)
        height = rng.uniform(5.0, 19.0)
        colour = _FACADE_COLOURS[rng.integers(len(_FACADE_COLOURS))] * rng.uniform(0.85, 1.1)
        style = 0 if colour[0] - colour[2] > 0.2 and rng.random() < 0.8 else 1  # 0 brick, 1 plaster
        window_pitch = rng.uniform(2.4, 3.6)
        floor_height = rng.uniform(2.9, 3.4)
        door_every = int(rng.integers(3, 7))
        lo, hi = _rect(origin, along, inward, s, s + width, setback, setback + depth, KERB_HEIGHT, KERB_HEIGHT + height)
        b.box(lo, hi, FACADE, (*colour, style, window_pitch, floor_height, door_every, rng.integers(1 << 30)))
        s += width
        if rng.random() < 0.35:
            s += rng.uniform(2.0, 9.0)  # a gap between buildings: a depth discontinuity to the yard behind


def _street_furniture(b: _Builder, rng, origin, along, inward, length) -> None:
    s = rng.uniform(2.0, 10.0)
    while s < length - 2.0:
        kind = rng.choice(4, p=[0.3, 0.3, 0.3, 0.1])
        xy = origin + along * s
        if kind == 0:  # street lamp: a thin tall pole
            c = xy + inward * 0.5
            b.cylinder(
                2,
                (c[0], c[1], 0.0),
                rng.uniform(0.05, 0.075),
                KERB_HEIGHT,
                rng.uniform(5.0, 7.5),
                METAL,
                (0.45, 0.46, 0.48, 0, 0, 0, 0, rng.integers(1 << 30)),
            )
        elif kind == 1:  # traffic sign: a very thin post and a plate facing the traffic
            c = xy + inward * 0.4
            top = rng.uniform(2.2, 2.9)
            b.cylinder(
                2,
                (c[0], c[1], 0.0),
                rng.uniform(0.03, 0.04),
                KERB_HEIGHT,
                top,
                METAL,
                (0.55, 0.56, 0.58, 0, 0, 0, 0, rng.integers(1 << 30)),
            )
            axis = 0 if abs(along[0]) > 0.5 else 1
            sign_style = int(rng.integers(3))
            if rng.random() < 0.6:  # round sign: a short cylinder along the road direction
                centre = [c[0], c[1], top + 0.3]
                centre[axis] += 0.05 * np.sign(along[axis])
                b.cylinder(
                    axis,
                    centre,
                    0.3,
                    centre[axis] - 0.015,
                    centre[axis] + 0.015,
                    SIGN_FACE,
                    (0, 0, 0, sign_style, 0, 0, 0, rng.integers(1 << 30)),
                )
            else:  # rectangular plate
                lo = np.array([c[0] - 0.3, c[1] - 0.3, top - 0.05])
                hi = np.array([c[0] + 0.3, c[1] + 0.3, top + 0.55])
                lo[axis], hi[axis] = c[axis] + 0.04, c[axis] + 0.07
                if along[axis] < 0:
                    lo[axis], hi[axis] = c[axis] - 0.07, c[axis] - 0.04
                b.box(lo, hi, SIGN_FACE, (0, 0, 0, 3 + sign_style % 2, 0, 0, 0, rng.integers(1 << 30)))
        elif kind == 2:  # tree in the verge
            c = xy + inward * rng.uniform(1.3, 2.2)
            trunk_r = rng.uniform(0.1, 0.2)
            trunk_h = rng.uniform(2.0, 3.5)
            b.cylinder(
                2,
                (c[0], c[1], 0.0),
                trunk_r,
                KERB_HEIGHT,
                trunk_h,
                BARK,
                (0.30, 0.22, 0.15, 0, 0, 0, 0, rng.integers(1 << 30)),
            )
            crown = rng.uniform(1.2, 2.4)
            green = np.array([0.12, 0.28, 0.08]) * rng.uniform(0.8, 1.3)
            b.sphere((c[0], c[1], trunk_h + 0.7 * crown), crown, FOLIAGE, (*green, 0, 0, 0, 0, rng.integers(1 << 30)))
        else:  # bollard
            c = xy + inward * 0.35
            b.cylinder(
                2, (c[0], c[1], 0.0), 0.07, KERB_HEIGHT, 1.0, METAL, (0.2, 0.2, 0.22, 0, 0, 0, 0, rng.integers(1 << 30))
            )
        s += rng.uniform(4.0, 15.0)


def _parked_cars(b: _Builder, rng, origin, along, inward, length) -> None:
    s = rng.uniform(3.0, 8.0)
    while s < length - 8.0:
        car_length = rng.uniform(3.9, 4.7)
        if rng.random() < 0.55:
            _car(b, rng, origin, along, inward, s, car_length)
        s += car_length + rng.uniform(1.0, 4.0)


def _car(b: _Builder, rng, origin, along, inward, s, car_length) -> None:
    width = rng.uniform(1.7, 1.85)
    d_centre = -1.2  # negative: on the road side of the kerb line
    colour = _CAR_COLOURS[rng.integers(len(_CAR_COLOURS))]
    salt = rng.integers(1 << 30)
    lo, hi = _rect(origin, along, inward, s, s + car_length, d_centre - width / 2, d_centre + width / 2, 0.3, 1.0)
    b.box(lo, hi, CAR_PAINT, (*colour, 0, 0, 0, 0, salt))
    cab0, cab1 = s + 0.25 * car_length, s + 0.8 * car_length
    lo, hi = _rect(origin, along, inward, cab0, cab1, d_centre - width / 2 + 0.1, d_centre + width / 2 - 0.1, 1.0, 1.45)
    b.box(lo, hi, CAR_GLASS, (*colour, 0, 0, 0, 0, salt))
    axis = 0 if abs(inward[0]) > 0.5 else 1  # wheels turn about the car's lateral axis
    for sw in (s + 0.75, s + car_length - 0.75):
        for side in (-1, 1):
            c = origin + along * sw + inward * d_centre
            lateral = c[axis] + side * (width / 2 - 0.1)
            centre = [c[0], c[1], 0.32]
            b.cylinder(axis, centre, 0.32, lateral - 0.11, lateral + 0.11, TYRE, (0.04, 0.04, 0.04, 0, 0, 0, 0, salt))


def city_primitives(seed: int, blocks: list[tuple[int, int]]) -> Primitives:
    """The primitives of the given blocks, concatenated in the order given."""
    return Primitives.concatenate([block_primitives(seed, i, j) for i, j in blocks])
