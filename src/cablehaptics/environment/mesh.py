"""Triangle meshes: loading and checking (trimesh), an AABB tree in flat arrays, exact queries.

Loading. :func:`load_mesh` reads STL, OBJ and PLY through trimesh (the ``mesh`` extra, imported
only here, for loading only: its queries are far too slow for the loop and not exact near edges).
Every mesh is then checked by :func:`check_watertight` on its own edges: each undirected edge
must be shared by exactly two triangles (else it is *open*, with one, or *non-manifold*, with
more) that traverse it in opposite directions (else the winding is *inconsistent*); a mesh that
fails says which and how many. Degenerate (zero-area) triangles are rejected too. A closed mesh
whose signed volume is negative (inward normals) has its winding reversed.

Geometry. The solid is the inside of the closed surface, in the mesh's own frame (the file's
coordinates times ``scale``), placed by ``position`` and ``rotation`` (p_base = R p + t). The
signed distance at p is g = s |p - c| with c the closest point of the surface (exact, over all
triangles, by the tree) and s the sign of (p - c) . n_c, where n_c is the angle-weighted
pseudonormal of the feature c lies on: the face normal inside a face, the (normalised) sum of the
two face normals on an edge, and on a vertex the sum of the incident face normals weighted by the
incident angles (Baerentzen and Aanaes, IEEE TVCG 11(3), 2005: the sign is then exact for every
point, also near shared edges and vertices). The outward normal is (p - c) / |p - c| outside and
(c - p) / |p - c| inside, continuous around convex edges.

Layout. The mesh's block of the packed scene holds the tree's nodes (8 floats each: box min and
max, then either two child indices or a leaf's first triangle and -count) and the triangles in
leaf order (30 floats each: the vertices, the face normal, three edge and three vertex
pseudonormals); see :mod:`._mesh_kernels`. The tree splits at the median centroid along the
longest axis of the centroids' box, down to leaves of at most 4 triangles.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import maybe_jit
from ..errors import ConfigurationError
from ._kernels import CAST, CONTACT, rotate, to_local
from ._layout import PARAM, POSE
from ._mesh_kernels import MESH, NODE, mesh_cast, mesh_closest, mesh_query
from .shape import Shape, _vector, rotation_matrix

__all__ = [
    "MESH",
    "Mesh",
    "MeshTree",
    "build_tree",
    "check_watertight",
    "load_mesh",
    "mesh_cast",
    "mesh_closest",
    "mesh_query",
]

_LEAF = 4
_FORMATS = (".stl", ".obj", ".ply")


def load_mesh(path: str | Path) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The vertices (n, 3) and triangles (k, 3) of an STL, OBJ or PLY file, merged and checked.

    Raises:
        ConfigurationError: If trimesh is missing (naming the command that installs it), the file
            is missing, unreadable or not a triangle mesh, or the mesh is not watertight.
    """
    p = Path(path)
    if p.suffix.lower() not in _FORMATS:
        raise ConfigurationError("file", str(p), f"a mesh file ending in one of {_FORMATS}")
    if not p.is_file():
        raise ConfigurationError("file", str(p), "an existing mesh file")
    try:
        import trimesh
    except ImportError:
        raise ConfigurationError(
            "file", str(p), "trimesh to load meshes: pip install 'cablehaptics[mesh]'"
        ) from None
    try:
        loaded = trimesh.load(str(p), force="mesh", process=True)
        vertices = np.asarray(loaded.vertices, dtype=float)
        faces = np.asarray(loaded.faces, dtype=np.int64)
    except Exception as exc:  # trimesh raises many kinds; none may reach the user
        raise ConfigurationError("file", str(p), f"a readable triangle mesh ({exc})") from None
    if faces.ndim != 2 or faces.shape[0] == 0 or faces.shape[1] != 3:
        raise ConfigurationError("file", str(p), "a mesh with at least one triangle")
    return vertices, faces


