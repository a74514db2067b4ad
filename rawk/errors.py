"""The exception types of rawk's public API.

Every error a user can cause is one of these, with a message that names the file, the
JSON path or the object, and what was expected.
"""

# The name rawk is installed under ("rawk" on the package index is an unrelated project).
DISTRIBUTION = "rawk-render"


def install_hint(extra: str) -> str:
    """The pip command that installs an optional extra of this distribution."""
    return f"pip install '{DISTRIBUTION}[{extra}]'"


class RawkError(Exception):
    """Base class of every error rawk raises on purpose."""


class SceneError(RawkError, ValueError):
    """A scene (file, JSON field, mesh or light) is invalid."""


class SettingsError(RawkError, ValueError):
    """A setting is unknown or out of its valid range."""


class ContextError(RawkError, RuntimeError):
    """No usable OpenGL context, a GL limit exceeded, or a shader/framebuffer failure."""


class PipelineError(RawkError, ValueError):
    """The stages of a pipeline do not fit together: a slot read that no stage writes, two
    stages writing one slot, a cycle, or a stage name that is not there."""


class RawkWarning(UserWarning):
    """Something rawk recovered from (a corrupt cache or manifest line) and says so."""
