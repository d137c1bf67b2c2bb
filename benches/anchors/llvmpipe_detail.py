#!/usr/bin/env python3
"""llvmpipe_detail.py - Mesa's llvmpipe drawing the frames `examples/sphere_bench --textured` and
`--shadows` draw, so their costs can be read side by side in one run (issues 11 and 12).

Extends `../shared/anchors/llvmpipe_raster.py` (same context, FBO, timing and load meter; its
`scenes.py` gives the geometry) with what that script does not draw:

  plain      per-pixel Blinn-Phong, one light (the untextured, unshadowed frame)
  trilinear  the same, O_d times a 256^2 checker texture repeated 8x over the uvs, mipmapped,
             GL_LINEAR_MIPMAP_LINEAR
  aniso16    the same with GL_TEXTURE_MAX_ANISOTROPY 16
  shadowmap  the chapter's two-pass z-buffer: a 2048^2 depth pass from the light, then the
             plain frame testing each fragment against it (sampler2DShadow, hardware 2x2 PCF),
             both passes inside the timed frame
  area16     `cornell` only: the area light as foley samples it, 16 point lights on a 4 x 4
             grid over the lamp, a 512^2 depth pass from each (foley's area-sample face size)
             and the frame summing the 16 diffuse terms, each tested against its map
             (`plain16` is the same 16-light frame without the maps, the frame to divide by)
  gouraud, gouraud_trilinear, gouraud_aniso16
             Gouraud shading as foley's textured Gouraud does it: Blinn-Phong at the vertices,
             split into the part O_d multiplies (ambient + diffuse) and the specular part, both
             interpolated; per pixel the filtered texel times the first plus the second

Scenes: `sphere_floor` (scenes.py's 998,284-triangle UV sphere, uv from its longitude and
latitude, over an 8 m x 8 m floor 1 m below it, a point light at 3 normalize(1, 1, 2) + Y as in
sphere_bench; the depth pass is one 120-degree perspective map from the light, where foley's
point light draws a cube of six), and `cornell` (scenes.py's box, uvs by planar projection on
each quad, a point light under the ceiling's lamp with one 120-degree map looking down; foley's built-in box is a different model, so compare each
renderer's textured/plain and shadowed/plain ratios, not the Cornell frames themselves).

Needs moderngl (pip install --target DIR moderngl; PYTHONPATH=DIR) and the system Mesa.
Run:  python3 benches/anchors/llvmpipe_detail.py [--anchors ../shared/anchors] [--json out.json]
"""
import argparse, json, os, subprocess, sys, time

import numpy as np

VS = """
#version 330
uniform mat4 mvp; uniform mat4 light_mvp;
in vec3 in_pos; in vec3 in_nrm; in vec2 in_uv;
out vec3 v_n; out vec3 v_p; out vec2 v_uv; out vec4 v_l;
void main(){ gl_Position = mvp*vec4(in_pos,1.0); v_n = in_nrm; v_p = in_pos; v_uv = in_uv*8.0;
  v_l = light_mvp*vec4(in_pos,1.0); }"""
FS = """
#version 330
uniform vec3 light; uniform float point; uniform vec3 eye; uniform vec3 base;
uniform float textured; uniform float shadowed;
uniform sampler2D tex; uniform sampler2DShadow depth;
in vec3 v_n; in vec3 v_p; in vec2 v_uv; in vec4 v_l; out vec4 f_col;
void main(){ vec3 n = normalize(v_n); vec3 v = normalize(eye - v_p); if (dot(n,v) < 0.0) n = -n;
  vec3 l = point > 0.5 ? normalize(light - v_p) : light;
  vec3 h = normalize(l + v);
  vec3 od = base; if (textured > 0.5) od *= texture(tex, v_uv).rgb;
  float s = 1.0;
  if (shadowed > 0.5) { vec3 q = v_l.xyz / v_l.w * 0.5 + 0.5; q.z -= 0.0005; s = texture(depth, q); }
  float d = max(dot(n, l), 0.0); float sp = pow(max(dot(n,h),0.0), 32.0);
  f_col = vec4(od*0.15 + s*(od*0.85*d + vec3(0.3*sp)), 1.0); }"""
