#!/usr/bin/env bash
# Fails (exit 1) when a tracked C++ file differs from what .clang-format makes of it, listing each.
# Run by cmake/run_tests.sh before any build; fix with:
#   git ls-files '*.hpp' '*.cpp' '*.h' | xargs clang-format -i
set -euo pipefail
cd "$(dirname "$0")/.."
command -v clang-format >/dev/null || { echo "check_format: clang-format not found" >&2; exit 1; }
bad=0
while IFS= read -r f; do
  if ! clang-format --dry-run --Werror "$f" >/dev/null 2>&1; then
    echo "check_format: $f is not formatted by .clang-format" >&2
    bad=1
  fi
done < <(git ls-files '*.hpp' '*.cpp' '*.h' 2>/dev/null || find include tests examples bench -name '*.[hc]pp')
[ "$bad" -eq 0 ] && echo "check_format: every C++ file matches .clang-format ($(clang-format --version))"
exit "$bad"
