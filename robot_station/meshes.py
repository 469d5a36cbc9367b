"""Decimated copies of the iCub STL meshes, made once and cached outside the repository.

Full-resolution iCub meshes make CPU (llvmpipe) rendering cost 150 to 350 ms a frame; with about 90 % of the
triangles removed the robot looks the same and a 320x240 frame renders in a few ms (STACK.md, "MuJoCo").
Decimation runs once per (source mesh, reduction) pair; the result is stored as a binary STL in the user cache
directory (``$XDG_CACHE_HOME/prescient/meshes`` or ``~/.cache/prescient/meshes``), keyed by a hash of the source
bytes and the reduction, so a changed model or setting never reuses a stale file.
"""

from __future__ import annotations

import hashlib
import os
import struct
from pathlib import Path

import numpy as np

from shared.errors import MissingDependencyError, SimulationError

__all__ = [
    "cache_dir",
    "read_stl",
    "write_stl",
    "decimate",
    "decimated_mesh_path",
]

#: bump when the decimation procedure changes, so old cache entries are not reused
_CACHE_VERSION = 1


def cache_dir() -> Path:
    """The directory holding decimated meshes (created on demand), outside the repository."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    d = Path(base) / "prescient" / "meshes"
    d.mkdir(parents=True, exist_ok=True)
    return d


def read_stl(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read a binary STL file into an indexed mesh.

    STL stores a triangle soup; identical vertices are merged so decimation can collapse shared edges.

    Returns:
        vertices: shape (n_vertices, 3), float64, in the file's units.
        faces: shape (n_faces, 3), int64 indices into ``vertices``.

    Raises:
        SimulationError: the file is not a binary STL (ASCII STL is not used by iCub models).
    """
    data = Path(path).read_bytes()
    if len(data) < 84:
        raise SimulationError(f"{path}: too short to be a binary STL")
    (n,) = struct.unpack_from("<I", data, 80)
    if len(data) < 84 + 50 * n:
        raise SimulationError(f"{path}: binary STL header announces {n} triangles but the file is truncated")
    rec = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    tri = np.frombuffer(data, dtype=rec, count=n, offset=84)["v"].reshape(-1, 3).astype(np.float64)
    vertices, inverse = np.unique(tri, axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3).astype(np.int64)
    # drop degenerate triangles (two corners merged)
    ok = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    return vertices, faces[ok]


def write_stl(path: str | os.PathLike[str], vertices: np.ndarray, faces: np.ndarray) -> None:
    """Write an indexed mesh as a binary STL (normals computed from the winding)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]  # (n, 3, 3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, norm, out=np.zeros_like(normal), where=norm > 0)
    rec = np.zeros(f.shape[0], dtype=np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")]))
    rec["normal"] = normal
    rec["v"] = tri
    tmp = Path(str(path) + f".tmp{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(b"prescient decimated mesh".ljust(80, b" "))
        fh.write(struct.pack("<I", f.shape[0]))
        fh.write(rec.tobytes())
    os.replace(tmp, path)  # atomic: concurrent processes never read a half-written file


def decimate(vertices: np.ndarray, faces: np.ndarray, reduction: float) -> tuple[np.ndarray, np.ndarray]:
    """Remove a fraction ``reduction`` of the triangles (quadric edge collapse, fast-simplification).

    Args:
        vertices: shape (n, 3).
        faces: shape (m, 3).
        reduction: fraction of triangles to remove, in [0, 1).

    Returns:
        The decimated (vertices, faces).
    """
    if not 0.0 <= reduction < 1.0:
        raise ValueError(f"reduction must be in [0, 1), got {reduction!r}")
    if reduction == 0.0 or faces.shape[0] < 64:
        return vertices, faces
    try:
        import fast_simplification
    except ImportError as e:  # pragma: no cover - declared in the robot extras
        raise MissingDependencyError("mesh decimation needs `pip install fast-simplification`") from e
    v, f = fast_simplification.simplify(
        np.ascontiguousarray(vertices, dtype=np.float32), np.ascontiguousarray(faces, dtype=np.int32), reduction
    )
    return np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)


def decimated_mesh_path(source: str | os.PathLike[str], reduction: float = 0.9) -> Path:
    """Path of the decimated copy of ``source``, made now if it is not cached yet.

    Args:
        source: a binary STL file.
        reduction: fraction of triangles removed (0.9 keeps 10 %).

    Returns:
        An absolute path in :func:`cache_dir`.
    """
    src = Path(source)
    h = hashlib.sha256()
    h.update(src.read_bytes())
    h.update(f"v{_CACHE_VERSION}:{reduction:.4f}".encode())
    out = cache_dir() / f"{src.stem}-{h.hexdigest()[:16]}.stl"
    if not out.exists():
        v, f = read_stl(src)
        v, f = decimate(v, f, reduction)
        write_stl(out, v, f)
    return out