FS16 = """
#version 410
uniform vec3 lights[16]; uniform mat4 light_mvps[16]; uniform float shadowed; uniform vec3 base;
uniform vec3 eye;
uniform sampler2DShadow depths[16];
in vec3 v_n; in vec3 v_p; in vec2 v_uv; in vec4 v_l; out vec4 f_col;
void main(){ vec3 n = normalize(v_n); if (dot(n, eye - v_p) < 0.0) n = -n; float sum = 0.0;
  for (int k = 0; k < 16; k++) {
    vec3 d = lights[k] - v_p; float r2 = dot(d, d); vec3 l = d * inversesqrt(r2);
    float c = max(dot(n, l), 0.0) * max(l.y, 0.0) / r2;
    if (shadowed > 0.5 && c > 0.0) { vec4 h = light_mvps[k] * vec4(v_p, 1.0);
      vec3 q = h.xyz / h.w * 0.5 + 0.5; q.z -= 0.0005; c *= texture(depths[k], q); }
    sum += c; }
  f_col = vec4(base * (0.05 + 1.5e4 * sum), 1.0); }"""
VS_GOURAUD = """
#version 330
uniform mat4 mvp; uniform vec3 light; uniform float point; uniform vec3 eye; uniform vec3 base;
in vec3 in_pos; in vec3 in_nrm; in vec2 in_uv;
out vec3 v_d; out vec3 v_s; out vec2 v_uv;
void main(){ gl_Position = mvp*vec4(in_pos,1.0); v_uv = in_uv*8.0;
  vec3 n = normalize(in_nrm); vec3 v = normalize(eye - in_pos); if (dot(n,v) < 0.0) n = -n;
  vec3 l = point > 0.5 ? normalize(light - in_pos) : light; vec3 h = normalize(l + v);
  v_d = base*(0.15 + 0.85*max(dot(n, l), 0.0)); v_s = vec3(0.3*pow(max(dot(n,h),0.0), 32.0)); }"""
FS_GOURAUD = """
#version 330
uniform float textured; uniform sampler2D tex;
in vec3 v_d; in vec3 v_s; in vec2 v_uv; out vec4 f_col;
void main(){ vec3 t = textured > 0.5 ? texture(tex, v_uv).rgb : vec3(1.0);
  f_col = vec4(v_d*t + v_s, 1.0); }"""
VS_DEPTH = """
#version 330
uniform mat4 light_mvp; in vec3 in_pos;
void main(){ gl_Position = light_mvp*vec4(in_pos,1.0); }"""
FS_DEPTH = """
#version 330
void main(){}"""


def look_at(eye, at, up, vfov, near, far):
    eye = np.asarray(eye, float); f = np.asarray(at, float) - eye; f /= np.linalg.norm(f)
    r = np.cross(f, up); r /= np.linalg.norm(r); u = np.cross(r, f)
    view = np.eye(4); view[0, :3] = r; view[1, :3] = u; view[2, :3] = -f
    view[:3, 3] = -view[:3, :3] @ eye
    t = 1 / np.tan(np.radians(vfov) / 2)
    proj = np.zeros((4, 4)); proj[0, 0] = t; proj[1, 1] = t
    proj[2, 2] = (far + near) / (near - far); proj[2, 3] = 2 * far * near / (near - far); proj[3, 2] = -1
    return (proj @ view).astype(np.float32)


def normals(V, F):
    N = np.zeros_like(V, dtype=np.float64)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    for k in range(3):
        np.add.at(N, F[:, k], fn)
    return (N / np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-20)).astype(np.float32)


def planar_uvs(V, F, N):
    """Per-vertex uvs by projecting each vertex on the plane its normal's largest axis names,
    scaled to the scene's extent (the quads of the box do not share vertices)."""
    ext = float(np.max(V.max(0) - V.min(0)))
    axis = np.argmax(np.abs(N), axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]
    return (np.take_along_axis(V, keep, axis=1) / ext).astype(np.float32)


