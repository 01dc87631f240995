"""Scenes, windows and batches, and one module per dataset format."""

from cftraj.data.batch import SceneBatch, WindowDataset, collate_windows, identity_collate
from cftraj.data.scene import AGENT_TYPES, Scene, scene_from_table
from cftraj.data.table import load_tracks
from cftraj.data.windows import WindowSet, WindowSpec, make_windows, windows_from_scenes

__all__ = [
    "AGENT_TYPES",
    "Scene",
    "SceneBatch",
    "WindowDataset",
    "WindowSet",
    "WindowSpec",
    "collate_windows",
    "identity_collate",
    "load_tracks",
    "make_windows",
    "scene_from_table",
    "windows_from_scenes",
]
