"""Constants of the shading model that the GPU programs and the CPU reference share.

Every GLSL program gets them as ``#define``s (:data:`GLSL`), so each is written once.
"""
from __future__ import annotations

# A receiver whose distance to a light's centre is at most this fraction of its distance to
# the eye is lit head-on (N·L = 1). At the centre the light has no direction, and a receiver
# rebuilt from depth lands some ulps of its eye distance off it, on any side, where the
# direction of that tiny offset means nothing.
HEAD_ON = 1e-5

GLSL = {"HEAD_ON": f"{HEAD_ON:.9e}"}
