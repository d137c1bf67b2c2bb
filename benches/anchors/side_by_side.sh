#!/bin/bash
# foley's sphere_bench variants and llvmpipe_detail.py, one after the other, twice, so the two
# renderers see the same machine load. TEXTURE_ONLY=1 runs only the texture cases (plain and
# textured, Gouraud and Phong, each filter) and the llvmpipe script, ROUNDS (default 2) times. Build first: cargo build --release --example sphere_bench.
# SHADOW_ONLY=1 runs only the shadow cases (the 1M sphere over its floor and the Cornell box,
# --shadows off and map, static and moving frames, with each frame's CPU ms and its Lighting
# stage) and llvmpipe's plain, shadowmap, plain16 and area16 frames, ROUNDS (default 3) times.
# ANCHOR_ONLY=1 runs `sphere_bench --anchor` (scenes.py's sphere and Cornell box as llvmpipe draws
# them) and ../shared/anchors/llvmpipe_raster.py on the same two scenes alternately, 1 and 2
# threads, ROUNDS (default 2) times, FRAMES (default 21) foley frames per case.
# PYLIBS: where moderngl and numpy are installed (pip install --target DIR moderngl numpy).
cd "$(dirname "$0")/../.."
# SPHERE_BENCH: a copy of the binary (the uplifted one is shared between worktrees).
B=${SPHERE_BENCH:-target/release/examples/sphere_bench}
uptime
if [ -n "${ANCHOR_ONLY:-}" ]; then
  for round in $(seq 1 "${ROUNDS:-2}"); do
    for t in 1 2; do
      echo "## round $round foley --anchor, $t thread(s) (case | variant | frame | fastest)"
      RAYON_NUM_THREADS=$t $B --anchor --variant static --frames "${FRAMES:-21}" 2>&1 | grep '^| [cs]' | cut -d'|' -f2-5
      echo "## round $round llvmpipe, $t thread(s)"
      PYTHONPATH=${PYLIBS:-} ANCHOR_MAX_WAIT_S=${ANCHOR_MAX_WAIT_S:-1} python3 ../shared/anchors/llvmpipe_raster.py \
        --scenes sphere_1m,cornell --threads "$t" --seconds 2 2>&1 | grep -E '^ +(sphere_1m|cornell) '
    done
    uptime
  done
  exit 0
fi
if [ -n "${TEXTURE_ONLY:-}" ]; then
  for round in $(seq 1 "${ROUNDS:-2}"); do
    for p in gouraud phong; do
      echo "## round $round foley $p plain"; $B --only "1024x1024 zbuffer-$p" --frames 5 2>&1 | grep '^| [cs].*static' | cut -d'|' -f2-6
      for f in trilinear anisotropic; do
        echo "## round $round foley $p textured $f"
        $B --only "1024x1024 zbuffer-$p" --frames 5 --textured --set texture_filter=$f 2>&1 | grep '^| [cs].*static' | cut -d'|' -f2-6
      done
    done
    echo "## round $round llvmpipe"
    PYTHONPATH=${PYLIBS:-} ANCHOR_MAX_WAIT_S=${ANCHOR_MAX_WAIT_S:-1} python3 benches/anchors/llvmpipe_detail.py --seconds 2 2>&1 | grep -E '^ +(sphere_floor|cornell) '
    uptime
  done
  exit 0
fi
if [ -n "${SHADOW_ONLY:-}" ]; then
  for round in $(seq 1 "${ROUNDS:-3}"); do
    for m in off map; do
      echo "## round $round foley shadows=$m (case | variant | frame | fastest | lighting | CPU)"
      $B --only "1024x1024 zbuffer-phong" --frames 5 --shadows $m 2>&1 | grep '^| [cs]' |
        awk -F'|' '{print $2 "|" $3 "|" $4 "|" $5 "|" $12 "|" $(NF-2)}'
    done
    echo "## round $round llvmpipe"
    PYTHONPATH=${PYLIBS:-} ANCHOR_MAX_WAIT_S=${ANCHOR_MAX_WAIT_S:-1} python3 benches/anchors/llvmpipe_detail.py --seconds 2 2>&1 | grep -E '^ +(sphere_floor|cornell) +(plain|shadowmap|plain16|area16) '
    uptime
  done
  exit 0
fi
for round in 1 2; do
  echo "## round $round foley plain"; $B --only "1024x1024 zbuffer-phong" --frames 5 2>&1 | grep '^| [cs]' | cut -d'|' -f2-6
  echo "## round $round foley textured"; $B --only "1024x1024 zbuffer-phong" --frames 5 --textured 2>&1 | grep '^| [cs]' | cut -d'|' -f2-6
  echo "## round $round foley gouraud plain/textured"
  $B --only "1024x1024 zbuffer-gouraud" --frames 5 2>&1 | grep '^| [cs]' | cut -d'|' -f2-6
  $B --only "1024x1024 zbuffer-gouraud" --frames 5 --textured 2>&1 | grep '^| [cs]' | cut -d'|' -f2-6
  for m in off map volume; do
    echo "## round $round foley shadows=$m"; $B --only "1024x1024 zbuffer-phong" --frames 5 --shadows $m 2>&1 | grep '^| [cs]' | cut -d'|' -f2-6
  done
  echo "## round $round llvmpipe"
  PYTHONPATH=${PYLIBS:-} ANCHOR_MAX_WAIT_S=${ANCHOR_MAX_WAIT_S:-1} python3 benches/anchors/llvmpipe_detail.py --seconds 2 2>&1 | grep -E '^ +(sphere_floor|cornell) |plain16|area16'
  uptime
done
