"""The exception types of rawk's public API.

Every error a user can cause is one of these, with a message that names the file, the
JSON path or the object, and what was expected.
"""


class RawkError(Exception):
    """Base class of every error rawk raises on purpose."""


class SceneError(RawkError, ValueError):
    """A scene (file, JSON field, mesh or light) is invalid."""


class SettingsError(RawkError, ValueError):
    """A setting is unknown or out of its valid range."""


class ContextError(RawkError, RuntimeError):
    """No usable OpenGL context, a GL limit exceeded, or a shader/framebuffer failure."""