def check_watertight(
    vertices: ArrayLike, faces: ArrayLike, what: str = "mesh"
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Check a triangle mesh is a closed, consistently wound 2-manifold; orient it outward.

    Args:
        vertices: Vertex positions (n, 3) [m].
        faces: Vertex indices of the triangles (k, 3).
        what: The mesh's name for messages.

    Returns:
        ``(vertices, faces)`` as float and integer arrays, with the winding reversed if the
        signed volume was negative.

    Raises:
        ConfigurationError: Naming what is wrong: the shapes, bad indices, degenerate triangles,
            and the counts of open edges, non-manifold edges and edges of inconsistent winding.
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
        raise ConfigurationError(what, "vertices", "an (n, 3) array of finite coordinates")
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] < 4 or not np.issubdtype(f.dtype, np.integer):
        raise ConfigurationError(what, "faces", "a (k, 3) integer array of >= 4 triangles")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise ConfigurationError(what, "faces", f"vertex indices in [0, {len(v) - 1}]")
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    scale = max(float(np.ptp(v, axis=0).max()), 1e-300)
    degenerate = int(np.count_nonzero(area2 <= 1e-14 * scale * scale))
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    undirected = np.sort(directed, axis=1)
    nv = np.int64(len(v))
    _, counts = np.unique(undirected[:, 0] * nv + undirected[:, 1], return_counts=True)
    open_edges = int(np.count_nonzero(counts == 1))
    non_manifold = int(np.count_nonzero(counts > 2))
    _, dcounts = np.unique(directed[:, 0] * nv + directed[:, 1], return_counts=True)
    inconsistent = int(np.count_nonzero(dcounts > 1))
    problems = []
    if degenerate:
        problems.append(f"{degenerate} degenerate (zero-area) triangles")
    if open_edges:
        problems.append(f"{open_edges} open edges (used by one triangle: holes)")
    if non_manifold:
        problems.append(f"{non_manifold} non-manifold edges (used by more than two triangles)")
    if inconsistent:
        problems.append(
            f"{inconsistent} edges of inconsistent winding (two triangles run them the same way)"
        )
    if problems:
        raise ConfigurationError(
            what, f"{len(f)} triangles", "a watertight mesh; it has " + ", ".join(problems)
        )
    volume = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0
    if volume < 0.0:
        f = f[:, [0, 2, 1]]
    return v, f


class MeshTree:
    """A mesh's AABB tree and triangle records as flat float64 arrays (:mod:`._mesh_kernels`).

    Attributes:
        nodes: (nodes, 8) node records.
        triangles: (k, 30) triangle records, in leaf order.
        order: Index of the original triangle of each record.
    """

    def __init__(self, nodes: NDArray, triangles: NDArray, order: NDArray) -> None:
        self.nodes = nodes
        self.triangles = triangles
        self.order = order

    @property
    def block(self) -> NDArray[np.float64]:
        """The nodes then the triangles, flattened: the mesh's block of a packed scene."""
        return np.concatenate([self.nodes.ravel(), self.triangles.ravel()])


def _unit(x: NDArray) -> NDArray:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 0.0, n, 1.0)


