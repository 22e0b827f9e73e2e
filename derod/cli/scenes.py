"""``derod scenes``: list the scenes shipped with derod (name and title)."""

from __future__ import annotations

import argparse

from derod.scene import list_scenes


def add_args(parser: argparse.ArgumentParser) -> None:
    parser.epilog = "Run one with `derod relax NAME`; check your own with `derod validate FILE`."


def run(args: argparse.Namespace) -> int:
    scenes = list_scenes()
    if not scenes:
        print("no packaged scenes found")
        return 0
    width = max(len(name) for name, _ in scenes)
    for name, title in scenes:
        print(f"{name:<{width}}  {title}")
    return 0
