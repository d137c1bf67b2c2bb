#!/usr/bin/env python3
"""embree_side_by_side.py - Embree 4 and foley's BVH on the same triangles and the same rays,
interleaved round by round, one table.

Builds on ../shared/anchors (scenes.py's geometry and embree_rays.py's ray sets, embree_native.py's
library lookup): its C harness adds rtcIntersect8 (foley's packet width), rtcOccluded1/8/16
(any hit) and --robust (foley's triangle test is watertight; Embree's robust mode is the
watertight one). Both sides read the same binary files: V.bin, F.bin and per ray set
SET_o.bin, SET_d.bin (float32 x 3), written here from the .npy files of embree_rays.py.
  primary        1024x1024 pinhole rays, scanline order           (single rays)
  primary_tiled  the same in 4x4 pixel tiles, row major in a tile (packets: 8 = 4x2, 16 = 4x4)
  bounce         cosine-hemisphere rays from the primary hits
  random         uniform origins in the scene's box, uniform directions
Modes: single, p8, p16 (rtcIntersect*), occ1, occ8, occ16 (rtcOccluded*); foley runs single, p8,
occ1, occ8 (examples/ray_bench --anchor DIR). Rays start at t = 0 and are unbounded.

Run (after `python3 ../shared/anchors/embree_rays.py --raysets primary,bounce,random` made
$TMPDIR/anchor_rays, and `cargo build --release --example ray_bench`):
  python3 benches/anchors/embree_side_by_side.py [--scenes sphere_1m] [--rounds 3] [--reps 3]
         [--threads 1,2] [--callgrind 65536]
--callgrind N also counts instructions per ray (valgrind's callgrind over the tracing
functions only, 1 thread, the first N rays of --callgrind-sets, default primary_tiled, for
--callgrind-modes, default single,occ1), since these VMs have no readable hardware counters.
"""
import argparse, json, os, subprocess, sys, tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
SHARED = Path(os.environ.get("ANCHORS", REPO.parent / "shared" / "anchors"))
sys.path.insert(0, str(SHARED))
from embree_native import embree_lib, tile_order  # noqa: E402