def _records(v: NDArray, f: NDArray) -> NDArray[np.float64]:
    """The (k, 30) triangle records: vertices, face normal, edge and vertex pseudonormals."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    fn = _unit(np.cross(b - a, c - a))
    # Angle-weighted vertex pseudonormals.
    vn = np.zeros_like(v)
    corners = ((a, b, c), (b, c, a), (c, a, b))
    for k, (p, q, r) in enumerate(corners):
        u = _unit(q - p)
        w = _unit(r - p)
        angle = np.arccos(np.clip(np.einsum("ij,ij->i", u, w), -1.0, 1.0))
        np.add.at(vn, f[:, k], angle[:, None] * fn)
    vn = _unit(vn)
    # Edge pseudonormals: the sum of the two incident face normals.
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    undirected = np.sort(directed, axis=1)
    keys, inverse = np.unique(
        undirected[:, 0] * np.int64(len(v)) + undirected[:, 1], return_inverse=True
    )
    inverse = inverse.ravel()
    en = np.zeros((len(keys), 3))
    np.add.at(en, inverse, np.tile(fn, (3, 1)))
    en = _unit(en)
    k = len(f)
    e_ab, e_bc, e_ca = en[inverse[:k]], en[inverse[k : 2 * k]], en[inverse[2 * k :]]
    return np.hstack([a, b, c, fn, e_ab, e_bc, e_ca, vn[f[:, 0]], vn[f[:, 1]], vn[f[:, 2]]])


def build_tree(vertices: ArrayLike, faces: ArrayLike, leaf_size: int = _LEAF) -> MeshTree:
    """The AABB tree of a (checked) triangle mesh: median splits along the longest axis.

    Args:
        vertices: (n, 3) vertex positions [m], in the mesh's frame.
        faces: (k, 3) vertex indices, outward winding.
        leaf_size: Most triangles per leaf.
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    records = _records(v, f)
    tri = v[f]  # (k, 3, 3)
    lo_t = tri.min(axis=1)
    hi_t = tri.max(axis=1)
    centroid = tri.mean(axis=1)
    order = np.arange(len(f))
    # Nodes as [lo, hi, a, b]: ranges of ``order`` while building.
    ranges = [(0, len(f))]
    links: list[list[int]] = [[0, 0]]
    stack = [0]
    while stack:
        node = stack.pop()
        lo, hi = ranges[node]
        if hi - lo <= leaf_size:
            links[node] = [lo, -(hi - lo)]
            continue
        idx = order[lo:hi]
        cen = centroid[idx]
        axis = int(np.argmax(np.ptp(cen, axis=0)))
        mid = (hi - lo) // 2
        part = np.argpartition(cen[:, axis], mid)
        order[lo:hi] = idx[part]
        left = len(ranges)
        ranges.extend([(lo, lo + mid), (lo + mid, hi)])
        links.extend([[0, 0], [0, 0]])
        links[node] = [left, left + 1]
        stack.extend([left + 1, left])
    n = len(ranges)
    nodes = np.zeros((n, NODE))
    link = np.asarray(links, dtype=float)
    nodes[:, 6:8] = link
    # Leaf boxes: a min/max over each leaf's contiguous range of ``order``; inner nodes: the
    # union of their children's, children having larger indices than their parent.
    leaf = link[:, 1] < 0
    starts = np.array([r[0] for r in ranges])
    leaf_ids = np.flatnonzero(leaf)
    first = starts[leaf_ids]
    sort = np.argsort(first)
    lo_sorted = lo_t[order]
    hi_sorted = hi_t[order]
    nodes[leaf_ids[sort], 0:3] = np.minimum.reduceat(lo_sorted, first[sort], axis=0)
    nodes[leaf_ids[sort], 3:6] = np.maximum.reduceat(hi_sorted, first[sort], axis=0)
    boxes = nodes[:, 0:6].tolist()
    for i in range(n - 1, -1, -1):
        a, b = links[i]
        if b > 0:
            ba = boxes[a]
            bb = boxes[b]
            boxes[i] = [min(ba[0], bb[0]), min(ba[1], bb[1]), min(ba[2], bb[2]),
                        max(ba[3], bb[3]), max(ba[4], bb[4]), max(ba[5], bb[5])]
    nodes[:, 0:6] = boxes
    return MeshTree(nodes, records[order], order)


