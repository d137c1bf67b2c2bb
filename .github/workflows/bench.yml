# Nightly benchmark suite: one release build, the suite in shards (a matrix), their merge,
# the history line appended to the `bench-history` branch, bencher.json uploaded.
name: bench
on:
  schedule:
    - cron: "17 3 * * *"
  workflow_dispatch:
permissions:
  contents: write
concurrency:
  group: bench
  cancel-in-progress: false
env:
  CARGO_TERM_COLOR: never
  SHARDS: 3

jobs:
  build:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: dtolnay/rust-toolchain@stable
      - run: cargo build --release --locked
      - uses: actions/upload-artifact@v4
        with: { name: foley, path: target/release/foley }

  shard:
    needs: build
    runs-on: ubuntu-latest
    strategy:
      fail-fast: false
      matrix:
        shard: [1, 2, 3] # 1..SHARDS
    steps:
      - uses: actions/checkout@v4
      - uses: actions/download-artifact@v4
        with: { name: foley }
      - run: |
          chmod +x foley
          ./foley bench --suite benches/suite.json --shard ${{ matrix.shard }}/$SHARDS --out out
      - uses: actions/upload-artifact@v4
        with: { name: "shard-${{ matrix.shard }}", path: out/bench.json }

  merge:
    needs: shard
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/download-artifact@v4
        with: { name: foley }
      - uses: actions/download-artifact@v4
        with: { pattern: "shard-*", path: shards }
      - name: the history so far (branch bench-history)
        run: |
          if git fetch --depth=1 origin bench-history:refs/remotes/origin/bench-history; then
            git show origin/bench-history:history.jsonl > history.jsonl
          else
            : > history.jsonl
          fi
      # The history line's commit is GITHUB_SHA.
      - run: |
          chmod +x foley
          ./foley bench merge shards/shard-* --out merged --history history.jsonl
      - uses: actions/upload-artifact@v4
        with:
          name: bencher
          path: |
            merged/bencher.json
            merged/bench.json
            history.jsonl
      - name: keep the history (one commit on bench-history, no checkout of it)
        run: |
          git config user.name "foley bench"
          git config user.email "bench@users.noreply.github.com"
          tree=$(printf '100644 blob %s\thistory.jsonl\n' "$(git hash-object -w history.jsonl)" | git mktree)
          parent=$(git rev-parse -q --verify refs/remotes/origin/bench-history || true)
          commit=$(git commit-tree "$tree" ${parent:+-p "$parent"} -m "bench history: $GITHUB_SHA")
          git push origin "$commit:refs/heads/bench-history"
