"""Offscreen rendering (moderngl on EGL) and sequence previews (MP4 videos, contact sheets).

Every name is loaded on first use, so ``import grip.render.cli`` (``grip --help``) imports no numpy:
``grip.render.scene``: ``Camera``, ``Renderer``, camera helpers, colours (no torch import);
``grip.render.preview``: ``render_preview`` (side-by-side MP4 + contact sheet), ``render_file`` (the
same of a sequence file), ``render_video`` (one view), the input checks; ``grip.render.posing``:
``SequencePoser`` (CPU posing in batches),
``SequenceScene`` (the meshes on the GPU); ``grip.render.cameras``: ``CameraPlan``, ``plan_cameras``;
``grip.render.video``: ``VideoWriter`` (libx264), ``write_preview_video`` (the side-by-side MP4);
``grip.render.sheet``: ``write_contact_sheet``, ``keyframes``; ``grip.render.labels``: text labels.
The body's CPU skinning is ``grip.body.skinning``.
"""

from __future__ import annotations

import importlib

# name -> the module that defines it, imported on first access
_LAZY = {
    "COLORS": "scene",
    "Camera": "scene",
    "Mesh": "scene",
    "RenderError": "scene",
    "Renderer": "scene",
    "distance_colors": "scene",
    "fit_camera": "scene",
    "follow_cameras": "scene",
    "view_direction": "scene",
    "wide_camera": "scene",
    "load_object_mesh": "preview",
    "object_mesh_path": "preview",
    "prepare": "preview",
    "render_file": "preview",
    "render_preview": "preview",
    "render_video": "preview",
    "CameraPlan": "cameras",
    "plan_cameras": "cameras",
    "SequencePoser": "posing",
    "SequenceScene": "posing",
    "VideoWriter": "video",
    "write_preview_video": "video",
    "keyframes": "sheet",
    "write_contact_sheet": "sheet",
}

__all__ = list(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(f"grip.render.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'grip.render' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
