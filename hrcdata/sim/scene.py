"""A PyBullet scene of its own: a headless client, a scratch folder, simple bodies.

Every cell owns one `Scene` (so cells in one process never share PyBullet state) and
closes it when done; the scratch folder holds generated meshes, textures and URDFs.
"""

from __future__ import annotations

import shutil
import tempfile

from hrcdata.sim.bullet import connect_direct


class Scene:
    """A DIRECT PyBullet client (`pb`, `client`) and a scratch folder (`tmpdir`)."""

    def __init__(self, prefix: str = "hrcdata_scene_"):
        self.tmpdir = tempfile.mkdtemp(prefix=prefix)
        try:
            self.pb = connect_direct()
        except BaseException:
            shutil.rmtree(self.tmpdir, ignore_errors=True)
            raise
        self.client = self.pb._client
        self._closed = False

    def box(self, half, position, color, collision: bool = False, orientation=None) -> int:
        """A static box body (visual, and collision shape if asked)."""
        pb = self.pb
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=color, specularColor=[0.05] * 3)
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half) if collision else -1
        if orientation is None:
            return pb.createMultiBody(0, col, vis, position)
        return pb.createMultiBody(0, col, vis, position, orientation)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self.pb.disconnect()
            except Exception:
                pass
            shutil.rmtree(self.tmpdir, ignore_errors=True)


class SceneOwner:
    """A cell that owns `self.scene`: `close()` closes it, and the cell is a context manager."""

    scene: Scene

    def close(self) -> None:
        self.scene.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
