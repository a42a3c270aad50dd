"""The boundary contributions of a scene, in the order the steps ask them (`jmpm.boundary.base`)."""

from __future__ import annotations

from jmpm.boundary.footing import Footings


def contributions(scene) -> tuple:
    """The scene's boundary contributions in the order the steps ask them: the rigid footings
    (one contribution for all of them, where the scene has any), then `Scene.boundary`."""
    return ((Footings(),) if scene.footings else ()) + tuple(scene.boundary)


__all__ = ["contributions"]
