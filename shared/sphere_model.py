"""Sphere models that provably enclose collision geometry (the broadphase of issue 11).

Every sphere set built here *encloses* its shape: each triangle of a link mesh has its three
vertices inside one sphere (a sphere is convex, so the whole triangle is inside it); each
box has its eight corners inside one sphere; each slice of a cylinder lies inside its
sphere (radius ``sqrt(r² + (h/2)²)`` for a slice of half-height ``h/2``). Coal treats a
mesh as its triangles, so a configuration whose spheres stay farther than the clearance
from an obstacle is provably free for Coal too.

Mesh spheres come from k-means clusters of triangle centroids (each triangle is assigned to
one cluster); a cluster's centre is refined towards its minimal enclosing sphere
(Bădoiu–Clarkson iterations) and the radius is then the largest vertex distance, so the
enclosure never depends on the iteration. Mesh results are cached on disk under
``spheres/`` of the folifarm cache folder (``$FOLIFARM_CACHE_DIR``, default
``~/.cache/folifarm``) keyed by the hash of the mesh's vertex and triangle arrays and the
build parameters, so they are computed once per mesh (no download). Units: m; centres are
in the frame of the geometry's parent joint.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

MODEL_VERSION = 2
MESH_SPHERES = 24  # spheres per link mesh (fewer for meshes with few triangles)
MAX_EDGE = 0.01  # m: longer triangle edges are split before clustering


@dataclass(frozen=True, eq=False)
class SphereSet:
    """Spheres ``centres`` ``[k, 3]`` (m, in the frame the owner states) and ``radii`` ``[k]``."""

    centres: NDArray[np.float64]
    radii: NDArray[np.float64]

    def transformed(self, X: NDArray[np.float64]) -> SphereSet:
        """The same spheres with centres mapped by the 4x4 pose ``X``."""
        return SphereSet(self.centres @ X[:3, :3].T + X[:3, 3], self.radii)

    def contains(self, points: NDArray[np.float64], tol: float = 1e-12) -> NDArray[np.bool_]:
        """Whether each point ``[n, 3]`` lies inside at least one sphere."""
        d2 = ((points[:, None, :] - self.centres[None]) ** 2).sum(-1)
        return (d2 <= (self.radii[None] + tol) ** 2).any(axis=1)


def _enclosing_centre(P: NDArray[np.float64], iterations: int = 200) -> NDArray[np.float64]:
    """Approximate centre of the minimal enclosing sphere of points ``P`` (Bădoiu–Clarkson)."""
    c = 0.5 * (P.min(axis=0) + P.max(axis=0))
    for i in range(1, iterations + 1):
        far = P[np.argmax(((P - c) ** 2).sum(axis=1))]
        c = c + (far - c) / (i + 1)
    return c


def subdivide(V: NDArray[np.float64], T: NDArray[np.int64], max_edge: float
              ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Split every triangle whose longest edge exceeds ``max_edge`` (m) into four (edge
    midpoints), repeatedly; the union of the pieces is the original surface."""
    V = np.asarray(V, float)
    T = np.asarray(T, np.int64)
    for _ in range(12):
        P = V[T]
        edge = np.linalg.norm(P - np.roll(P, 1, axis=1), axis=2).max(axis=1)
        big = edge > max_edge
        if not big.any():
            break
        B = T[big]
        m = np.stack([(V[B[:, 0]] + V[B[:, 1]]) / 2, (V[B[:, 1]] + V[B[:, 2]]) / 2,
                      (V[B[:, 2]] + V[B[:, 0]]) / 2], axis=1).reshape(-1, 3)
        base = len(V)
        V = np.vstack([V, m])
        i01, i12, i20 = (base + 3 * np.arange(len(B))[:, None] + np.arange(3)).T
        new = np.concatenate([np.column_stack([B[:, 0], i01, i20]),
                              np.column_stack([i01, B[:, 1], i12]),
                              np.column_stack([i20, i12, B[:, 2]]),
                              np.column_stack([i01, i12, i20])])
        T = np.vstack([T[~big], new])
    return V, T


