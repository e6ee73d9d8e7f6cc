#!/usr/bin/env bash
# The style checks CI runs before it builds: clang-format (the repository's .clang-format) over
# every C and C++ file, black and flake8 (pyproject.toml, setup.cfg: 100 columns) over every
# Python file. It only reports; `--fix` rewrites the files in place instead (clang-format -i,
# black) and then runs the checks.
#   bash scripts/lint.sh [--fix]      # from anywhere in the repository
set -euo pipefail
cd "$(dirname "$0")/.."

fix=0
case "${1:-}" in
  "") ;;
  --fix) fix=1 ;;
  *) echo "usage: scripts/lint.sh [--fix]" >&2; exit 2 ;;
esac

for tool in clang-format black flake8; do
  command -v "$tool" >/dev/null || { echo "lint: $tool is missing (bash scripts/setup.sh)" >&2; exit 1; }
done

# The project's own files: tracked and not-yet-added ones, never build trees or ignored files.
list_files() {
  if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
    git ls-files -z --cached --others --exclude-standard -- "$@"
  else
    local args=() p
    for p in "$@"; do
      if [[ "$p" == */* ]]; then args+=(-o -path "./$p"); else args+=(-o -name "$p"); fi
    done
    find . -path './build*' -prune -o -path ./.git -prune -o -type f \( "${args[@]:1}" \) -print0
  fi
}

python_dirs=(training weights tests scripts benchmarks python)
status=0

mapfile -d '' cxx_files < <(list_files '*.cpp' '*.hpp' '*.h' '*.c' | sort -z)
mapfile -d '' py_files < <(list_files "${python_dirs[@]/%//*.py}" | sort -z)

if [ "$fix" -eq 1 ]; then
  clang-format -i "${cxx_files[@]}"
  black -q "${py_files[@]}"
fi

# clang-format: one call per file, so that the summary can name the files to fix.
unformatted=()
for f in "${cxx_files[@]}"; do
  clang-format --dry-run --Werror "$f" >/dev/null 2>&1 || unformatted+=("$f")
done
if [ ${#unformatted[@]} -eq 0 ]; then
  echo "lint: clang-format: ${#cxx_files[@]} C/C++ files formatted"
else
  printf '  %s\n' "${unformatted[@]}"
  echo "lint: clang-format: ${#unformatted[@]} of ${#cxx_files[@]} C/C++ files need formatting" \
       "(clang-format -i FILE, or bash scripts/lint.sh --fix; clang-format --dry-run FILE shows where)"
  status=1
fi

if black --check --quiet "${py_files[@]}" 2>/dev/null; then
  echo "lint: black: ${#py_files[@]} Python files formatted"
else
  black --check "${py_files[@]}" 2>&1 | grep '^would reformat' | sed 's/^would reformat /  /' || true
  echo "lint: black: the files above need formatting (black FILE, or bash scripts/lint.sh --fix)"
  status=1
fi

if flake8 "${py_files[@]}"; then
  echo "lint: flake8: ${#py_files[@]} Python files clean"
else
  echo "lint: flake8: the problems above need fixing by hand"
  status=1
fi

exit "$status"
