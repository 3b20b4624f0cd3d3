#!/usr/bin/env bash
# Checks that every C++ file of the tree (*.h, *.cc: tracked, or new and not
# ignored) is formatted as .clang-format says. Prints the diff of each file
# that is not and exits 1; exits 0 when all are; 2 when clang-format is
# missing (tools/setup.sh installs Debian's clang-format package). Formats
# nothing itself: `make format` (tools/format) does.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v clang-format >/dev/null; then
  echo "check_cpp_format: clang-format is not installed (make setup, or apt-get install clang-format)" >&2
  exit 2
fi

status=0
checked=0
while IFS= read -r -d '' f; do
  [ -f "$f" ] || continue  # deleted in the work tree
  checked=$((checked + 1))
  if ! clang-format --style=file "$f" | diff -u --label "$f" --label "$f (clang-format)" "$f" -; then
    status=1
  fi
done < <(git ls-files -z --cached --others --exclude-standard -- '*.h' '*.cc')

if [ "$status" -ne 0 ]; then
  echo "check_cpp_format: the files above are not formatted ($(clang-format --version));" \
       "run: git ls-files '*.h' '*.cc' | xargs clang-format -i" >&2
else
  echo "check_cpp_format: $checked C++ files formatted ($(clang-format --version))"
fi
exit "$status"
