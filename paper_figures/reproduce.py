"""Reproduce the paper's figures from committed data and checkpoints.

    .venv/bin/python paper_figures/reproduce.py [--out paper_figures/figures] [--quick]

Today this builds the nominal 1.8 m model, prints its summary, writes its MJCF, draws
Figure 1 (the model at 1.4, 1.8 and 2.2 m), Fig. 2 (torso angle in single support, from
the committed walking log) and Fig. 6 (the global policy's training reward, from the
committed training CSV). Each data figure joins here as it lands.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))  # the fig_<n>.py scripts beside this one


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "figures", help="output folder")
    parser.add_argument("--quick", action="store_true", help="smallest settings (smoke test)")
    args = parser.parse_args(argv)

    from research.cli import model_summary
    from research.envs.mjcf import build_mjcf
    from research.envs.render import save_statures_figure

    args.out.mkdir(parents=True, exist_ok=True)
    summary = model_summary(1.8)
    print(json.dumps({k: summary[k] for k in ("height_m", "total_mass_kg", "human_mass_kg", "device_mass_kg",
                                              "leg_length_m", "timestep_s", "segments")}, indent=2))
    (args.out / "exo_biped_1.8m.xml").write_text(build_mjcf(1.8))
    heights = (1.8,) if args.quick else (1.4, 1.8, 2.2)
    fig = save_statures_figure(args.out / "fig_1_statures.png", heights_m=heights)
    print(f"wrote {args.out / 'exo_biped_1.8m.xml'} and {fig}")

    import fig_2
    import fig_6

    print(f"wrote {fig_2.draw(args.out / 'fig_2.png')}")
    print(f"wrote {fig_6.draw(args.out / 'fig_6.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
