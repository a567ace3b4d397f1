"""Voxel hash set kernels: open addressing, linear probing, atomic compare-and-swap on 64-bit keys.

A voxel ``(i, j, k) = floor(p / voxel_size)`` packs into one non-negative ``int64`` key, 21 bits a
coordinate after adding ``VOXEL_COORD_OFFSET``::

    key = (i + 2^20) << 42 | (j + 2^20) << 21 | (k + 2^20)

so every coordinate must lie in ``[VOXEL_COORD_MIN, VOXEL_COORD_MAX] = [-2^20, 2^20 - 1]`` (at 5 cm
voxels, +-52 km), and ascending keys are the voxels in lexicographic ``(i, j, k)`` order. ``EMPTY_KEY``
(-1) marks a free slot. The table's length is a power of two; a key's home slot is its splitmix64 hash
masked to the table, and probing walks forward one slot at a time. Slots only ever go from empty to a
key (no deletion), so a plain read that sees a key is final and a stale "empty" is corrected by the CAS.

Each slot also carries an ``owner`` int32 used while one batch is inserted: ``OWNER_NONE`` outside an
insertion, ``OWNER_FRESH`` once the batch claimed the slot, then the smallest index of the batch's
points in that voxel (``atomic_min``), so the point that counts as "new" is the first one in input
order on every device. The wrapper (``warpsplat.mapping.voxel_hash``) drives the passes:
``voxel_keys_from_points`` -> ``insert_voxel_keys`` (grow with ``rehash_voxel_table`` while points are
deferred) -> ``claim_first_points`` -> ``mark_first_points`` -> ``clear_owners``.
"""

from __future__ import annotations

import warp as wp

VOXEL_KEY_BITS = 21  # bits per packed voxel coordinate
VOXEL_COORD_OFFSET = 1 << (VOXEL_KEY_BITS - 1)  # added to a coordinate before packing
VOXEL_COORD_MIN = -VOXEL_COORD_OFFSET  # smallest representable voxel coordinate
VOXEL_COORD_MAX = VOXEL_COORD_OFFSET - 1  # largest representable voxel coordinate
EMPTY_KEY = -1  # a free slot (packed keys are never negative)
OWNER_NONE = -1  # slot not claimed by the batch being inserted
OWNER_FRESH = 2**31 - 1  # slot claimed by the batch, first point not yet known

_BITS = wp.constant(wp.int64(VOXEL_KEY_BITS))
_FIELD = wp.constant(wp.int64((1 << VOXEL_KEY_BITS) - 1))
_OFFSET = wp.constant(wp.int64(VOXEL_COORD_OFFSET))
_COORD_MIN = wp.constant(float(VOXEL_COORD_MIN))
_COORD_MAX = wp.constant(float(VOXEL_COORD_MAX))
_EMPTY = wp.constant(wp.int64(EMPTY_KEY))
_OWNER_NONE = wp.constant(OWNER_NONE)
_OWNER_FRESH = wp.constant(OWNER_FRESH)
_MIX1 = wp.constant(wp.uint64(0xBF58476D1CE4E5B9))  # splitmix64 finaliser multipliers
_MIX2 = wp.constant(wp.uint64(0x94D049BB133111EB))


@wp.func
def home_slot(key: wp.int64, mask: int) -> int:
    """The first slot probed for ``key`` (splitmix64 hash masked to a power-of-two table)."""
    x = wp.uint64(key)
    x = x ^ (x >> wp.uint64(30))
    x = x * _MIX1
    x = x ^ (x >> wp.uint64(27))
    x = x * _MIX2
    x = x ^ (x >> wp.uint64(31))
    return int(x & wp.uint64(mask))


@wp.kernel
def voxel_keys_from_points(
    points: wp.array(dtype=wp.vec3),  # [N]
    voxel_size: float,
    keys: wp.array(dtype=wp.int64),  # [N] out: packed voxel key (EMPTY_KEY where invalid)
    status: wp.array(dtype=wp.int32),  # [3] out (accumulated): [0] non-finite points, [1] out of range
):
    i = wp.tid()
    p = points[i]
    keys[i] = _EMPTY
    if not (wp.isfinite(p[0]) and wp.isfinite(p[1]) and wp.isfinite(p[2])):
        wp.atomic_add(status, 0, 1)
        return
    c = wp.vec3(wp.floor(p[0] / voxel_size), wp.floor(p[1] / voxel_size), wp.floor(p[2] / voxel_size))
    for a in range(3):
        if c[a] < _COORD_MIN or c[a] > _COORD_MAX:
            wp.atomic_add(status, 1, 1)
            return
    key = (wp.int64(int(c[0])) + _OFFSET) << (_BITS + _BITS)
    key = key | ((wp.int64(int(c[1])) + _OFFSET) << _BITS)
    keys[i] = key | (wp.int64(int(c[2])) + _OFFSET)


