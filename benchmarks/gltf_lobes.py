"""How far rawk's Blinn-Phong lobe is from the GGX lobe a glTF roughness stands for.

rawk maps a glTF perceptual roughness r to the Blinn-Phong power n = 2 / alpha^2 - 2 with
alpha = r^2, clamped to [0, 4095] (rawk.scene.material.roughness_power): the normalised
lobes then have equal peaks, D_BP(0) = (n + 2) / (2 pi) = 1 / (pi alpha^2) = D_GGX(0). This
measures the rest of the difference: the L1 distance between the two normalised
half-vector distributions (each integrating to 1 against cos(theta_h) over the
hemisphere),

    L1 = 2 pi  integral_0^{pi/2} |D_GGX(theta) - D_BP(theta)| cos(theta) sin(theta) dtheta

which is 0 for equal lobes and 2 for disjoint ones, and the share of each lobe beyond
twice the angle at which GGX falls to half its peak (GGX's long tail, which Blinn-Phong
lacks).
The numbers go into docs/scene-format.md ("Model-file materials"); tests/test_gltf_materials.py
holds the two in step.

    python benchmarks/gltf_lobes.py
"""
from __future__ import annotations

import numpy as np

from rawk.scene.material import ROUGH_POWER_MAX, roughness_power

ROUGHNESS = (0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 1.0)


def ggx(cos_h: np.ndarray, alpha: float) -> np.ndarray:
    a2 = alpha * alpha
    return a2 / (np.pi * (cos_h * cos_h * (a2 - 1.0) + 1.0) ** 2)


def blinn_phong(cos_h: np.ndarray, power: float) -> np.ndarray:
    return (power + 2.0) / (2.0 * np.pi) * cos_h ** power


def _grid() -> tuple[np.ndarray, np.ndarray]:
    """theta from 0 to pi/2, fine near 0 where the sharp lobes live, and its trapezoid
    weights times 2 pi cos sin (the measure of the integrals above)."""
    theta = np.concatenate([[0.0], np.geomspace(1e-7, np.pi / 2, 400_000)])
    dt = np.diff(theta)
    w = np.zeros_like(theta)
    w[:-1] += dt / 2
    w[1:] += dt / 2
    return theta, w * 2.0 * np.pi * np.cos(theta) * np.sin(theta)


def lobe_errors(roughness=ROUGHNESS) -> list[dict]:
    """Per roughness: the power, the L1 distance, each lobe's integral (a check: both 1),
    GGX's half-maximum angle and the share of each lobe beyond twice it."""
    theta, w = _grid()
    cos_h = np.cos(theta)
    rows = []
    for r in roughness:
        alpha = r * r
        power = roughness_power(r)
        g, b = ggx(cos_h, alpha), blinn_phong(cos_h, power)
        below = g < g[0] / 2.0
        half = float(theta[np.argmax(below)]) if below.any() else np.pi / 2
        far = theta > 2.0 * half
        rows.append({"roughness": r, "power": power, "l1": float((np.abs(g - b) * w).sum()),
                     "ggx_total": float((g * w).sum()), "bp_total": float((b * w).sum()),
                     "half_angle": np.degrees(half),
                     "ggx_tail": float((g * w)[far].sum()), "bp_tail": float((b * w)[far].sum())})
    return rows


def table(rows: list[dict]) -> str:
    """The Markdown table docs/scene-format.md shows."""
    out = ["| roughness | power | L1 | GGX half-maximum angle | beyond twice it: GGX | Blinn-Phong |",
           "|---|---|---|---|---|---|"]
    for row in rows:
        power = f"{row['power']:.1f}" + (" (clamped)" if row["power"] >= ROUGH_POWER_MAX else "")
        half = f"{row['half_angle']:.2f}°" if row["half_angle"] < 90 else "none (flat)"
        out.append(f"| {row['roughness']:g} | {power} | {row['l1']:.3f} | {half} | "
                   f"{row['ggx_tail']:.3f} | {row['bp_tail']:.3f} |")
    return "\n".join(out)


def main() -> None:
    rows = lobe_errors()
    for row in rows:
        assert abs(row["ggx_total"] - 1.0) < 1e-3 and abs(row["bp_total"] - 1.0) < 1e-3, row
    print(table(rows))


if __name__ == "__main__":
    main()
