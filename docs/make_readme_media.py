"""Regenerate the README's pictures: ``fleet_s2.gif`` and ``fleet_s2_episode.png``.

Thesis scenario S2 (SPEC §7.1), three followers, known dynamics, truth localization, driven
by the reference controller C1-FF (``baselines.make_policy("pf_fbl_ff", env)``)::

    python docs/make_readme_media.py            # writes next to this script
"""

from __future__ import annotations

import argparse
from pathlib import Path

import baselines
import fleet_env
from fleet_env.render import RenderConfig, plots
from fleet_env.render.video import record_video


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    config = RenderConfig(width=560, height=240, view="track", body_scale=0.45,
                          show_sensing=False, show_grid=False, font_size=15,
                          text_corner="top-right", trail_length=400,
                          controller_name="C1-FF (pf_fbl_ff)")
    env = fleet_env.parallel_env(n_followers=3, scenario="thesis_s2", render_mode="rgb_array",
                                 render_config=config)
    policy = baselines.make_policy("pf_fbl_ff", env)
    # one frame per simulated second, played at 12 frames/s
    gif, record = record_video(env, policy, args.out / "fleet_s2.gif", seed=args.seed,
                               frame_every=20, fps=12, label="C1-FF")
    png = plots.save_figure(plots.plot_episode(record), args.out / "fleet_s2_episode.png",
                            dpi=80)
    print(f"wrote {gif} ({gif.stat().st_size / 1e6:.2f} MB), {png}; final shape error "
          f"{record.fleet_rms('shape_error')[0, -1]:.4f} m")


if __name__ == "__main__":
    main()