@wp.kernel
def decode_voxel_keys(
    keys: wp.array(dtype=wp.int64),  # [M] packed keys
    coords: wp.array2d(dtype=wp.int64),  # [M, 3] out: voxel coordinates (i, j, k)
):
    m = wp.tid()
    key = keys[m]
    coords[m, 0] = ((key >> (_BITS + _BITS)) & _FIELD) - _OFFSET
    coords[m, 1] = ((key >> _BITS) & _FIELD) - _OFFSET
    coords[m, 2] = (key & _FIELD) - _OFFSET


@wp.func
def probe(table: wp.array(dtype=wp.int64), key: wp.int64, start: int) -> int:
    """Walk from slot ``start``: the slot holding ``key``, or ``-(s + 1)`` for the first empty slot s."""
    mask = table.shape[0] - 1
    s = start
    while True:
        stored = table[s]
        if stored == key:
            return s
        if stored == _EMPTY:
            return -(s + 1)
        s = (s + 1) & mask
    return -1  # unreachable: the load limit keeps an empty slot


@wp.kernel
def insert_voxel_keys(
    keys: wp.array(dtype=wp.int64),  # [N] packed keys of the batch
    indices: wp.array(dtype=wp.int32),  # [P] which of the N keys this pass inserts
    table: wp.array(dtype=wp.int64),  # [C] slots (C a power of two)
    owner: wp.array(dtype=wp.int32),  # [C] per-slot batch owner (see module docstring)
    count: wp.array(dtype=wp.int32),  # [1] occupied slots
    limit: int,  # occupied slots allowed (load factor x C, < C)
    status: wp.array(dtype=wp.int32),  # [3] in: [0], [1] bad points (then insert nothing); out: [2] deferred
    slots: wp.array(dtype=wp.int32),  # [N] out: slot holding keys[i]
    deferred: wp.array(dtype=wp.int32),  # [N] out: 1 where the table was too full to claim a slot
):
    if status[0] + status[1] > 0:  # voxel_keys_from_points found bad points: leave the table as it is
        return
    i = indices[wp.tid()]
    key = keys[i]
    mask = table.shape[0] - 1
    s = probe(table, key, home_slot(key, mask))
    while s < 0:
        empty = -s - 1
        # reserve room before claiming, so the load factor never passes the limit
        if wp.atomic_add(count, 0, 1) >= limit:
            wp.atomic_sub(count, 0, 1)
            deferred[i] = 1
            wp.atomic_add(status, 2, 1)
            return
        previous = wp.atomic_cas(table, empty, _EMPTY, key)
        if previous == _EMPTY:
            owner[empty] = _OWNER_FRESH
            s = empty
        else:
            wp.atomic_sub(count, 0, 1)  # another thread took the slot first
            if previous == key:
                s = empty
            else:
                s = probe(table, key, (empty + 1) & mask)
    slots[i] = s


@wp.kernel
def find_voxel_keys(
    keys: wp.array(dtype=wp.int64),  # [N] packed keys
    table: wp.array(dtype=wp.int64),  # [C]
    slots: wp.array(dtype=wp.int32),  # [N] out: slot holding keys[i], -1 if absent
):
    i = wp.tid()
    s = probe(table, keys[i], home_slot(keys[i], table.shape[0] - 1))
    slots[i] = wp.max(s, -1)


@wp.kernel
def rehash_voxel_table(
    old_table: wp.array(dtype=wp.int64),  # [C_old]
    old_owner: wp.array(dtype=wp.int32),  # [C_old]
    table: wp.array(dtype=wp.int64),  # [C] out, all EMPTY_KEY on entry
    owner: wp.array(dtype=wp.int32),  # [C] out
):
    s_old = wp.tid()
    key = old_table[s_old]
    if key == _EMPTY:
        return
    mask = table.shape[0] - 1
    s = home_slot(key, mask)
    while wp.atomic_cas(table, s, _EMPTY, key) != _EMPTY:  # keys are unique: never meets its own
        s = (s + 1) & mask
    owner[s] = old_owner[s_old]


@wp.kernel
def claim_first_points(
    slots: wp.array(dtype=wp.int32),  # [N] slot of each point of the batch
    owner: wp.array(dtype=wp.int32),  # [C] in/out: fresh slots take the smallest point index
):
    i = wp.tid()
    s = slots[i]
    if owner[s] != _OWNER_NONE:
        wp.atomic_min(owner, s, i)


@wp.kernel
def mark_first_points(
    slots: wp.array(dtype=wp.int32),  # [N]
    owner: wp.array(dtype=wp.int32),  # [C]
    is_new: wp.array(dtype=wp.bool),  # [N] out: the point is the first of the batch in a new voxel
):
    i = wp.tid()
    is_new[i] = owner[slots[i]] == i


@wp.kernel
def clear_owners(
    slots: wp.array(dtype=wp.int32),  # [N]
    owner: wp.array(dtype=wp.int32),  # [C] out: OWNER_NONE at every slot the batch touched
):
    owner[slots[wp.tid()]] = _OWNER_NONE
