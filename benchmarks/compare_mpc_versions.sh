#!/bin/bash
# Planning time of several versions of the package side by side on one machine (the machine is
# shared and its speed drifts, so compare only within one run):
#   benchmarks/compare_mpc_versions.sh [--overspeed] REV [REV ...]     (REV "." = the working tree)
# Each version runs `plannetx-ros bench mpc --instances 200 --repeats 20` with the project's venv,
# alternating versions, twice. Git revisions are checked out into temporary worktrees.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
flag=""
if [ "${1:-}" = "--overspeed" ]; then flag="--overspeed"; shift; fi
[ $# -ge 1 ] || { echo "usage: $0 [--overspeed] REV [REV ...]" >&2; exit 2; }
tmp=$(mktemp -d)
trap 'for d in "$tmp"/wt*; do [ -d "$d" ] && git -C "$root" worktree remove --force "$d" >/dev/null 2>&1; done; rm -rf "$tmp"' EXIT
paths=()
i=0
for rev in "$@"; do
  if [ "$rev" = "." ]; then paths+=("$root"); else
    git -C "$root" worktree add -q --detach "$tmp/wt$i" "$rev"; paths+=("$tmp/wt$i"); fi
  i=$((i + 1))
done
for round in 1 2; do
  for j in "${!paths[@]}"; do
    echo "== ${*:$((j + 1)):1} (round $round) $flag"
    (cd "$tmp" && PYTHONPATH="${paths[$j]}" "$root/.venv/bin/python" -c \
      "import sys; sys.argv = ['plannetx-ros', 'bench', 'mpc', '--instances', '200', '--repeats', '20'] + sys.argv[1:]; from plannetx_ros.cli import main; sys.exit(main())" \
      $flag | grep -E "machine|cold \(all|warm \(all|iterations|failures")
  done
done
