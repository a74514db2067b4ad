"""Digests of the demo scene's frames under each preset and path (320x180, second frame):
two commits render the demo bit-identically when their outputs match. Prints JSON."""
import hashlib, json
import numpy as np
import rawk
from rawk import demo
out = {}
for name, settings in {"default": {}, "balanced": {"preset": "balanced"}, "fast": {"preset": "fast"},
                       "reference": {"preset": "reference"}, "forward": {"pipeline": "forward"}, "compact": {"gbuffer": "compact", "light_bounds": "tiled"}, "compute": {"light_bounds": "compute"}}.items():
    scene = demo.demo_scene() if hasattr(demo, "demo_scene") else demo.build()
    with rawk.Renderer(320, 180, settings=rawk.Settings(**settings)) as r:
        for i in range(2):
            f = r.render(scene, outputs=("color", "hdr", "depth"))
        h = hashlib.sha1()
        for a in (f.color, f.hdr, f.depth):
            h.update(np.ascontiguousarray(a).tobytes())
        out[name] = h.hexdigest()
print(json.dumps(out, indent=1))