def checker(size=256, squares=8):
    i = (np.arange(size) * squares // size)
    c = ((i[:, None] + i[None, :]) % 2).astype(np.float32)
    img = 0.25 + 0.75 * c
    return (np.repeat(img[..., None], 3, -1) * 255).astype(np.uint8)


def scenes(anchors):
    sys.path.insert(0, anchors)
    import scenes as S
    out = []
    V, F = S.uv_sphere()
    N = normals(V, F)
    uv = np.stack([np.arctan2(V[:, 2], V[:, 0]) / (2 * np.pi) + 0.5, np.arccos(np.clip(V[:, 1], -1, 1)) / np.pi], -1)
    fv = np.array([[-4, -1, -4], [4, -1, -4], [4, -1, 4], [-4, -1, 4]], np.float32)
    base = len(V)
    V = np.concatenate([V, fv]); N = np.concatenate([N, np.tile([[0, 1, 0]], (4, 1)).astype(np.float32)])
    uv = np.concatenate([uv, (fv[:, [0, 2]] + 4) / 8]).astype(np.float32)
    F = np.concatenate([F, [[base, base + 2, base + 1], [base, base + 3, base + 2]]]).astype(np.int32)
    to_light = np.array([1.0, 1.0, 2.0]); to_light /= np.linalg.norm(to_light)
    lp = 3 * to_light + np.array([0, 1.0, 0])
    out.append(dict(name="sphere_floor", V=V, N=N, uv=uv, F=F,
                    mvp=look_at((0, 0, 3), (0, 0, 0), (0, 1, 0), 45.0, 0.1, 100.0), eye=(0, 0, 3.0),
                    light=tuple(lp), point=1.0,
                    light_mvp=look_at(lp, (0, -0.5, 0), (0, 1, 0), 120.0, 0.1, 20.0)))
    V, F = S.cornell()
    N = normals(V, F)
    cam = S.SCENES["cornell"][1]
    ext = float(np.max(V.max(0) - V.min(0)))
    lp = (278.0, 540.0, 280.0)
    out.append(dict(name="cornell", V=V, N=N, uv=planar_uvs(V, F, N), F=F,
                    mvp=look_at(cam["eye"], cam["at"], cam["up"], cam["vfov"], ext * 0.05, ext * 6),
                    eye=tuple(float(x) for x in cam["eye"]), light=lp, point=1.0,
                    light_mvp=look_at(lp, (278.0, 0.0, 280.0), (0, 0, 1.0), 120.0, 1.0, 1000.0)))
    return out


def save_png(path, rgb):
    import struct, zlib
    raw = b"".join(b"\x00" + row.tobytes() for row in rgb)
    chunk = lambda t, d: struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", rgb.shape[1], rgb.shape[0], 8, 2, 0, 0, 0))
                + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def child(args):
    import moderngl
    ctx = moderngl.create_standalone_context(backend="egl")
    W = H = args.res
    fbo = ctx.framebuffer(color_attachments=[ctx.texture((W, H), 4)], depth_attachment=ctx.depth_texture((W, H)))
    shadow_tex = ctx.depth_texture((2048, 2048))
    shadow_tex.compare_func = "<="
    shadow_tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
    shadow_fbo = ctx.framebuffer(depth_attachment=shadow_tex)
    tex = ctx.texture((256, 256), 3, checker().tobytes())
    tex.build_mipmaps()
    tex.repeat_x = tex.repeat_y = True
    prog = ctx.program(vertex_shader=VS, fragment_shader=FS)
    depth_prog = ctx.program(vertex_shader=VS_DEPTH, fragment_shader=FS_DEPTH)
    gprog = ctx.program(vertex_shader=VS_GOURAUD, fragment_shader=FS_GOURAUD)
    prog["tex"].value = 0; prog["depth"].value = 1; gprog["tex"].value = 0
    for sc in scenes(args.anchors):
        vbo = ctx.buffer(np.hstack([sc["V"], sc["N"], sc["uv"]]).astype(np.float32).tobytes())
        ibo = ctx.buffer(sc["F"].astype(np.int32).tobytes())
        vao = ctx.vertex_array(prog, [(vbo, "3f 3f 2f", "in_pos", "in_nrm", "in_uv")], ibo)
        dvao = ctx.vertex_array(depth_prog, [(vbo, "3f 20x", "in_pos")], ibo)
        gvao = ctx.vertex_array(gprog, [(vbo, "3f 3f 2f", "in_pos", "in_nrm", "in_uv")], ibo)
        prog["mvp"].write(sc["mvp"].T.copy().tobytes())
        prog["light_mvp"].write(sc["light_mvp"].T.copy().tobytes())
        depth_prog["light_mvp"].write(sc["light_mvp"].T.copy().tobytes())
        prog["light"].value = sc["light"]; prog["point"].value = sc["point"]
        prog["eye"].value = sc["eye"]; prog["base"].value = (0.8, 0.8, 0.8)
        gprog["mvp"].write(sc["mvp"].T.copy().tobytes())
        gprog["light"].value = sc["light"]; gprog["point"].value = sc["point"]
        gprog["eye"].value = sc["eye"]; gprog["base"].value = (0.8, 0.8, 0.8)
        for variant in ("plain", "trilinear", "aniso16", "shadowmap",
                        "gouraud", "gouraud_trilinear", "gouraud_aniso16"):
            textured = variant.endswith(("trilinear", "aniso16"))
            gouraud = variant.startswith("gouraud")
            prog["textured"].value = 1.0 if textured else 0.0
            gprog["textured"].value = 1.0 if textured else 0.0
            prog["shadowed"].value = 1.0 if variant == "shadowmap" else 0.0
            tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
            tex.anisotropy = 16.0 if variant.endswith("aniso16") else 1.0
            draw = gvao if gouraud else vao

            def frame():
                if variant == "shadowmap":
                    shadow_fbo.use(); ctx.enable(moderngl.DEPTH_TEST)
                    shadow_fbo.clear(depth=1.0); dvao.render(moderngl.TRIANGLES)
                fbo.use(); ctx.enable(moderngl.DEPTH_TEST); ctx.disable(moderngl.CULL_FACE)
                fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
                tex.use(0); shadow_tex.use(1)
                draw.render(moderngl.TRIANGLES)

            for _ in range(3):
                frame()
            ctx.finish()
            times = []; t_end = time.perf_counter() + args.seconds
            while len(times) < 5 or time.perf_counter() < t_end:
                t = time.perf_counter(); frame(); ctx.finish(); times.append(time.perf_counter() - t)
                if len(times) >= 300:
                    break
            img = np.frombuffer(fbo.read(components=3), np.uint8)
            if args.save:
                save_png(os.path.join(args.save, f"{sc['name']}_{variant}.png"), img.reshape(H, W, 3)[::-1])
            print(json.dumps(dict(case=sc["name"], variant=variant, res=W, triangles=int(len(sc["F"])),
                                  threads=int(os.environ.get("LP_NUM_THREADS", "0")), frames=len(times),
                                  ms_frame_median=round(float(np.median(times)) * 1e3, 3),
                                  ms_frame_min=round(min(times) * 1e3, 3),
                                  mean_pixel=round(float(img.mean()), 2))), flush=True)
        if sc["name"] == "cornell":
            area16(ctx, moderngl, args, sc, fbo, vbo, ibo, depth_prog)
        vao.release(); dvao.release(); gvao.release(); vbo.release(); ibo.release()


def timed(ctx, args, frame):
    """Median and fastest of the frames run for args.seconds (at least 5), after 3 warm-ups."""
    for _ in range(3):
        frame()
    ctx.finish()
    times = []; t_end = time.perf_counter() + args.seconds
    while len(times) < 5 or time.perf_counter() < t_end:
        t = time.perf_counter(); frame(); ctx.finish(); times.append(time.perf_counter() - t)
        if len(times) >= 300:
            break
    return times


def area16(ctx, moderngl, args, sc, fbo, vbo, ibo, depth_prog):
    """The Cornell box under 16 point lights over its lamp, with and without 16 shadow maps."""
    W = fbo.size[0]
    prog = ctx.program(vertex_shader=VS, fragment_shader=FS16)
    vao = ctx.vertex_array(prog, [(vbo, "3f 3f 8x", "in_pos", "in_nrm")], ibo)
    dvao = ctx.vertex_array(depth_prog, [(vbo, "3f 20x", "in_pos")], ibo)
    lights, mvps, maps = [], [], []
    for k in range(16):
        lp = (213.0 + 130.0 * ((k % 4) + 0.5) / 4, 540.0, 227.0 + 105.0 * ((k // 4) + 0.5) / 4)
        lights.append(lp)
        mvps.append(look_at(lp, (lp[0], 0.0, lp[2]), (0, 0, 1.0), 120.0, 1.0, 1000.0))
        t = ctx.depth_texture((512, 512)); t.compare_func = "<="; t.filter = (moderngl.LINEAR, moderngl.LINEAR)
        maps.append((t, ctx.framebuffer(depth_attachment=t)))
    prog["mvp"].write(sc["mvp"].T.copy().tobytes())
    prog["base"].value = (0.8, 0.8, 0.8); prog["eye"].value = sc["eye"]
    prog["lights"].write(np.array(lights, np.float32).tobytes())
    prog["light_mvps"].write(np.concatenate([m.T.copy() for m in mvps]).astype(np.float32).tobytes())
    prog["depths"].value = list(range(1, 17))
    for variant in ("plain16", "area16"):
        prog["shadowed"].value = 1.0 if variant == "area16" else 0.0

        def frame():
            if variant == "area16":
                for (t, f), m in zip(maps, mvps):
                    f.use(); ctx.enable(moderngl.DEPTH_TEST); f.clear(depth=1.0)
                    depth_prog["light_mvp"].write(m.T.copy().tobytes()); dvao.render(moderngl.TRIANGLES)
            fbo.use(); ctx.enable(moderngl.DEPTH_TEST); ctx.disable(moderngl.CULL_FACE)
            fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
            for k, (t, _) in enumerate(maps):
                t.use(1 + k)
            vao.render(moderngl.TRIANGLES)

        times = timed(ctx, args, frame)
        img = np.frombuffer(fbo.read(components=3), np.uint8)
        if args.save:
            save_png(os.path.join(args.save, f"{sc['name']}_{variant}.png"), img.reshape(W, W, 3)[::-1])
        print(json.dumps(dict(case=sc["name"], variant=variant, res=W, triangles=int(len(sc["F"])),
                              threads=int(os.environ.get("LP_NUM_THREADS", "0")), frames=len(times),
                              ms_frame_median=round(float(np.median(times)) * 1e3, 3),
                              ms_frame_min=round(min(times) * 1e3, 3),
                              mean_pixel=round(float(img.mean()), 2))), flush=True)
    vao.release(); dvao.release(); prog.release()
    for t, f in maps:
        f.release(); t.release()


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser()
    ap.add_argument("--anchors", default=os.path.join(here, "..", "..", "..", "shared", "anchors"))
    ap.add_argument("--threads", default=None)
    ap.add_argument("--res", type=int, default=1024)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--child", action="store_true")
    ap.add_argument("--json")
    ap.add_argument("--save", help="directory for one PNG per case (to look at)")
    a = ap.parse_args()
    a.anchors = os.path.abspath(a.anchors)
    if a.child:
        return child(a)
    sys.path.insert(0, a.anchors)
    from benchutil import Meter, wait_quiet
    threads = [int(x) for x in a.threads.split(",")] if a.threads else [os.cpu_count() or 1]
    rows = []
    for nt in threads:
        env = dict(os.environ, LP_NUM_THREADS=str(nt), LIBGL_ALWAYS_SOFTWARE="1", GALLIUM_DRIVER="llvmpipe",
                   EGL_PLATFORM="surfaceless")
        wait_quiet()
        with Meter() as m:
            r = subprocess.run([sys.executable, __file__, "--child", "--anchors", a.anchors, "--res", str(a.res),
                                "--seconds", str(a.seconds)] + (["--save", a.save] if a.save else []), env=env, capture_output=True, text=True)
        if r.returncode:
            print(r.stderr[-3000:]); raise SystemExit(r.returncode)
        for line in r.stdout.splitlines():
            if line.startswith("{"):
                row = json.loads(line); row["others_cpu_frac"] = round(m.others_cpu_frac, 3); rows.append(row)
                print(f"  {row['case']:14s} {row['variant']:10s} {nt}t: {row['ms_frame_median']:8.2f} ms/frame "
                      f"(min {row['ms_frame_min']:.2f}, mean pixel {row['mean_pixel']})", flush=True)
    if a.json:
        json.dump({"what": "Mesa llvmpipe via moderngl/EGL; clear+draw(+depth pass)+glFinish per frame", "rows": rows},
                  open(a.json, "w"), indent=1)


if __name__ == "__main__":
    main()
