#!/usr/bin/env bash
# scripts/test.sh runs every test phase even when one fails (a CTest failure once stopped it before
# the sanitizer pass), then exits non-zero naming the failed phases. Runs a copy of the script
# with cmake and ctest replaced by stubs that log their arguments and fail where told.
#   tests/scripts/test_sh_test.sh SOURCE_DIR
set -euo pipefail
src=${1:?usage: test_sh_test.sh SOURCE_DIR}
dir=$(mktemp -d /tmp/dragd3d-test-sh-XXXXXX)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/tree/scripts" "$dir/bin"
cp "$src/scripts/test.sh" "$src/scripts/phases.sh" "$dir/tree/scripts/"
# Stubs: each call is logged; ctest fails for the test dirs listed in $FAIL_TEST_DIRS.
cat > "$dir/bin/cmake" <<'STUB'
#!/usr/bin/env bash
echo "cmake $*" >> "$STUB_LOG"
STUB
cat > "$dir/bin/ctest" <<'STUB'
#!/usr/bin/env bash
echo "ctest $*" >> "$STUB_LOG"
for d in $FAIL_TEST_DIRS; do [ "$2" = "$d" ] && exit 8; done
exit 0
STUB
chmod +x "$dir/bin/cmake" "$dir/bin/ctest"
fail() { echo "test_sh_test: $*" >&2; exit 1; }

run() {  # run FAIL_TEST_DIRS: sets rc, out, log
  : > "$dir/log"
  rc=0
  out=$(cd "$dir/tree" && PATH="$dir/bin:$PATH" STUB_LOG="$dir/log" FAIL_TEST_DIRS="$1" \
    scripts/test.sh --no-cuda-check 2>&1) || rc=$?
  log=$(cat "$dir/log")
}

run ""
[ "$rc" -eq 0 ] || fail "all phases pass: exit $rc, expected 0: $out"
grep -q "ctest --test-dir build-asan" <<<"$log" || fail "all pass: the sanitizer CTest did not run: $log"

run "build"
[ "$rc" -ne 0 ] || fail "the Release CTest failed but test.sh exited 0: $out"
grep -q "ctest --test-dir build-asan" <<<"$log" || fail "the Release CTest failed and the sanitizer pass did not run: $log"
grep -q "failed: CTest (Release);" <<<"$out" || fail "the failed phase is not named: $out"
grep -q "(ASan" <<<"$(grep 'failed:' <<<"$out")" && fail "the sanitizer pass passed but is named as failed: $out"

run "build-asan"
[ "$rc" -ne 0 ] || fail "the sanitizer CTest failed but test.sh exited 0: $out"
grep -q "failed: CTest (ASan + UBSan);" <<<"$out" || fail "the failed sanitizer phase is not named: $out"
echo "test_sh_test: ok"
