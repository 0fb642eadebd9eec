"""What the MeshCat scenes of the I-AUV are made of, shared by the viewer and the replay: the
display frame (the NED world shown z-up), the colours, one merged triangle mesh for a set of
octree cells, and compact animation tracks.

It knows nothing of a run or of a viewer: :mod:`tpqp.viz.viewer` draws with it,
:mod:`tpqp.viz.replay` animates a run with it (and with a viewer).
"""

from __future__ import annotations

from typing import Any

import meshcat.geometry as mg
import numpy as np
from meshcat.animation import AnimationClip
from scipy.spatial.transform import Rotation

from tpqp.errors import ViewerError

# NED world -> MeshCat's z-up display frame: rotation of pi about x.
NED_TO_DISPLAY = np.diag([1.0, -1.0, -1.0])

# colours (0xRRGGBB)
SPHERE_IDLE_COLOR = {1: 0x2E86C1, 2: 0x28B463}
SPHERE_ACTIVE_COLOR = 0xE74C3C
CELL_COLOR = {1: 0x7F8C8D, 2: 0xE67E22}
CELL_OPACITY = {1: 0.22, 2: 0.65}
STRUCTURE_COLOR = 0xB3B6B7  # the full-resolution map, drawn under the cells of the modes
PATH_COLOR = {1: (1.0, 0.85, 0.0), 2: (1.0, 0.3, 0.1)}
ROUTE_COLOR = (0.56, 0.27, 0.68)  # planned routes: via-points of the frame
WAYPOINT_MARKER_COLOR = 0xFF00FF
TARGET_MARKER_COLOR = 0xC0392B


# -- geometry helpers ---------------------------------------------------------------------------
# For each of the 6 face directions: the unit normal and the 4 corners of the face of a unit
# cube centred at the origin, counter-clockwise seen from outside.
_FACE_NORMALS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
)
_FACE_CORNERS = 0.5 * np.array(
    [
        [[1, -1, -1], [1, 1, -1], [1, 1, 1], [1, -1, 1]],
        [[-1, -1, -1], [-1, -1, 1], [-1, 1, 1], [-1, 1, -1]],
        [[-1, 1, -1], [-1, 1, 1], [1, 1, 1], [1, 1, -1]],
        [[-1, -1, -1], [1, -1, -1], [1, -1, 1], [-1, -1, 1]],
        [[-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]],
        [[-1, -1, -1], [-1, 1, -1], [1, 1, -1], [1, -1, -1]],
    ]
)


