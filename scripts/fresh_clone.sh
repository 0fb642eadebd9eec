#!/usr/bin/env bash
# A fresh clone of this working tree's committed HEAD in a temporary folder, then the README's
# two commands there (`make demo`, `make test`), each timed. Nothing is shared with this
# checkout: the clone builds its own .venv from requirements/dev.lock, as CI does.
# Usage: scripts/fresh_clone.sh [--keep] [--check] [--no-cache] [--demo-only]
#   --check: `make check` instead of `make test`; --demo-only: `make demo` alone;
#   --no-cache: empty package caches (uv, pip, numba) as on a machine with nothing cached.
set -euo pipefail
keep=0
second=test
no_cache=0
for arg in "$@"; do
    case "$arg" in
        --keep) keep=1 ;;
        --check) second=check ;;
        --demo-only) second="" ;;
        --no-cache) no_cache=1 ;;
        *) echo "fresh_clone.sh: unknown option $arg (use --keep, --check, --demo-only, --no-cache)" >&2; exit 2 ;;
    esac
done
source_dir="$(cd "$(dirname "$0")/.." && pwd)"
if [ -n "$(git -C "$source_dir" status --porcelain --untracked-files=no)" ]; then
    echo "fresh_clone.sh: note: uncommitted changes are not in the clone (it takes HEAD)" >&2
fi
work="$(mktemp -d -t tpqp-fresh-XXXXXX)"
cleanup() { if [ "$keep" = 0 ]; then rm -rf "$work"; else echo "kept: $work"; fi; }
trap cleanup EXIT
git clone --quiet --no-hardlinks "$source_dir" "$work/tpqp"
if [ "$no_cache" = 1 ]; then
    export UV_CACHE_DIR="$work/cache/uv" PIP_NO_CACHE_DIR=1 NUMBA_CACHE_DIR="$work/cache/numba"
fi
cd "$work/tpqp"
echo "fresh clone of $(git rev-parse --short HEAD) in $work/tpqp"
run() {
    local started ended status
    started=$(date +%s)
    set +e
    make "$1" > "$work/make-$1.log" 2>&1
    status=$?
    set -e
    ended=$(date +%s)
    echo "make $1: exit $status in $((ended - started)) s (log: $work/make-$1.log)"
    tail -n 3 "$work/make-$1.log" | sed 's/^/    /'
    return $status
}
demo_status=0
test_status=0
run demo || demo_status=$?
if [ -n "$second" ]; then
    run "$second" || test_status=$?
fi
if [ "$demo_status" != 0 ] || [ "$test_status" != 0 ]; then
    keep=1
    exit 1
fi
