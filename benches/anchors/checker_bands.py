"""checker_bands.py - the `textured-checker` plane's error per distance band, per filter.

Usage: python3 benches/anchors/checker_bands.py FOLEY_BINARY PIPELINE OUT_DIR

Renders the scene at 96^2 (seed 7) as tests/textures.rs does: the reference is `nearest` at
256 spp (the pixel-box integral of the base level's texels), against which anisotropic and
trilinear at 1 spp and nearest at 16 and 1 spp are compared as rmse over the whole image and
over three bands of the rows that hold the plane (far, middle, near). Needs numpy.
"""
import subprocess, sys, numpy as np
foley, pipe, out = sys.argv[1], sys.argv[2], sys.argv[3]
def render(f, spp):
    p = f"{out}/{pipe}-{f}-{spp}.pfm"
    subprocess.run([foley, "render", "textured-checker", "--pipeline", pipe, "--width", "96", "--height", "96",
                    "--spp", str(spp), "--seed", "7", "--set", f"texture_filter={f}", "-o", p], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    d = open(p, "rb").read()
    parts = d.split(b"\n", 3)
    w, h = map(int, parts[1].split()); scale = float(parts[2])
    a = np.frombuffer(parts[3], dtype="<f4" if scale < 0 else ">f4").reshape(h, w, 3)[::-1]
    return a
ref = render("nearest", 256)
lit = np.nonzero(ref.max(axis=(1, 2)) > 0)[0]
lo, hi = lit[0], lit[-1] + 1
k = (hi - lo) // 3
rows = [("far", slice(lo, lo + k)), ("middle", slice(lo + k, lo + 2 * k)), ("near", slice(lo + 2 * k, hi))]
for f, spp in [("anisotropic", 1), ("trilinear", 1), ("nearest", 16), ("nearest", 1)]:
    a = render(f, spp)
    e = [np.sqrt(((a[r] - ref[r]) ** 2).mean()) for _, r in rows]
    t = np.sqrt(((a - ref) ** 2).mean())
    print(f"{pipe:16} {f:12} {spp:3} spp  all {t:.4f}  " + "  ".join(f"{n} {x:.4f}" for (n, _), x in zip(rows, e)))
