"""Scenes: the TOML format (:mod:`.schema`), its validation (:mod:`.load`, :mod:`.build`,
:mod:`.checker`), safe expressions (:mod:`.expressions`) and the scene → rod set-up
(:mod:`.setup`)."""

from derod.scene.load import (
    list_scenes,
    load_scene,
    parse_override,
    resolve_scene_path,
    scene_from_dict,
)
from derod.scene.schema import BOUNDARY_KINDS, SCHEMA, SOLVER_METHODS
from derod.scene.spec import (
    BoundarySpec,
    LancretSpec,
    OutputSpec,
    RodSpec,
    Scene,
    SolverSpec,
    StartSpec,
)

__all__ = [
    "BOUNDARY_KINDS", "SCHEMA", "SOLVER_METHODS", "BoundarySpec", "LancretSpec", "OutputSpec",
    "RodSpec", "Scene", "SolverSpec", "StartSpec", "list_scenes", "load_scene",
    "parse_override", "resolve_scene_path", "scene_from_dict",
]
