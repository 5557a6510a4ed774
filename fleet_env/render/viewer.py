"""The envs' ``render()``: Gymnasium's ``"rgb_array"`` frames and the ``"human"`` window."""

from __future__ import annotations

import numpy as np

from fleet_env.render.config import RenderConfig
from fleet_env.render.frame import FrameRenderer, import_pygame
from fleet_env.render.snapshot import snapshot_of
from fleet_env.validation import check_positive

RENDER_MODES = ("human", "rgb_array")


def check_render_mode(render_mode: str | None) -> str | None:
    """``render_mode`` if it is None or one of :data:`RENDER_MODES`, else ``ValueError``."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be one of {list(RENDER_MODES)} or None, "
                         f"got {render_mode!r}")
    return render_mode


class EnvViewer:
    """Renders sub-environment 0 of a simulator in one render mode.

    ``"rgb_array"``: :meth:`render` returns the frame ``(height, width, 3)`` uint8 and needs no
    display. ``"human"``: :meth:`render` shows the frame in a pygame window paced at ``fps``
    and returns None; on a server without a display set ``SDL_VIDEODRIVER=dummy``.
    """

    def __init__(self, render_mode: str, fps: float, config: RenderConfig | None = None) -> None:
        if check_render_mode(render_mode) is None:
            raise ValueError("EnvViewer needs a render_mode, got None")
        self.render_mode = render_mode
        self.fps = check_positive("fps", fps)
        self.renderer = FrameRenderer(config)
        self._window = None
        self._clock = None

    def render(self, sim) -> np.ndarray | None:
        frame = self.renderer.draw(snapshot_of(sim))
        if self.render_mode == "rgb_array":
            return frame
        self._show()
        return None

    def _show(self) -> None:
        pygame = import_pygame()
        if self._window is None:
            try:
                pygame.display.init()
                self._window = pygame.display.set_mode(self.renderer.surface.get_size())
            except pygame.error as error:
                raise RuntimeError(
                    f"render_mode='human' needs a display ({error}); on a server without "
                    f"one set SDL_VIDEODRIVER=dummy, or use render_mode='rgb_array'") from error
            pygame.display.set_caption("fleet_env")
            self._clock = pygame.time.Clock()
        pygame.event.pump()
        self._window.blit(self.renderer.surface, (0, 0))
        pygame.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        """Close the window (if one was opened)."""
        if self._window is not None:
            import_pygame().display.quit()
            self._window = None
            self._clock = None