HARNESS_C = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <pthread.h>
#include <time.h>
#include <math.h>
#include <stdatomic.h>
/* ---- the few Embree 4 declarations used (ABI of embree4/rtcore*.h, as embree_native.py) ---- */
typedef struct RTCDeviceTy* RTCDevice; typedef struct RTCSceneTy* RTCScene; typedef struct RTCGeometryTy* RTCGeometry;
RTCDevice rtcNewDevice(const char*); RTCScene rtcNewScene(RTCDevice); void rtcSetSceneFlags(RTCScene,int);
void rtcCommitScene(RTCScene); RTCGeometry rtcNewGeometry(RTCDevice,int);
void* rtcSetNewGeometryBuffer(RTCGeometry,int,unsigned,int,size_t,size_t);
void rtcCommitGeometry(RTCGeometry); unsigned rtcAttachGeometry(RTCScene,RTCGeometry); void rtcReleaseGeometry(RTCGeometry);
int rtcGetDeviceError(RTCDevice);
enum { GEOM_TRIANGLE=0, BUF_INDEX=0, BUF_VERTEX=1, FMT_UINT3=0x5003, FMT_FLOAT3=0x9003, SCENE_ROBUST=1<<2 };
#define INVALID_ID 0xFFFFFFFFu
typedef struct __attribute__((aligned(16))) { float ox,oy,oz,tnear, dx,dy,dz,time, tfar; unsigned mask,id,flags; } Ray1;
typedef struct __attribute__((aligned(16))) { float ngx,ngy,ngz,u,v; unsigned primID,geomID,instID[1],instPrimID[1],pad[3]; } Hit1;
typedef struct { Ray1 ray; Hit1 hit; } RayHit1;
#define RAYN(N) typedef struct __attribute__((aligned(4*N))) { float ox[N],oy[N],oz[N],tnear[N],dx[N],dy[N],dz[N],time[N],tfar[N]; unsigned mask[N],id[N],flags[N]; } Ray##N; \
  typedef struct __attribute__((aligned(4*N))) { float ngx[N],ngy[N],ngz[N],u[N],v[N]; unsigned primID[N],geomID[N],instID[1][N],instPrimID[1][N]; } Hit##N; \
  typedef struct { Ray##N ray; Hit##N hit; } RayHit##N;
RAYN(8) RAYN(16)
void rtcIntersect1(RTCScene, RayHit1*, void*); void rtcOccluded1(RTCScene, Ray1*, void*);
void rtcIntersect8(const int*, RTCScene, RayHit8*, void*); void rtcOccluded8(const int*, RTCScene, Ray8*, void*);
void rtcIntersect16(const int*, RTCScene, RayHit16*, void*); void rtcOccluded16(const int*, RTCScene, Ray16*, void*);
/* ------------------------------------------------------------------------------------------ */
static double now(void){struct timespec t;clock_gettime(CLOCK_MONOTONIC,&t);return t.tv_sec+1e-9*t.tv_nsec;}
static void* readf(const char* p, size_t n){FILE*f=fopen(p,"rb");if(!f){perror(p);exit(1);}void*b=malloc(n);if(fread(b,1,n,f)!=n){fprintf(stderr,"short %s\n",p);exit(1);}fclose(f);return b;}
static RTCScene g_scene; static const float *g_o,*g_d; static unsigned *g_prim; static long g_n; static int g_mode;
static atomic_long g_next; enum { BLOCK=4096 };
#define FILL1(r,i) do{ const float*o=g_o+3*(i),*d=g_d+3*(i); (r).ox=o[0];(r).oy=o[1];(r).oz=o[2];(r).tnear=0.f;(r).dx=d[0];(r).dy=d[1];(r).dz=d[2];(r).time=0.f;(r).tfar=INFINITY;(r).mask=0xFFFFFFFFu;(r).id=0;(r).flags=0; }while(0)
#define FILLN(r,k,j) do{ const float*o=g_o+3*(j),*d=g_d+3*(j); (r).ox[k]=o[0];(r).oy[k]=o[1];(r).oz[k]=o[2];(r).tnear[k]=0.f;(r).dx[k]=d[0];(r).dy[k]=d[1];(r).dz[k]=d[2];(r).time[k]=0.f;(r).tfar[k]=INFINITY;(r).mask[k]=0xFFFFFFFFu;(r).id[k]=0;(r).flags[k]=0; }while(0)
#define PACKETS(N) do { static __thread RayHit##N rh; static __thread Ray##N ry; int valid[N] __attribute__((aligned(4*N))); \
    for(long i=lo;i<hi;i+=N){ int m=(int)((hi-i)<N?(hi-i):N); \
      for(int k=0;k<N;k++){ valid[k]=k<m?-1:0; long j=i+(k<m?k:0); \
        if(occ){ FILLN(ry,k,j); } else { FILLN(rh.ray,k,j); rh.hit.geomID[k]=INVALID_ID;rh.hit.primID[k]=INVALID_ID;rh.hit.instID[0][k]=INVALID_ID; } } \
      if(occ){ rtcOccluded##N(valid,g_scene,&ry,NULL); for(int k=0;k<m;k++) g_prim[i+k]=ry.tfar[k]<0.f?1u:INVALID_ID; } \
      else { rtcIntersect##N(valid,g_scene,&rh,NULL); for(int k=0;k<m;k++) g_prim[i+k]=rh.hit.geomID[k]==INVALID_ID?INVALID_ID:rh.hit.primID[k]; } } } while(0)
__attribute__((noinline)) void trace_range(long lo,long hi){
  int w=g_mode%100, occ=g_mode>=100;
  if(w==1){ if(occ){ Ray1 r; for(long i=lo;i<hi;i++){ FILL1(r,i); rtcOccluded1(g_scene,&r,NULL); g_prim[i]=r.tfar<0.f?1u:INVALID_ID; } }
            else { RayHit1 rh; for(long i=lo;i<hi;i++){ FILL1(rh.ray,i); rh.hit.geomID=INVALID_ID;rh.hit.primID=INVALID_ID;rh.hit.instID[0]=INVALID_ID;
              rtcIntersect1(g_scene,&rh,NULL); g_prim[i]=rh.hit.geomID==INVALID_ID?INVALID_ID:rh.hit.primID; } } }
  else if(w==8) PACKETS(8); else PACKETS(16);
}
static void* worker(void*a){ (void)a; for(;;){ long lo=atomic_fetch_add(&g_next,BLOCK); if(lo>=g_n)break; long hi=lo+BLOCK<g_n?lo+BLOCK:g_n; trace_range(lo,hi);} return 0; }
static const char* mode_name(int m){ switch(m){case 1:return "single";case 8:return "p8";case 16:return "p16";case 101:return "occ1";case 108:return "occ8";default:return "occ16";} }
int main(int argc,char**argv){
  /* harness DIR robust reps threads_csv modes_csv limit set ... */
  if(argc<8){fprintf(stderr,"usage\n");return 2;}
  const char* dir=argv[1]; int robust=atoi(argv[2]),reps=atoi(argv[3]); long limit=atol(argv[6]); char path[4096],path2[4096];
  snprintf(path,sizeof path,"%s/V.bin",dir); FILE*f=fopen(path,"rb"); fseek(f,0,SEEK_END); long nv=ftell(f)/12; fclose(f);
  snprintf(path2,sizeof path2,"%s/F.bin",dir); f=fopen(path2,"rb"); fseek(f,0,SEEK_END); long nf=ftell(f)/12; fclose(f);
  float*V=readf(path,nv*12); unsigned*F=readf(path2,nf*12);
  RTCDevice dev=rtcNewDevice(NULL); if(!dev){fprintf(stderr,"no device\n");return 1;}
  double t0=now();
  g_scene=rtcNewScene(dev); if(robust) rtcSetSceneFlags(g_scene,SCENE_ROBUST);
  RTCGeometry g=rtcNewGeometry(dev,GEOM_TRIANGLE);
  float*vb=rtcSetNewGeometryBuffer(g,BUF_VERTEX,0,FMT_FLOAT3,12,nv); memcpy(vb,V,nv*12);
  unsigned*ib=rtcSetNewGeometryBuffer(g,BUF_INDEX,0,FMT_UINT3,12,nf); memcpy(ib,F,nf*12);
  rtcCommitGeometry(g); rtcAttachGeometry(g_scene,g); rtcReleaseGeometry(g); rtcCommitScene(g_scene);
  printf("{\"build_ms\": %.2f, \"triangles\": %ld, \"err\": %d}\n",(now()-t0)*1e3,nf,rtcGetDeviceError(dev)); fflush(stdout);
  int threads[8],nth=0; for(char*s=strtok(argv[4],",");s&&nth<8;s=strtok(NULL,",")) threads[nth++]=atoi(s);
  int modes[8],nm=0; char* ms=strdup(argv[5]);
  for(char*s=strtok(ms,",");s&&nm<8;s=strtok(NULL,",")){ int m=!strcmp(s,"single")?1:!strcmp(s,"p8")?8:!strcmp(s,"p16")?16:!strcmp(s,"occ1")?101:!strcmp(s,"occ8")?108:116; modes[nm++]=m; }
  for(int a=7;a<argc;a++){
    const char* set=argv[a];
    snprintf(path,sizeof path,"%s/%s_o.bin",dir,set); f=fopen(path,"rb"); fseek(f,0,SEEK_END); long n=ftell(f)/12; fclose(f);
    if(limit>0&&n>limit) n=limit;
    g_o=readf(path,n*12); snprintf(path,sizeof path,"%s/%s_d.bin",dir,set); g_d=readf(path,n*12); g_n=n; g_prim=malloc(n*4);
    for(int mi=0;mi<nm;mi++) for(int ti=0;ti<nth;ti++){
      int nt=threads[ti]; g_mode=modes[mi];
      trace_range(0, n<65536?n:65536); /* warm */
      double ts[64]; int R=reps<64?reps:64;
      for(int r=0;r<R;r++){ g_next=0; double t=now();
        if(nt==1) worker(0); else { pthread_t th[64]; for(int i=0;i<nt;i++)pthread_create(&th[i],0,worker,0); for(int i=0;i<nt;i++)pthread_join(th[i],0);}
        ts[r]=now()-t; }
      unsigned long long cs=0; long hits=0; for(long i=0;i<n;i++) if(g_prim[i]!=INVALID_ID){hits++;cs+=g_prim[i];}
      printf("{\"rays\": \"%s\", \"mode\": \"%s\", \"threads\": %d, \"nrays\": %ld, \"times\": [",set,mode_name(g_mode),nt,n);
      for(int r=0;r<R;r++) printf("%s%.6f",r?", ":"",ts[r]);
      printf("], \"hits\": %ld, \"primid_checksum\": %llu}\n",hits,cs); fflush(stdout);
    }
    free((void*)g_o); free((void*)g_d); free(g_prim);
  }
  return 0;
}
"""

EMBREE_MODES = "single,p8,p16,occ1,occ8,occ16"
FOLEY_MODES = "single,p8,occ1,occ8"
SETS = ["primary", "primary_tiled", "bounce", "random"]


def compile_harness(d):
    lib = embree_lib()
    src, exe = os.path.join(d, "side_by_side.c"), os.path.join(d, "side_by_side")
    open(src, "w").write(HARNESS_C)
    subprocess.run(["gcc", "-O2", "-march=native", src, "-o", exe, lib, "-lpthread", "-lm",
                    f"-Wl,-rpath,{os.path.dirname(lib)}"], check=True)
    return exe


def write_bins(raydir, name, out, wanted=SETS):
    """The scene's triangles and ray sets as raw little-endian float32/uint32 triples."""
    os.makedirs(out, exist_ok=True)
    np.load(os.path.join(raydir, f"{name}_V.npy")).astype("<f4").tofile(os.path.join(out, "V.bin"))
    np.load(os.path.join(raydir, f"{name}_F.npy")).astype("<u4").tofile(os.path.join(out, "F.bin"))
    sets = []
    for rs in wanted:
        base = "primary" if rs == "primary_tiled" else rs
        of = os.path.join(raydir, f"{name}_{base}_o.npy")
        if not os.path.exists(of):
            continue
        o, d = np.load(of), np.load(os.path.join(raydir, f"{name}_{base}_d.npy"))
        if rs == "primary_tiled":
            k = tile_order()
            o, d = o[k], d[k]
        np.ascontiguousarray(o, "<f4").tofile(os.path.join(out, f"{rs}_o.bin"))
        np.ascontiguousarray(d, "<f4").tofile(os.path.join(out, f"{rs}_d.bin"))
        sets.append(rs)
    return sets


def run_lines(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        sys.stderr.write(r.stderr)
        raise SystemExit(f"{cmd[0]} failed ({r.returncode})")
    return [json.loads(l) for l in r.stdout.splitlines() if l.startswith("{")]


def uptime():
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def callgrind_ir(cmd, toggle, d):
    out = os.path.join(d, "cg.out")
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", f"--toggle-collect={toggle}",
                    *cmd], capture_output=True, text=True, check=True)
    for line in open(out):
        if line.startswith("summary:") or line.startswith("totals:"):
            return int(line.split()[1])
    raise SystemExit("no callgrind summary")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--raydir", default=os.path.join(tempfile.gettempdir(), "anchor_rays"))
    ap.add_argument("--scenes", default="sphere_1m")
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--foley", default=str(REPO / "target" / "release" / "examples" / "ray_bench"))
    ap.add_argument("--callgrind", type=int, default=0, help="also count instructions per ray over N rays")
    ap.add_argument("--callgrind-sets", default="primary_tiled")
    ap.add_argument("--callgrind-modes", default="single,occ1")
    ap.add_argument("--json")
    a = ap.parse_args()
    runs = {}  # (scene, side, set, mode, threads) -> [seconds]
    info = {}  # (scene, side, set, mode, threads) -> (hits, checksum, nrays)
    builds, extra, instr = {}, {}, {}
    ups = [uptime()]
    print(ups[0], flush=True)
    with tempfile.TemporaryDirectory() as d:
        exe = compile_harness(d)
        dirs = {}
        for name in a.scenes.split(","):
            dirs[name] = (os.path.join(d, name), write_bins(a.raydir, name, os.path.join(d, name), a.sets.split(",")))
        sides = [("embree", [exe, "{dir}", "0"]), ("embree-robust", [exe, "{dir}", "1"]), ("foley", None)]
        for rnd in range(a.rounds):
            for name, (sd, sets) in dirs.items():
                for side, base in sides:
                    if base is None:
                        cmd = [a.foley, "--anchor", sd, "--reps", str(a.reps), "--threads", a.threads,
                               "--modes", FOLEY_MODES, "--sets", ",".join(sets)]
                    else:
                        cmd = [base[0], sd, base[2], str(a.reps), a.threads, EMBREE_MODES, "0", *sets]
                    lines = run_lines(cmd)
                    builds.setdefault((name, side), []).append(lines[0]["build_ms"])
                    extra[(name, side)] = lines[0]
                    for L in lines[1:]:
                        k = (name, side, L["rays"], L["mode"], L["threads"])
                        runs.setdefault(k, []).extend(L["times"])
                        info[k] = (L["hits"], L["primid_checksum"], L["nrays"])
                        if "nodes_per_ray" in L:
                            extra[k] = L
            ups.append(uptime())
            print(f"round {rnd + 1}: {ups[-1]}", flush=True)
        if a.callgrind:
            for name, (sd, sets) in dirs.items():
                for side in ("embree", "embree-robust", "foley"):
                    for mode in a.callgrind_modes.split(","):
                        for rs in [s for s in a.callgrind_sets.split(",") if s in sets]:
                            n = a.callgrind
                            if side == "foley":
                                cmd = [a.foley, "--anchor", sd, "--reps", "1", "--threads", "1", "--modes", mode,
                                       "--sets", rs, "--limit", str(n), "--no-stats"]
                                toggle = "*anchor_trace*"
                            else:
                                cmd = [exe, sd, "1" if side.endswith("robust") else "0", "1", "1", mode, str(n), rs]
                                toggle = "trace_range"
                            # The warm-up traces the first min(n, 65536) rays (both harnesses),
                            # the one timed rep all n.
                            instr[(name, side, rs, mode)] = callgrind_ir(cmd, toggle, d) / (n + min(n, 65536))
    threads = [int(t) for t in a.threads.split(",")]
    rows = []
    print(f"\n| scene | rays | query | threads | Embree Mrays/s | Embree robust | foley | foley / Embree | foley / robust |"
          f"{' instr/ray Embree, robust, foley |' if instr else ''}")
    print(f"|---|---|---|---|---|---|---|---|---|{'---|' if instr else ''}")
    peer = {"single": "single", "p8": "p8", "occ1": "occ1", "occ8": "occ8"}
    for name, (sd, sets) in dirs.items():
        for rs in sets:
            for mode in ("single", "p8", "p16", "occ1", "occ8", "occ16"):
                for nt in threads:
                    rate = {}
                    for side in ("embree", "embree-robust", "foley"):
                        k = (name, side, rs, mode if side != "foley" else peer.get(mode, ""), nt)
                        if k in runs:
                            rate[side] = info[k][2] / float(np.median(runs[k])) / 1e6
                    if "embree" not in rate:
                        continue
                    f = rate.get("foley")
                    ratio = lambda s: f"{f / rate[s]:.2f}x" if f and s in rate else ""
                    ins = ""
                    if instr:
                        ins = " " + ", ".join(f"{instr[(name, s, rs, mode)]:.0f}" if (name, s, rs, mode) in instr else "-"
                                              for s in ("embree", "embree-robust", "foley")) + " |"
                    row = f"| {name} | {rs} | {mode} | {nt} | {rate['embree']:.2f} | {rate.get('embree-robust', 0):.2f} | " \
                          f"{f'{f:.2f}' if f else ''} | {ratio('embree')} | {ratio('embree-robust')} |{ins}"
                    rows.append(row)
                    print(row)
    print()
    for name in dirs:
        fx = extra[(name, "foley")]
        print(f"{name}: build ms Embree {np.median(builds[(name, 'embree')]):.0f}, robust "
              f"{np.median(builds[(name, 'embree-robust')]):.0f}, foley {np.median(builds[(name, 'foley')]):.0f} "
              f"(foley SAH cost {fx.get('sah_cost', 0):.1f}, {fx.get('nodes', 0)} nodes)")
        if "phases_ms" in fx:
            print("  foley build phases ms (last round): " + ", ".join(f"{k} {v:.0f}" for k, v in fx["phases_ms"].items()))
        for rs in dirs[name][1]:
            k = (name, "foley", rs, "single", threads[0])
            if k in extra:
                e = extra[k]
                print(f"  {rs}: foley nodes/ray {e['nodes_per_ray']:.1f}, triangles/ray {e['triangles_per_ray']:.1f}; "
                      f"hits Embree {info[(name, 'embree', rs, 'single', threads[0])][0]}, robust "
                      f"{info[(name, 'embree-robust', rs, 'single', threads[0])][0]}, foley {info[k][0]}")
    for u in ups:
        print("uptime:", u)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"rows": rows, "uptime": ups, "instructions_per_ray": {"|".join(k): v for k, v in instr.items()}},
                      fh, indent=1)


if __name__ == "__main__":
    main()