def merged_box_mesh(
    centers: np.ndarray, size: float, shared_vertices: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """One triangle mesh for a set of equal axis-aligned cubes (octree cells).

    Faces shared by two cells of the set are left out, so a solid block of cells costs only
    its outer surface. Each kept face has its own 4 vertices (flat normals), unless
    ``shared_vertices``: then faces meeting at a corner share its vertex, about 4 times fewer
    vertices for a full-resolution map (the normals are then averaged at the corners).

    Args:
        centers: cell centres (k, 3) [m].
        size: cell edge length [m].
        shared_vertices: merge the coincident corners of the faces.

    Returns:
        ``(vertices (v, 3) float32, faces (2 f, 3) uint32)`` for ``f`` exposed faces, with
        ``v = 4 f`` unless ``shared_vertices``.

    Raises:
        ViewerError: centres not of shape (k, 3), or a non-positive size.
    """
    centers = np.asarray(centers, dtype=float)
    if centers.ndim != 2 or centers.shape[1] != 3:
        raise ViewerError(f"cell centres must have shape (k, 3), got {centers.shape}")
    if not size > 0.0:
        raise ViewerError(f"cell size must be positive, got {size}")
    if len(centers) == 0:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    index = np.floor(centers / size).astype(np.int64)
    index -= index.min(axis=0) - 1  # every neighbour index is >= 0
    span = index.max(axis=0) + 2
    strides = np.array([span[1] * span[2], span[2], 1], dtype=np.int64)
    occupied = np.unique(index @ strides)
    corner_blocks = []
    for normal, corners in zip(_FACE_NORMALS, _FACE_CORNERS, strict=True):
        neighbour = (index + normal) @ strides
        exposed = ~np.isin(neighbour, occupied, assume_unique=False)
        corner_blocks.append(centers[exposed][:, None, :] + size * corners[None, :, :])
    quads = np.concatenate(corner_blocks)  # (f, 4, 3)
    first = 4 * np.arange(len(quads), dtype=np.uint32)[:, None]
    triangles = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
    faces = np.concatenate([first + triangles[0], first + triangles[1]], axis=1).reshape(-1, 3)
    if not shared_vertices:
        return quads.reshape(-1, 3).astype(np.float32), faces.astype(np.uint32)
    # corners lie on the grid of half cells: pack their integer coordinates into one key each
    corner_index = np.rint(quads.reshape(-1, 3) * (2.0 / size)).astype(np.int64)
    corner_index -= corner_index.min(axis=0)
    corner_span = corner_index.max(axis=0) + 1
    keys = corner_index @ np.array([corner_span[1] * corner_span[2], corner_span[2], 1])
    unique_keys, first_of, remap = np.unique(keys, return_index=True, return_inverse=True)
    vertices = quads.reshape(-1, 3)[first_of].astype(np.float32)
    return vertices, remap.reshape(-1)[faces].astype(np.uint32)


def display_transform(center: np.ndarray) -> np.ndarray:
    """4x4 transform from the NED world to the display frame, ``center`` at the origin."""
    transform = np.eye(4)
    transform[:3, :3] = NED_TO_DISPLAY
    transform[:3, 3] = -NED_TO_DISPLAY @ np.asarray(center, dtype=float)
    return transform


def pose_matrix(position: np.ndarray, quaternion_xyzw: np.ndarray) -> np.ndarray:
    """4x4 homogeneous matrix of a position and an (x, y, z, w) quaternion."""
    matrix = np.eye(4)
    matrix[:3, :3] = Rotation.from_quat(np.asarray(quaternion_xyzw, dtype=float)).as_matrix()
    matrix[:3, 3] = position
    return matrix


def safe_name(name: str) -> str:
    return name.replace("/", "_").replace(" ", "_") or "unnamed"


# -- compact animation tracks -------------------------------------------------------------------
class ArrayTrack:
    """A keyframe track lowered as flat typed arrays (three.js ``times`` / ``values``).

    ``meshcat.animation.AnimationTrack`` lowers every key as ``{time, value}`` map entries
    (about 60 bytes per vector key); three.js ``KeyframeTrack.parse`` also accepts flat
    ``times`` and ``values`` arrays, which this class sends as float32 typed arrays (4 bytes a
    number). Boolean tracks (``visible``) keep a list of booleans, as three.js wants.

    Attributes:
        name: the animated property (``position``, ``quaternion``, ``visible``...).
        jstype: three.js track type (``vector3``, ``quaternion``, ``boolean``, ``number``).
        times: key times (n,), in clip frames (seconds when the clip's fps is 1).
        values: key values (n, d) or (n,).
    """

    __slots__ = ("name", "jstype", "times", "values")

    def __init__(self, name: str, jstype: str, times: np.ndarray, values: np.ndarray) -> None:
        times = np.asarray(times, dtype=float)
        values = np.asarray(values)
        if times.ndim != 1 or len(values) != len(times) or len(times) == 0:
            raise ViewerError(
                f"track '{name}': need one value per key time and at least one key, got "
                f"{times.shape} times and {values.shape} values"
            )
        self.name = name
        self.jstype = jstype
        self.times = times
        self.values = values

    def lower(self) -> dict[str, Any]:
        """The three.js JSON of the track, with typed arrays as msgpack extensions."""
        if self.jstype == "boolean":
            values: Any = [bool(v) for v in self.values]
        else:
            values = mg.pack_numpy_array(self.values.astype(np.float32).ravel())["array"]
        return {
            "name": "." + self.name,
            "type": self.jstype,
            "times": mg.pack_numpy_array(self.times.astype(np.float32))["array"],
            "values": values,
        }


def boolean_change_track(name: str, times: np.ndarray, flags: np.ndarray) -> ArrayTrack:
    """A ``boolean`` track keeping only the first key and the keys where the value changes."""
    flags = np.asarray(flags, dtype=bool)
    keep = np.ones(len(flags), dtype=bool)
    keep[1:] = flags[1:] != flags[:-1]
    return ArrayTrack(name, "boolean", np.asarray(times)[keep], flags[keep])


def new_clip() -> AnimationClip:
    """An animation clip whose key times are seconds (fps 1)."""
    return AnimationClip(fps=1)
