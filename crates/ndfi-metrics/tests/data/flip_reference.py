# Reference FLIP values from NVIDIA's own implementation (PyPI `flip-evaluator`)
# for the fixed 8-bit sRGB image pairs that crates/ndfi-metrics/tests/flip_reference.rs builds.
import numpy as np, flip_evaluator as flip
W, H = 64, 48
y, x = np.mgrid[0:H, 0:W]
def base():
    r = (x * 4 + y * 2) % 256
    g = (x * 3 + 40) % 256
    b = ((x // 8 + y // 8) % 2) * 160 + 40
    return np.stack([r, g, b], axis=-1)
def perturbed(k):
    d = ((x * 13 + y * 7) % 11 - 5) * k
    return np.clip(base() + d[..., None], 0, 255)
for k in (1, 4, 12):
    a = base().astype(np.float32) / 255.0
    b = perturbed(k).astype(np.float32) / 255.0
    _, mean, params = flip.evaluate(a, b, "LDR")
    print(k, repr(float(mean)))
print(params["ppd"])
