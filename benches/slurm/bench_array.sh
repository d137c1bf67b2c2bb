#!/usr/bin/env bash
# The benchmark suite on a Slurm cluster: a job array of N shards (one exclusive node each),
# then `foley bench merge` as a job that starts only when every shard succeeded (afterok).
#
#   cargo build --release && benches/slurm/bench_array.sh [N]
#
# Environment: FOLEY_BIN (default target/release/foley), SUITE (benches/suite.json),
# OUT (bench-out/<UTC time>), HISTORY (bench-history.jsonl), FOLEY_COMMIT (git HEAD).
set -euo pipefail
shards=${1:-4}
root=$(cd "$(dirname "$0")/../.." && pwd)
bin=${FOLEY_BIN:-$root/target/release/foley}
suite=${SUITE:-$root/benches/suite.json}
out=${OUT:-$root/bench-out/$(date -u +%Y%m%dT%H%M%SZ)}
history=${HISTORY:-$root/bench-history.jsonl}
[ -x "$bin" ] || { echo "error: $bin: no foley binary (cargo build --release)" >&2; exit 1; }
mkdir -p "$out/logs"
# sbatch passes the environment on (--export=ALL): the history line's commit.
export FOLEY_COMMIT=${FOLEY_COMMIT:-$(git -C "$root" rev-parse HEAD 2>/dev/null || true)}
array=$(sbatch --parsable --array="1-$shards" --exclusive --job-name=foley-bench \
  --output="$out/logs/shard-%a.log" \
  --wrap="'$bin' bench --suite '$suite' --shard \$SLURM_ARRAY_TASK_ID/$shards --out '$out'/shard-\$SLURM_ARRAY_TASK_ID")
merge=$(sbatch --parsable --dependency="afterok:$array" --job-name=foley-bench-merge \
  --output="$out/logs/merge.log" \
  --wrap="'$bin' bench merge '$out'/shard-* --out '$out/merged' --history '$history'")
echo "shards: job $array (1-$shards), merge: job $merge -> $out/merged"