def spheres_of_triangles(V: NDArray[np.float64], T: NDArray[np.int64], k: int,
                         seed: int = 0, max_edge: float = MAX_EDGE) -> SphereSet:
    """At most ``k`` spheres such that every triangle ``T`` (vertex indices into ``V``) lies
    inside their union: triangles are first split to edges of at most ``max_edge`` (m) and
    each piece lies inside one sphere."""
    from scipy.cluster.vq import kmeans2

    V, T = subdivide(V, T, max_edge)
    centroids = V[T].mean(axis=1)
    k = int(max(1, min(k, len(T))))
    if k == 1:
        labels = np.zeros(len(T), dtype=int)
    else:
        _, labels = kmeans2(centroids, k, minit="++", seed=np.random.default_rng(seed))
    centres, radii = [], []
    for c in range(k):
        tris = T[labels == c]
        if len(tris) == 0:
            continue
        P = V[np.unique(tris)]
        ctr = _enclosing_centre(P)
        centres.append(ctr)
        radii.append(float(np.sqrt(((P - ctr) ** 2).sum(axis=1).max())))
    return SphereSet(np.asarray(centres), np.asarray(radii))


def box_spheres(half: NDArray[np.float64], max_pieces: int = 4) -> SphereSet:
    """Spheres enclosing a box of half extents ``half`` (box frame): the box is cut along its
    longest side into near-cubic pieces, each inside the sphere through its corners."""
    half = np.asarray(half, float)
    axis = int(np.argmax(half))
    others = np.delete(half, axis)
    n = int(np.clip(np.ceil(half[axis] / max(others.max(), 1e-9)), 1, max_pieces))
    piece = half.copy()
    piece[axis] = half[axis] / n
    r = float(np.linalg.norm(piece))
    centres = np.zeros((n, 3))
    centres[:, axis] = -half[axis] + piece[axis] * (2 * np.arange(n) + 1)
    return SphereSet(centres, np.full(n, r))


def cylinder_spheres(radius: float, length: float, slices: int | None = None) -> SphereSet:
    """Spheres enclosing a solid cylinder (axis: local z, centred at the origin)."""
    if slices is None:
        slices = int(np.clip(np.ceil(length / radius), 1, 16))
    h = length / slices / 2.0
    z = -length / 2.0 + h * (2 * np.arange(slices) + 1)
    centres = np.column_stack([np.zeros(slices), np.zeros(slices), z])
    return SphereSet(centres, np.full(slices, float(np.hypot(radius, h))))


def convex_spheres(V: NDArray[np.float64], T: NDArray[np.int64], slices: int | None = None
                   ) -> SphereSet:
    """Spheres enclosing a *solid* convex polyhedron (vertices ``V``, triangles ``T``) about
    its local z axis: cut into ``slices`` slabs along z (as :func:`cylinder_spheres` cuts a
    cylinder), each slab's piece lies in the cylinder about the z axis through its farthest
    point from that axis (a vertex of the piece: a hull vertex inside the slab or where a
    hull edge crosses a slab plane), so in the sphere about the slab's centre through that
    cylinder's rim."""
    V = np.asarray(V, dtype=float)
    T = np.asarray(T, dtype=np.int64)
    z0, z1 = float(V[:, 2].min()), float(V[:, 2].max())
    length = max(z1 - z0, 1e-9)
    rho = np.hypot(V[:, 0], V[:, 1])
    if slices is None:
        slices = int(np.clip(np.ceil(length / max(float(rho.max()), 1e-9)), 1, 16))
    planes = np.linspace(z0, z1, slices + 1)
    E = np.unique(np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1),
                  axis=0)
    a, b = V[E[:, 0]], V[E[:, 1]]
    # the farthest distance from the axis of the polyhedron's section at each plane
    at_plane = np.zeros(len(planes))
    for k, z in enumerate(planes):
        lo, hi = np.minimum(a[:, 2], b[:, 2]), np.maximum(a[:, 2], b[:, 2])
        cross = (lo <= z) & (hi >= z) & (hi > lo)
        t = (z - a[cross, 2]) / (b[cross, 2] - a[cross, 2])
        P = a[cross, :2] + t[:, None] * (b[cross, :2] - a[cross, :2])
        on = np.abs(V[:, 2] - z) <= 0.0
        r = [np.hypot(P[:, 0], P[:, 1]).max()] if len(P) else []
        r += [rho[on].max()] if on.any() else []
        at_plane[k] = max(r) if r else 0.0
    centres, radii = [], []
    for k in range(slices):
        inside = (V[:, 2] >= planes[k]) & (V[:, 2] <= planes[k + 1])
        r = max(at_plane[k], at_plane[k + 1], float(rho[inside].max()) if inside.any() else 0.0)
        h = (planes[k + 1] - planes[k]) / 2.0
        centres.append([0.0, 0.0, planes[k] + h])
        radii.append(float(np.hypot(r, h)) * (1.0 + 1e-9) + 1e-12)
    return SphereSet(np.asarray(centres), np.asarray(radii))


