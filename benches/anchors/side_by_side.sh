#!/bin/bash
# foley's sphere_bench variants and llvmpipe_detail.py, one after the other, twice, so the two
# renderers see the same machine load. Build first: cargo build --release --example sphere_bench.
# PYLIBS: where moderngl and numpy are installed (pip install --target DIR moderngl numpy).
cd "$(dirname "$0")/../.."
B=target/release/examples/sphere_bench
uptime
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
  PYTHONPATH=${PYLIBS:-} ANCHOR_MAX_WAIT_S=${ANCHOR_MAX_WAIT_S:-1} python3 benches/anchors/llvmpipe_detail.py --seconds 2 2>&1 | tail -10
  uptime
done
