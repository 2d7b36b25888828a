"""Offscreen rendering (moderngl on EGL) and sequence previews (MP4 videos, contact sheets).

``grip.render.scene``: ``Camera``, ``Renderer``, camera helpers, colours (no torch import).
``grip.render.preview``: ``render_preview`` (side-by-side MP4 + contact sheet) and
``render_video`` (one view), loaded on first use.
"""

from grip.render.scene import (
    COLORS,
    Camera,
    Mesh,
    Renderer,
    RenderError,
    distance_colors,
    fit_camera,
    follow_cameras,
    view_direction,
    wide_camera,
)

_PREVIEW = ("load_object_mesh", "object_mesh_path", "render_preview", "render_video")

__all__ = [
    "COLORS",
    "Camera",
    "Mesh",
    "RenderError",
    "Renderer",
    "distance_colors",
    "fit_camera",
    "follow_cameras",
    "view_direction",
    "wide_camera",
    *_PREVIEW,
]


def __getattr__(name: str):
    if name in _PREVIEW:
        from grip.render import preview

        return getattr(preview, name)
    raise AttributeError(f"module 'grip.render' has no attribute {name!r}")
