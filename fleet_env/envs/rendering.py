"""``render_mode`` handling, ``render()`` and ``close()`` shared by the fleet's env views.

Rendering itself lives in :mod:`fleet_env.render`; it is imported only by an env created
with a ``render_mode``, so pygame is never loaded otherwise.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import logger


class RenderingMixin:
    """Gymnasium-style rendering for a view with a ``simulator`` and ``metadata``.

    ``"rgb_array"``: ``render()`` returns the frame ``(H, W, 3)`` uint8 (no display needed).
    ``"human"``: ``reset()``/``step()`` draw a pygame window at ``metadata["render_fps"]``
    (= 1 / control_dt); headless with ``SDL_VIDEODRIVER=dummy``. ``render_config`` is a
    :class:`fleet_env.render.RenderConfig`.
    """

    metadata: dict[str, Any]

    def _init_rendering(self, render_mode: str | None, render_config: Any,
                        control_dt: float) -> None:
        modes = self.metadata["render_modes"]
        if render_mode is not None and render_mode not in modes:
            raise ValueError(f"render_mode must be one of {modes} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1.0 / control_dt}
        self._viewer = None
        if render_mode is not None:
            from fleet_env.render.viewer import EnvViewer  # lazy: pygame only when rendering
            self._viewer = EnvViewer(render_mode, self.metadata["render_fps"], render_config)
        elif render_config is not None:
            raise ValueError("render_config needs a render_mode ('human' or 'rgb_array')")

    def _render_human(self) -> None:
        """Called at the end of ``reset()`` and ``step()``: draws the window in human mode."""
        if self.render_mode == "human":
            self._viewer.render(self.simulator)

    def render(self) -> np.ndarray | None:
        """``"rgb_array"``: the frame (H, W, 3) uint8; ``"human"``: draws the window (already
        done by ``reset``/``step``) and returns None."""
        if self._viewer is None:
            logger.warn("render() called without a render_mode; create the env with "
                        "render_mode='rgb_array' or 'human'")
            return None
        return self._viewer.render(self.simulator)

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
