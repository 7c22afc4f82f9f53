#!/usr/bin/env bash
# A virtualenv with LeRobot 0.4.4 beside the project's CPU torch 2.13.0, for the slow test
# test_lerobot_load.py (LeRobot pins torch < 2.11, so it cannot go into .venv):
#
#   bash tests/annotate/export/lerobot_venv.sh [/tmp/lerobot-venv]
#   SCE_LEROBOT_PYTHON=/tmp/lerobot-venv/bin/python .venv/bin/python -m pytest -m slow \
#       tests/annotate/export/test_lerobot_load.py
#
# pip never resolves torch here (it would pull a multi-GB CUDA build): torch is pinned first,
# LeRobot, torchvision and torchcodec go in with --no-deps, and the dataset code's own
# dependencies are named one by one. torchvision 0.25.0 is the newest that LeRobot
# 0.4.4 allows and the last with torchvision.io.VideoReader, which LeRobot's pyav decoding
# backend calls; its compiled ops do not load beside torch 2.13, which the loader works around
# (lerobot_loader.py). torchcodec 0.13.0 is the one built for torch 2.13.
set -euo pipefail
venv="${1:-/tmp/lerobot-venv}"
python3.11 -m venv "$venv"
pip="$venv/bin/pip"
# The same torch as the project's, installed the way scripts/setup.sh installs it.
"$pip" install -q torch==2.13.0
"$pip" install -q --no-deps lerobot==0.4.4 torchvision==0.25.0 accelerate
# LeRobot's other decoding backend; it needs FFmpeg's shared libraries (apt-get install ffmpeg),
# and the torchcodec case of the test is skipped where they are absent.
"$pip" install -q --no-deps torchcodec==0.13.0
"$pip" install -q "datasets>=4.8,<4.9" "huggingface-hub<0.36" draccus==0.10.0 "av>=15,<16" \
    jsonlines einops deepdiff imageio imageio-ffmpeg safetensors psutil termcolor pillow \
    packaging "setuptools<81" pandas pyarrow numpy
echo "LeRobot venv ready: SCE_LEROBOT_PYTHON=$venv/bin/python"
