"""``VoxelHashSet``: which points fall in voxels never seen before (the mapper's voxel filter).

A GPU/CPU hash set of voxels ``floor(p / voxel_size)`` built on the Warp kernels of
``warpsplat.kernels.voxel_hash`` (open addressing, linear probing, atomic CAS on 64-bit keys). Voxel
coordinates must lie in ``[VOXEL_COORD_MIN, VOXEL_COORD_MAX] = [-2^20, 2^20 - 1]`` on each axis, i.e.
``|p| < 2^20 * voxel_size`` (+-52 km at 5 cm); points outside raise ``ValueError``.

The table never fills past ``max_load_factor``: when a batch would push it past, the insertion defers
the points it has no room for, the table doubles (rehash into twice the slots), and they are inserted
again, as often as needed. Of the points of one batch that fall in the same new voxel, exactly one is
marked new: the first in input order, on every device.
"""

from __future__ import annotations

import torch
import warp as wp

from .._warp import device_of, on_torch_stream, to_wp
from ..constants import VOXEL_HASH_INITIAL_CAPACITY, VOXEL_HASH_MAX_LOAD_FACTOR
from ..kernels import voxel_hash as kv
from ..ops.checks import check_tensor

VOXEL_COORD_MIN = kv.VOXEL_COORD_MIN
VOXEL_COORD_MAX = kv.VOXEL_COORD_MAX
_MAX_CAPACITY = 1 << 30  # slot indices are int32


def resolve_device(device) -> torch.device:
    """``device`` as a ``torch.device`` with an explicit CUDA index (``"cuda"`` -> ``cuda:<current>``)."""
    try:
        dev = torch.device(device)
    except (TypeError, RuntimeError) as exc:
        raise ValueError(f"device must name a torch device, got {device!r}") from exc
    if dev.type not in ("cpu", "cuda"):
        raise ValueError(f"device must be cpu or cuda, got {dev}")
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device is {dev}, but CUDA is not available")
        if dev.index is None:
            dev = torch.device("cuda", torch.cuda.current_device())
    return dev


def _capacity_for(capacity) -> int:
    """``capacity`` rounded up to a power of two (at least 16), validated."""
    if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
        raise ValueError(f"capacity must be a positive int, got {capacity!r}")
    if capacity > _MAX_CAPACITY:
        raise ValueError(f"capacity must be at most {_MAX_CAPACITY}, got {capacity}")
    return max(16, 1 << (capacity - 1).bit_length())


