"""Binary little-endian PLY files of one vertex element, from and to named numpy columns.

The 3DGS map export, the point-cloud baseline and the ground-truth surface all use this one format.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

_PLY_TYPES = {
    np.dtype("float32"): "float",
    np.dtype("float64"): "double",
    np.dtype("uint8"): "uchar",
    np.dtype("int8"): "char",
    np.dtype("uint16"): "ushort",
    np.dtype("int16"): "short",
    np.dtype("uint32"): "uint",
    np.dtype("int32"): "int",
}
_NP_TYPES = {name: dt for dt, name in _PLY_TYPES.items()}
_NP_TYPES.update({"float32": np.dtype("float32"), "float64": np.dtype("float64"), "uint8": np.dtype("uint8"),
                  "int32": np.dtype("int32"), "uint32": np.dtype("uint32")})


def write_ply(path, columns: dict) -> None:
    """Write columns (each ``[N]``, equal lengths, dtypes of ``_PLY_TYPES``) as one ``vertex`` element."""
    if not columns:
        raise ValueError("columns must name at least one property")
    arrays = {name: np.ascontiguousarray(np.asarray(col)) for name, col in columns.items()}
    n = {a.shape for a in arrays.values()}
    if len(n) != 1 or len(next(iter(n))) != 1:
        raise ValueError(f"columns must all be 1-D of one length, got shapes {sorted(n)}")
    for name, a in arrays.items():
        if a.dtype not in _PLY_TYPES:
            raise TypeError(f"column {name!r} has unsupported dtype {a.dtype}")
    count = next(iter(n))[0]
    record = np.empty(count, dtype=[(name, a.dtype.newbyteorder("<")) for name, a in arrays.items()])
    for name, a in arrays.items():
        record[name] = a
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {count}"]
    header += [f"property {_PLY_TYPES[a.dtype]} {name}" for name, a in arrays.items()]
    header.append("end_header")
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(record.tobytes())


def read_ply(path, mmap: bool = False) -> dict:
    """Read the ``vertex`` element of a binary little-endian PLY into ``{name: [N] array}``; with
    ``mmap`` the columns are read-only views of a memory map of the file (read from disk as used)."""
    path = Path(path)
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            raise ValueError(f"{path}: not a PLY file")
        fields, count, fmt = [], None, None
        while True:
            line = f.readline()
            if not line:
                raise ValueError(f"{path}: PLY header has no end_header")
            words = line.decode("ascii", "replace").split()
            if not words:
                continue
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                if words[1] != "vertex" or count is not None:
                    raise ValueError(f"{path}: only a single 'vertex' element is supported")
                count = int(words[2])
            elif words[0] == "property":
                if words[1] == "list" or words[1] not in _NP_TYPES:
                    raise ValueError(f"{path}: unsupported PLY property {' '.join(words[1:])}")
                fields.append((words[2], _NP_TYPES[words[1]].newbyteorder("<")))
            elif words[0] == "end_header":
                break
        if fmt != "binary_little_endian" or count is None:
            raise ValueError(f"{path}: expected a binary_little_endian PLY with a vertex element")
        dtype = np.dtype(fields)
        offset = f.tell()
        if mmap and count > 0:
            if path.stat().st_size - offset < count * dtype.itemsize:
                raise ValueError(f"{path}: truncated, expected {count} vertices")
            record = np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=(count,))
            return {name: record[name] for name, _ in fields}
        data = f.read(count * dtype.itemsize)
    if len(data) != count * dtype.itemsize:
        raise ValueError(f"{path}: truncated, expected {count} vertices")
    record = np.frombuffer(data, dtype=dtype, count=count)
    return {name: record[name].astype(record[name].dtype.newbyteorder("=")) for name, _ in fields}
