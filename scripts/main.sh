#!/usr/bin/env bash
# The main job: the paper's serpentine mission (CropNav-Serpentine-v0), its metrics and plot.
#     bash scripts/main.sh [--seed N] [--out PATH] [--max-steps N]    # see: cropnav serpentine -h
# Sets up .venv with the runtime dependencies and the picture extras (plot, render, video; no
# torch) on the first run. Results go to results/serpentine.{png,json} in the repo; a relative
# --out is taken from where you ran this.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/_venv.sh" "plot,render,video"
cd "$CALLER_DIR"
exec "$VENV/bin/cropnav" serpentine --out "$REPO_ROOT/results/serpentine" "$@"
