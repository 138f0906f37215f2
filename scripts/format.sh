#!/usr/bin/env bash
# Formats our C++ and proto sources with the repository's .clang-format.
#   scripts/format.sh          rewrite files in place
#   scripts/format.sh --check  list unformatted files and exit 1 if there are any
set -euo pipefail
cd "$(dirname "$0")/.."
CLANG_FORMAT=${CLANG_FORMAT:-clang-format}

if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  mapfile -t files < <(git ls-files --cached --others --exclude-standard \
    '*.h' '*.cc' '*.cpp' '*.hpp' '*.proto' | while read -r f; do [ -f "$f" ] && echo "$f"; done)
else
  mapfile -t files < <(find base proto env model skills agent server client tests bench \
    -type f \( -name '*.h' -o -name '*.cc' -o -name '*.cpp' -o -name '*.hpp' -o -name '*.proto' \) 2>/dev/null)
fi
[ ${#files[@]} -gt 0 ] || { echo "format: no sources"; exit 0; }

if [ "${1:-}" = "--check" ]; then
  bad=0
  for f in "${files[@]}"; do
    if ! "$CLANG_FORMAT" --dry-run --Werror "$f" >/dev/null 2>&1; then
      echo "unformatted: $f"
      bad=1
    fi
  done
  [ $bad -eq 0 ] && echo "format: ${#files[@]} files clean"
  exit $bad
fi
"$CLANG_FORMAT" -i "${files[@]}"
echo "format: ${#files[@]} files formatted"