class VoxelHashSet:
    """The set of voxels (cubes of side ``voxel_size`` metres) that inserted points fell in.

    Memory: 12 bytes a slot (an int64 key and an int32 scratch owner), ``capacity`` slots.
    """

    def __init__(
        self,
        voxel_size: float,
        device="cpu",
        capacity: int = VOXEL_HASH_INITIAL_CAPACITY,
        max_load_factor: float = VOXEL_HASH_MAX_LOAD_FACTOR,
    ):
        if isinstance(voxel_size, bool) or not isinstance(voxel_size, (int, float)):
            raise TypeError(f"voxel_size must be a number, got {type(voxel_size).__name__}")
        if not (0.0 < float(voxel_size) < float("inf")):
            raise ValueError(f"voxel_size must be positive and finite, got {voxel_size!r}")
        if isinstance(max_load_factor, bool) or not isinstance(max_load_factor, (int, float)):
            raise TypeError(f"max_load_factor must be a number, got {type(max_load_factor).__name__}")
        if not (0.0 < float(max_load_factor) <= 0.9):
            raise ValueError(f"max_load_factor must be in (0, 0.9], got {max_load_factor!r}")
        self._voxel_size = float(voxel_size)
        self._max_load_factor = float(max_load_factor)
        self._device = resolve_device(device)
        self._allocate(_capacity_for(capacity))

    # ---- properties -------------------------------------------------------------------------------

    @property
    def voxel_size(self) -> float:
        return self._voxel_size

    @property
    def device(self) -> torch.device:
        return self._device

    @property
    def capacity(self) -> int:
        """Number of slots (a power of two)."""
        return int(self._table.shape[0])

    @property
    def max_load_factor(self) -> float:
        return self._max_load_factor

    def __len__(self) -> int:
        return int(self._count.item())

    @property
    def load_factor(self) -> float:
        return len(self) / self.capacity

    def nbytes(self) -> int:
        """Bytes held on the device by the table."""
        return self._table.nbytes + self._owner.nbytes + self._count.nbytes

    # ---- queries and insertion --------------------------------------------------------------------

    def insert(self, points: torch.Tensor) -> torch.Tensor:
        """Add the voxels of ``points`` [N, 3]; return ``is_new`` [N] bool: True for exactly one point
        (the first in input order) of each voxel that was not in the set before this call."""
        keys, status = self._point_keys(points)
        return self._insert_keys(keys, status)

    def contains(self, points: torch.Tensor) -> torch.Tensor:
        """[N] bool: the voxel of each point of ``points`` [N, 3] is in the set."""
        keys, status = self._point_keys(points)
        slots = self._find(keys)
        if keys.shape[0]:
            self._raise_point_errors(*status.tolist()[:2])
        return slots >= 0

    def keys(self) -> torch.Tensor:
        """Packed voxel keys [M] int64, ascending (= lexicographic (i, j, k) order)."""
        keys = self._table[self._table != kv.EMPTY_KEY]
        return torch.sort(keys).values

    def voxel_coords(self) -> torch.Tensor:
        """Integer voxel coordinates [M, 3] int64 of the set, in lexicographic (i, j, k) order."""
        keys = self.keys()
        coords = torch.empty((keys.shape[0], 3), dtype=torch.int64, device=self._device)
        self._launch(kv.decode_voxel_keys, keys.shape[0], [keys, coords])
        return coords

    # ---- checkpoints ------------------------------------------------------------------------------

    def state_dict(self) -> dict:
        """A device-independent snapshot: settings plus the sorted packed keys (CPU int64)."""
        return {
            "voxel_size": self._voxel_size,
            "max_load_factor": self._max_load_factor,
            "capacity": self.capacity,
            "keys": self.keys().cpu(),
        }

    def load_state_dict(self, state: dict) -> None:
        """Replace the contents with a ``state_dict()`` snapshot (taken on any device)."""
        if not isinstance(state, dict):
            raise TypeError(f"state must be a dict, got {type(state).__name__}")
        missing = {"voxel_size", "max_load_factor", "capacity", "keys"} - set(state)
        if missing:
            raise ValueError(f"state is missing {sorted(missing)}")
        keys = state["keys"]
        if not isinstance(keys, torch.Tensor) or keys.dtype != torch.int64 or keys.dim() != 1:
            raise ValueError("state['keys'] must be a 1-D int64 tensor")
        if keys.numel() and bool((keys < 0).any()):
            raise ValueError("state['keys'] holds negative values, which are not packed voxel keys")
        fresh = VoxelHashSet(state["voxel_size"], self._device, state["capacity"], state["max_load_factor"])
        fresh._insert_keys(keys.to(self._device), torch.zeros(3, dtype=torch.int32, device=self._device))
        self.__dict__.update(fresh.__dict__)

    # ---- internals --------------------------------------------------------------------------------

    def _allocate(self, capacity: int) -> None:
        self._table = torch.full((capacity,), kv.EMPTY_KEY, dtype=torch.int64, device=self._device)
        self._owner = torch.full((capacity,), kv.OWNER_NONE, dtype=torch.int32, device=self._device)
        self._count = torch.zeros(1, dtype=torch.int32, device=self._device)

    def _limit(self) -> int:
        """Occupied slots allowed at the current capacity (always leaves one slot empty)."""
        return min(int(self._max_load_factor * self.capacity), self.capacity - 1)

    def _launch(self, kernel, dim: int, args: list) -> None:
        """Launch ``kernel`` over ``dim`` threads on the set's device and torch stream; tensors in
        ``args`` go to Warp zero-copy, anything else (scalars, Warp arrays) as it is."""
        if dim == 0:
            return
        args = [to_wp(a) if isinstance(a, torch.Tensor) else a for a in args]
        with on_torch_stream(self._device):
            wp.launch(kernel, dim=dim, inputs=args, device=device_of(self._table))

    def _point_keys(self, points) -> tuple[torch.Tensor, torch.Tensor]:
        """Check ``points`` [N, 3] and launch their packed voxel keys [N] int64; also return the status
        [3] int32 (non-finite points, out-of-range points, deferred insertions), read later in one sync."""
        check_tensor("points", points, (None, 3), self._device)
        points = points.detach().to(torch.float32).contiguous()
        n = points.shape[0]
        keys = torch.empty(n, dtype=torch.int64, device=self._device)
        status = torch.zeros(3, dtype=torch.int32, device=self._device)
        self._launch(kv.voxel_keys_from_points, n, [to_wp(points, wp.vec3), self._voxel_size, keys, status])
        return keys, status

    def _raise_point_errors(self, non_finite: int, out_of_range: int) -> None:
        if non_finite:
            raise ValueError(f"points contains {non_finite} non-finite point(s)")
        if out_of_range:
            raise ValueError(
                f"points: {out_of_range} point(s) fall outside the voxel coordinate range "
                f"[{VOXEL_COORD_MIN}, {VOXEL_COORD_MAX}] (|p| < {2.0**20 * self._voxel_size:g} m "
                f"at voxel_size {self._voxel_size:g})"
            )

    def _find(self, keys: torch.Tensor) -> torch.Tensor:
        """Slot of each key [N] int32, -1 where absent."""
        slots = torch.empty(keys.shape[0], dtype=torch.int32, device=self._device)
        self._launch(kv.find_voxel_keys, keys.shape[0], [keys, self._table, slots])
        return slots

    def _grow(self) -> None:
        """Rehash into a table of twice the slots (owners travel with their keys)."""
        if self.capacity >= _MAX_CAPACITY:
            raise RuntimeError(f"VoxelHashSet cannot grow beyond {_MAX_CAPACITY} slots")
        old_table, old_owner, count = self._table, self._owner, self._count
        self._allocate(2 * self.capacity)
        self._count = count
        self._launch(kv.rehash_voxel_table, old_table.shape[0], [old_table, old_owner, self._table, self._owner])

    def _insert_keys(self, keys: torch.Tensor, status: torch.Tensor) -> torch.Tensor:
        """Insert packed keys [N] int64 unless ``status`` [3] reports bad points (then raise, the set
        unchanged); return ``is_new`` [N] bool (the first key of each new voxel)."""
        n = keys.shape[0]
        is_new = torch.zeros(n, dtype=torch.bool, device=self._device)
        if n == 0:
            return is_new
        slots = torch.empty(n, dtype=torch.int32, device=self._device)
        deferred = torch.zeros(n, dtype=torch.int32, device=self._device)
        pending = torch.arange(n, dtype=torch.int32, device=self._device)
        grew = False
        while True:
            self._launch(
                kv.insert_voxel_keys, pending.shape[0],
                [keys, pending, self._table, self._owner, self._count, self._limit(), status, slots, deferred],
            )
            non_finite, out_of_range, n_deferred = status.tolist()  # the one sync of a batch that fits
            self._raise_point_errors(non_finite, out_of_range)
            if n_deferred == 0:
                break
            pending = torch.nonzero(deferred).flatten().to(torch.int32)
            deferred.zero_()
            status.zero_()
            self._grow()
            grew = True
        if grew:  # slots found before a rehash point into the old table
            slots = self._find(keys)
        self._launch(kv.claim_first_points, n, [slots, self._owner])
        self._launch(kv.mark_first_points, n, [slots, self._owner, is_new])
        self._launch(kv.clear_owners, n, [slots, self._owner])
        return is_new

    def __repr__(self) -> str:
        return (
            f"VoxelHashSet(voxel_size={self._voxel_size:g}, device={self._device}, voxels={len(self)}, "
            f"capacity={self.capacity})"
        )
