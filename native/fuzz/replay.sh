#!/usr/bin/env bash
# Replays fuzz inputs once each, every one in a process of its own, so that one
# crash or hang does not hide the others:
#
#   native/fuzz/replay.sh SECONDS PROGRAM [ARGUMENT...] -- INPUT...
#
# PROGRAM is the libFuzzer binary (build/fuzz/fuzz_render) or the plain replay
# driver (build/sanitize/fuzz_replay); it gets the ARGUMENTs, then one INPUT.
# An input fails when the program exits non-zero, prints a sanitizer report, or
# runs over SECONDS (a hang). Prints the output of each failing input and a
# summary; exits 1 when any failed.
set -uo pipefail

seconds=$1
shift
command=()
while [[ $# -gt 0 && $1 != -- ]]; do
    command+=("$1")
    shift
done
[[ $# -gt 0 ]] && shift
if [[ ${#command[@]} == 0 ]]; then
    echo "usage: $0 SECONDS PROGRAM [ARGUMENT...] -- INPUT..." >&2
    exit 2
fi
if [[ $# == 0 ]]; then
    echo "replay: no inputs"
    exit 0
fi

report='^==[0-9]+==ERROR: (Address|Leak)Sanitizer|: runtime error: |^SUMMARY: [A-Za-z]+Sanitizer|^fuzz_render: FINDING'
output=$(mktemp)
trap 'rm -f "$output"' EXIT
failed=()
for input in "$@"; do
    timeout --kill-after=10 "$seconds" "${command[@]}" "$input" >"$output" 2>&1
    status=$?
    why=""
    if [[ $status == 124 || $status == 137 ]]; then
        why="hang: still running after $seconds s"
    elif [[ $status != 0 ]]; then
        why="exit status $status"
    elif grep -Eq "$report" "$output"; then
        why="sanitizer report"
    fi
    if [[ -n $why ]]; then
        failed+=("$input")
        echo "=== FAILED $input ($why)"
        # The first report is what matters; a libFuzzer stack trace of a
        # timeout is long, so keep the output to its head.
        head -n 80 "$output"
        echo
    fi
done
echo "replay: $# inputs, ${#failed[@]} failed${failed:+: ${failed[*]}}"
[[ ${#failed[@]} == 0 ]]
