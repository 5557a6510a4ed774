"""Seeing the fleet: frames (pygame, imported lazily), episode plots and videos.

Importing this package loads neither pygame nor matplotlib; they are imported on first use.
Imports: the rest of :mod:`fleet_env` (records, config, formation), pygame and matplotlib
inside functions; nothing imports this package but the env adapters and the application.

>>> import fleet_env
>>> from fleet_env.render import RenderConfig
>>> env = fleet_env.parallel_env(render_mode="rgb_array",
...                              render_config=RenderConfig(view="track", controller_name="zero"))
>>> _ = env.reset(seed=0)
>>> env.render().shape
(640, 640, 3)
"""

from fleet_env.render.config import Palette, RenderConfig
from fleet_env.render.frame import FrameRenderer
from fleet_env.render.snapshot import SceneSnapshot, snapshot_of
from fleet_env.render.view import ScreenTransform, view_box
from fleet_env.render.viewer import RENDER_MODES, EnvViewer, check_render_mode

__all__ = ["RENDER_MODES", "EnvViewer", "FrameRenderer", "Palette", "RenderConfig",
           "SceneSnapshot", "ScreenTransform", "check_render_mode", "snapshot_of", "view_box"]
