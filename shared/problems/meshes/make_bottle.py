"""Write ``bottle.stl`` beside this script: the rounded bottle of ``simple-mesh.yaml``.

A surface of revolution (trimesh's ``creation.revolve``) of the half profile
:data:`PROFILE` (radius, height in m) about z, in :data:`SECTIONS` sections: a 5.2 cm body
chamfered at its flat base, a rounded shoulder and a 2.5 cm neck, 12.5 cm tall, watertight,
standing in its resting pose (base at z = 0, normal -z). Its convex hull, the object's
collision shape, fills the concave neck. Run ``python shared/problems/meshes/make_bottle.py``
to regenerate it; the file is written by this project and is under its licence (see
README.md here).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

PROFILE = (
    (0.0, 0.0), (0.022, 0.0), (0.026, 0.004),         # flat base, chamfered
    (0.026, 0.075),                                    # body
    (0.0245, 0.084), (0.021, 0.092), (0.016, 0.099),   # shoulder
    (0.0125, 0.105), (0.0125, 0.122), (0.011, 0.125),  # neck and lip
    (0.0, 0.125),
)
SECTIONS = 24


def bottle():
    """The bottle as a ``trimesh.Trimesh`` (m)."""
    import trimesh

    return trimesh.creation.revolve(np.asarray(PROFILE, dtype=float), sections=SECTIONS)


def main() -> Path:
    out = Path(__file__).with_name("bottle.stl")
    out.write_bytes(bottle().export(file_type="stl"))
    return out


if __name__ == "__main__":
    print(main())
