"""``derod scenes``: list the scenes shipped with derod (name and title); ``derod scenes NAME``
prints that scene's TOML, a template to copy (``derod scenes fig1b > my.toml``)."""

from __future__ import annotations

import argparse
import difflib
import sys

from derod.errors import DerodError
from derod.scene import list_scenes
from derod.scene.load import _packaged_dir


def add_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", nargs="?", metavar="NAME",
                        help="print this packaged scene's TOML (a template: "
                             "`derod scenes fig1b > my.toml`, then `derod relax my.toml`)")
    parser.epilog = ("Run one with `derod relax NAME`; copy one with `derod scenes NAME > "
                     "FILE.toml`; check your own with `derod validate FILE`.")


def scene_text(name: str) -> str:
    """The TOML text of the packaged scene ``name``; DerodError naming the known ones."""
    names = [n for n, _ in list_scenes()]
    if name not in names:
        close = difflib.get_close_matches(name, names, n=1)
        hint = f"did you mean '{close[0]}'? " if close else ""
        raise DerodError(f"unknown packaged scene '{name}' ({hint}available: "
                         f"{', '.join(names) or 'none'})")
    return (_packaged_dir() / f"{name}.toml").read_text(encoding="utf-8")


def run(args: argparse.Namespace) -> int:
    if args.name is not None:
        text = scene_text(args.name)
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
        return 0
    scenes = list_scenes()
    if not scenes:
        print("no packaged scenes found")
        return 0
    width = max(len(name) for name, _ in scenes)
    for name, title in scenes:
        print(f"{name:<{width}}  {title}")
    return 0