def convex_triangles(geometry) -> NDArray[np.int64]:
    """Triangles ``[k, 3]`` of a Coal ``Convex`` (vertex indices into its points)."""
    return np.array([[t[0], t[1], t[2]] for t in
                     (geometry.polygons(i) for i in range(geometry.num_polygons))],
                    dtype=np.int64).reshape(-1, 3)


def cache_folder() -> Path:
    """The folifarm cache folder: ``$FOLIFARM_CACHE_DIR``, else ``$XDG_CACHE_HOME/folifarm``
    (default ``~/.cache/folifarm``), as for the problem cache."""
    env = os.environ.get("FOLIFARM_CACHE_DIR")
    return Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")
                                      ) / "folifarm"


def mesh_arrays(geometry) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Vertices ``[n, 3]`` and triangles ``[m, 3]`` of a Coal BVH model."""
    V = np.asarray(geometry.vertices(), dtype=float)
    T = np.array([[t[0], t[1], t[2]] for t in
                  (geometry.tri_indices(i) for i in range(geometry.num_tris))], dtype=np.int64)
    return V, T


def mesh_spheres(V: NDArray[np.float64], T: NDArray[np.int64], k: int = MESH_SPHERES
                 ) -> SphereSet:
    """:func:`spheres_of_triangles`, cached on disk by the hash of the mesh's own vertex and
    triangle arrays (exactly what Coal checks) and ``k``."""
    h = hashlib.sha256(np.ascontiguousarray(V).tobytes())
    h.update(np.ascontiguousarray(T).tobytes())
    name = f"v{MODEL_VERSION}-{h.hexdigest()[:20]}-{k}-{MAX_EDGE:g}.npz"
    file = cache_folder() / "spheres" / name
    if file.is_file():
        try:
            with np.load(file) as z:
                return SphereSet(z["centres"], z["radii"])
        except (OSError, ValueError, KeyError):
            pass  # a broken cache entry is rebuilt below
    s = spheres_of_triangles(V, T, k)
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        tmp = file.with_name(f"{file.stem}.{os.getpid()}.tmp.npz")
        np.savez(tmp, centres=s.centres, radii=s.radii)
        os.replace(tmp, file)
    except OSError:
        pass  # read-only home: keep the in-memory result
    return s


_MESH_MEMO: dict[tuple, SphereSet] = {}


def geometry_spheres(go: pin.GeometryObject, n_mesh: int = MESH_SPHERES) -> SphereSet:
    """Spheres enclosing one Pinocchio geometry object, in its parent joint's frame. Mesh
    results are kept in memory per mesh file, scale and count (every world of a process
    shares the robot's link meshes)."""
    import coal

    g = go.geometry
    X = go.placement.homogeneous
    if isinstance(g, coal.Box):
        s = box_spheres(np.asarray(g.halfSide))
    elif isinstance(g, coal.Sphere):
        s = SphereSet(np.zeros((1, 3)), np.array([float(g.radius)]))
    elif isinstance(g, coal.Cylinder):
        s = cylinder_spheres(float(g.radius), 2.0 * float(g.halfLength))
    elif isinstance(g, coal.ConvexBase):  # a mesh object's hull (solid)
        s = convex_spheres(np.asarray(g.points(), dtype=float), convex_triangles(g))
    elif hasattr(g, "vertices"):
        key = (str(go.meshPath), tuple(np.asarray(go.meshScale, float)), n_mesh,
               int(g.num_vertices), int(g.num_tris))
        if go.meshPath and key in _MESH_MEMO:
            s = _MESH_MEMO[key]
        else:
            s = mesh_spheres(*mesh_arrays(g), n_mesh)
            if go.meshPath:
                _MESH_MEMO[key] = s
    else:
        raise TypeError(f"no sphere model for geometry {go.name!r} ({type(g).__name__})")
    return s.transformed(X)