class Mesh(Shape):
    """A solid bounded by a closed triangle mesh.

    Args:
        vertices: (n, 3) vertex positions in the mesh's frame (before ``scale``) [m].
        faces: (k, 3) vertex indices of the triangles.
        position: Translation t of the mesh's frame, base frame [m].
        rotation: Rotation of the mesh's frame as a rotation vector (axis times angle) [rad].
        scale: Scale factor(s) of the vertices, one number or three (per axis), > 0.
        stiffness, damping, name, static_friction, dynamic_friction: As for :class:`Shape`.
        source: The file it came from (kept for ``to_dict``), or ``None``.

    Raises:
        ConfigurationError: If the mesh is not watertight (saying what is wrong) or a parameter
            is out of range.
    """

    kind = "mesh"
    code = MESH

    def __init__(
        self,
        vertices: ArrayLike,
        faces: ArrayLike,
        position: ArrayLike = (0.0, 0.0, 0.0),
        rotation: ArrayLike = (0.0, 0.0, 0.0),
        scale: float | ArrayLike = 1.0,
        stiffness: float = 2.0e4,
        damping: float = 100.0,
        name: str = "mesh",
        static_friction: float = 0.0,
        dynamic_friction: float | None = None,
        source: str | None = None,
    ) -> None:
        super().__init__(stiffness, damping, name, static_friction, dynamic_friction)
        s = np.atleast_1d(np.asarray(scale, dtype=float)) if _numeric(scale) else None
        if s is None or s.shape not in ((1,), (3,)) or not np.all(np.isfinite(s) & (s > 0)):
            raise ConfigurationError("scale", scale, "a positive number or 3 positive numbers")
        self._scale = float(s[0]) if s.shape == (1,) else tuple(float(x) for x in s)
        v, f = check_watertight(vertices, faces, f"mesh {name!r}")
        v = v * s
        if s.shape == (3,) and np.prod(s) < 0:  # pragma: no cover - scales are positive
            f = f[:, [0, 2, 1]]
        self._vertices = v
        self._faces = f
        self._position = _vector("position", position, "m")
        self._rotation = _vector("rotation", rotation, "rad")
        self._rot = rotation_matrix(self._rotation)
        self._source = source
        self._tree = build_tree(v, f)
        lo, hi = v.min(axis=0), v.max(axis=0)
        self._bcenter = tuple(float(x) for x in 0.5 * (lo + hi))
        self._bradius = float(np.linalg.norm(v - 0.5 * (lo + hi), axis=1).max())
        self._standalone: Any = None

    @classmethod
    def from_file(cls, path: str | Path, **options: Any) -> Mesh:
        """A mesh from an STL, OBJ or PLY file (see :func:`load_mesh`); options as the class."""
        vertices, faces = load_mesh(path)
        options.setdefault("name", Path(path).stem)
        return cls(vertices, faces, source=str(Path(path).resolve()), **options)

    @property
    def vertices(self) -> NDArray[np.float64]:
        """Vertex positions in the mesh's frame, scaled [m], (n, 3) (a copy)."""
        return self._vertices.copy()

    @property
    def faces(self) -> NDArray[np.int64]:
        """Triangles as vertex indices, outward winding, (k, 3) (a copy)."""
        return self._faces.copy()

    @property
    def n_triangles(self) -> int:
        return len(self._faces)

    @property
    def position(self) -> tuple[float, float, float]:
        """Translation of the mesh's frame, base frame [m]."""
        return self._position

    @property
    def rotation(self) -> tuple[float, float, float]:
        """Rotation vector of the mesh's frame [rad]."""
        return self._rotation

    @property
    def rotation_matrix(self) -> tuple[tuple[float, float, float], ...]:
        """R of the mesh's frame (rows): p_base = R p + position."""
        return self._rot

    @property
    def scale(self) -> float | tuple[float, ...]:
        return self._scale

    @property
    def tree(self) -> MeshTree:
        """The AABB tree and triangle records."""
        return self._tree

    @property
    def center(self) -> tuple[float, float, float]:
        """Centre of the mesh's bounding box, base frame [m]."""
        return self.bounding_sphere[0]

    @property
    def source(self) -> str | None:
        """The absolute path of the file it came from, or ``None``."""
        return self._source

    @property
    def bounding_sphere(self) -> tuple[tuple[float, float, float], float]:
        r = self._rot
        c = self._bcenter
        t = self._position
        world = tuple(sum(r[i][j] * c[j] for j in range(3)) + t[i] for i in range(3))
        return world, self._bradius

    def _kernel_row(self, posed: bool) -> tuple:
        # The offset of the block is filled in by the scene when it packs it.
        return (
            [0.0, float(self.n_triangles), float(len(self._tree.nodes)), -1.0],
            (self._position, self._rot), self._bcenter, self._bradius,
        )

    def _extra_data(self) -> NDArray[np.float64]:
        """The mesh's block of the packed scene (tree nodes, then triangle records)."""
        return self._tree.block

    def _contact_points(self) -> list[tuple[float, float, float, float]]:
        # The vertices of the mesh's box, a conservative cover for contacts with the world.
        lo, hi = self._vertices.min(axis=0), self._vertices.max(axis=0)
        return [
            (float(x), float(y), float(z), 0.0)
            for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])
        ]

    def _buffer(self) -> Any:
        """A packed scene holding this mesh alone, for the Python-side queries."""
        if self._standalone is None:
            from .scene import Scene

            self._standalone = Scene([self]).packed
        return self._standalone

    def contact_floats(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        """``(g, nx, ny, nz)`` at P = (x, y, z) [m, base frame]: exact, see the module docs."""
        return posed_mesh_query(self._buffer(), CONTACT, x, y, z, x, y, z)

    def segment_cast(self, start: ArrayLike, end: ArrayLike) -> tuple[float, NDArray]:
        """Where the segment from ``start`` to ``end`` (base frame [m]) first enters the solid.

        Returns:
            ``(t, normal)``: the fraction t in (0, 1] of the segment and the face's outward
            normal (base frame), or ``(inf, zeros)`` if it does not enter.
        """
        x0, y0, z0 = _vector("start", start, "m")
        x1, y1, z1 = _vector("end", end, "m")
        t, nx, ny, nz = posed_mesh_query(self._buffer(), CAST, x0, y0, z0, x1, y1, z1)
        if t > 1.0:
            return math.inf, np.zeros(3)
        return t, np.array([nx, ny, nz])

    @classmethod
    def from_table(cls, t: Any, common: dict[str, Any]) -> Mesh:
        file = t.string("file")
        base = Path(t.source).parent if t.source else Path.cwd()
        path = Path(file) if Path(file).is_absolute() else base / file
        scale = t.raw("scale", 1.0)
        if not _numeric(scale) and not (
            isinstance(scale, list) and len(scale) == 3 and all(_numeric(x) for x in scale)
        ):
            raise t.error("scale", scale, "a positive number or 3 positive numbers")
        options = {
            "position": t.vector("position", (0.0, 0.0, 0.0), unit="m", limit=1e3),
            "rotation": t.vector("rotation", (0.0, 0.0, 0.0), unit="rad", limit=1e3),
            "scale": scale,
        }
        try:
            vertices, faces = load_mesh(path)
        except ConfigurationError as exc:
            raise ConfigurationError(t.name("file"), file, exc.expected, source=t.source) from None
        return cls(vertices, faces, source=str(path.resolve()), **options, **common)

    def to_dict(self) -> dict[str, Any]:
        if self._source is None:
            raise ConfigurationError(
                "mesh", self.name, "a mesh loaded from a file, to be written to a scene file"
            )
        scale = self._scale if isinstance(self._scale, float) else list(self._scale)
        return {
            "type": self.kind,
            **self._common_dict(),
            "file": self._source,
            "scale": scale,
            "position": list(self._position),
            "rotation": list(self._rotation),
        }

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Mesh):
            return NotImplemented
        return (
            self._common_dict() == other._common_dict()
            and np.array_equal(self._vertices, other._vertices)
            and np.array_equal(self._faces, other._faces)
            and self._position == other._position
            and self._rotation == other._rotation
        )

    __hash__ = Shape.__hash__


@maybe_jit
def posed_mesh_query(data, op, x, y, z, ex, ey, ez):
    """The query of the first object of ``data``, a mesh, in the base frame (no cull)."""
    lx, ly, lz = to_local(data, POSE, x, y, z)
    if op == CAST:
        ex, ey, ez = to_local(data, POSE, ex, ey, ez)
    v, nx, ny, nz = mesh_query(data, PARAM, op, lx, ly, lz, ex, ey, ez)
    nx, ny, nz = rotate(data, POSE, nx, ny, nz)
    return v, nx, ny, nz


def _numeric(value: Any) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, int | float):
        return True
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return arr.ndim <= 1
