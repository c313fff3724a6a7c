#!/usr/bin/env bash
# Proves that a change keeps every output of armbus byte-identical: builds the tree at git revision
# REV and the current working tree (uncommitted changes included), runs tools/outputs.sh with both
# `armbus` binaries and compares every file; runs the QEMU check (firmware/qemu/run.sh) in both and
# compares its results exactly and its figures within 2 %.
#
#   bash tools/same-outputs.sh REV                # e.g. HEAD, main, cc1a53f
#   bash tools/same-outputs.sh --baseline DIR     # against saved outputs instead of a build of REV
#   bash tools/same-outputs.sh --no-qemu ...      # the armbus outputs only, without firmware/qemu/run.sh
#
# A baseline DIR is made with
#   bash tools/outputs.sh target/release/armbus DIR
#   { bash firmware/qemu/run.sh 2>&1; echo "exit status: $?"; } >DIR/qemu.txt
# (DIR/qemu.txt is then the old side of the QEMU comparison, and is left out of the file one).
#
# REV is checked out in a git worktree at $SAME_OUTPUTS_WORK/tree (default
# /tmp/armbus-same-outputs/tree), kept between runs with its release build in
# $SAME_OUTPUTS_WORK/target (CARGO_TARGET_DIR) and its QEMU build in the worktree's own
# firmware/qemu/target, so that a second run rebuilds only what changed. The current tree builds
# into its usual target folder. Both trees are run with the current tree's tools/outputs.sh (REV
# need not have one), so they get the same commands and input files. The outputs of the last run
# stay in $SAME_OUTPUTS_WORK/{old,new} (~1 GB each) for inspection; the QEMU logs beside them.
# Cargo builds run one at a time.
#
# What is compared:
#   1. every file tools/outputs.sh writes (including exit-codes.txt): identical bytes, or the list
#      of differing and missing files with a short diff excerpt;
#   2. QEMU (a): every line run.sh prints, with the figures of (b) blanked (so the f32-vs-f64
#      mismatch counts, replayed frames and their mismatches, phases, bad commands, cycle counts,
#      the calibration and PASS must be identical), and run.sh's exit status;
#      QEMU (b): per image the instruction counts, flash, RAM (static + stack high-water mark, the
#      README's RAM figure) and stack, side by side with the % change: fails above 2 %. Reported
#      only: the worst relative errors, the "diagonal" (a difference of two counts, each ±40) and
#      the static RAM alone (a few bytes, inside the RAM total).
# Exits 0 when everything holds, 1 when something differs, 2 on a usage or build error.
set -euo pipefail

usage() {
  sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 2
}

QEMU=1
REV=""
BASELINE=""
while [ $# -gt 0 ]; do
  case $1 in
    --no-qemu) QEMU=0 ;;
    --baseline) [ $# -ge 2 ] || usage; BASELINE="$(realpath "$2")"; shift ;;
    -h | --help) usage ;;
    -*) usage ;;
    *) [ -z "$REV" ] || usage; REV=$1 ;;
  esac
  shift
done
if [ -n "$REV" ] && [ -n "$BASELINE" ] || [ -z "$REV$BASELINE" ]; then usage; fi

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WORK="${SAME_OUTPUTS_WORK:-/tmp/armbus-same-outputs}"
TREE="$WORK/tree"
OLD="$WORK/old"
NEW="$WORK/new"
mkdir -p "$WORK"
cd "$ROOT"

step() { printf '\n==> %s\n' "$*"; }
die() { echo "same-outputs.sh: $*" >&2; exit 2; }
SECONDS=0

# ---- the old side ----------------------------------------------------------------------------------
if [ -n "$REV" ]; then
  commit="$(git rev-parse --verify --quiet "$REV^{commit}")" || die "no such revision: $REV"
  step "old: $REV ($(git log -1 --format='%h %s' "$commit" | cut -c1-80)) in $TREE"
  git worktree prune
  if git worktree list --porcelain | grep -qxF "worktree $TREE"; then
    git -C "$TREE" checkout -q --force --detach "$commit"
    git -C "$TREE" clean -q -fd          # untracked files only; the ignored build folders stay
  else
    rm -rf "$TREE"
    git worktree add -q --detach "$TREE" "$commit"
  fi
  (cd "$TREE" && CARGO_TARGET_DIR="$WORK/target" cargo build --release -q -p armbus-sim) || die "the build of $REV failed"
  OLD_BIN="$WORK/target/release/armbus"
  rm -rf "$OLD"
  bash "$ROOT/tools/outputs.sh" "$OLD_BIN" "$OLD"
  OLD_QEMU="$WORK/qemu-old.txt"
  if [ $QEMU = 1 ]; then
    step "old: firmware/qemu/run.sh"
    rc=0
    # Panic locations embed the source path, so the flash size depends on the tree's path length
    # (+16 bytes at /tmp/armbus-same-outputs/tree against /work/main): the old tree's path is
    # remapped to the current tree's (cargo adds this to firmware/qemu/.cargo/config.toml's flags).
    (cd "$TREE" && env -u CARGO_TARGET_DIR CARGO_TARGET_THUMBV7EM_NONE_EABIHF_RUSTFLAGS="--remap-path-prefix=$TREE=$ROOT" \
      bash firmware/qemu/run.sh) >"$OLD_QEMU" 2>&1 || rc=$?
    echo "exit status: $rc" >>"$OLD_QEMU"
  fi
else
  [ -f "$BASELINE/exit-codes.txt" ] || die "$BASELINE holds no outputs of tools/outputs.sh"
  step "old: the saved outputs in $BASELINE"
  OLD="$BASELINE"
  OLD_QEMU="$BASELINE/qemu.txt"
  if [ $QEMU = 1 ] && [ ! -f "$OLD_QEMU" ]; then
    die "$OLD_QEMU is missing (make it, or pass --no-qemu)"
  fi
fi

# ---- the new side: the working tree as it is ---------------------------------------------------
step "new: the working tree $ROOT"
cargo build --release -q -p armbus-sim || die "the build of the working tree failed"
NEW_BIN="${CARGO_TARGET_DIR:-$ROOT/target}/release/armbus"
rm -rf "$NEW"
bash "$ROOT/tools/outputs.sh" "$NEW_BIN" "$NEW"
NEW_QEMU="$WORK/qemu-new.txt"
if [ $QEMU = 1 ]; then
  step "new: firmware/qemu/run.sh"
  rc=0
  env -u CARGO_TARGET_DIR bash firmware/qemu/run.sh >"$NEW_QEMU" 2>&1 || rc=$?
  echo "exit status: $rc" >>"$NEW_QEMU"
fi

# ---- 1. the armbus outputs ----------------------------------------------------------------------------
step "armbus outputs: $OLD vs $NEW"
failed=0
files() { (cd "$1" && find . -type f ! -path ./qemu.txt | sed 's#^\./##' | LC_ALL=C sort); }
files "$OLD" >"$WORK/files-old.txt"
files "$NEW" >"$WORK/files-new.txt"
only_old="$(LC_ALL=C comm -23 "$WORK/files-old.txt" "$WORK/files-new.txt")"
only_new="$(LC_ALL=C comm -13 "$WORK/files-old.txt" "$WORK/files-new.txt")"
differ=()
while IFS= read -r f; do
  cmp -s "$OLD/$f" "$NEW/$f" || differ+=("$f")
done < <(LC_ALL=C comm -12 "$WORK/files-old.txt" "$WORK/files-new.txt")

if [ -z "$only_old$only_new" ] && [ ${#differ[@]} -eq 0 ]; then
  echo "identical: $(wc -l <"$WORK/files-new.txt") files"
else
  failed=1
  [ -z "$only_old" ] || { echo "missing in new ($(echo "$only_old" | wc -l)):"; echo "$only_old" | sed 's/^/  /' | head -40; }
  [ -z "$only_new" ] || { echo "only in new ($(echo "$only_new" | wc -l)):"; echo "$only_new" | sed 's/^/  /' | head -40; }
  if [ ${#differ[@]} -gt 0 ]; then
    echo "differing (${#differ[@]} of $(wc -l <"$WORK/files-new.txt") files):"
    shown=0
    for f in "${differ[@]}"; do
      if [ $shown -ge 30 ]; then
        echo "  ... and $((${#differ[@]} - shown)) more (all in $OLD, $NEW)"
        break
      fi
      shown=$((shown + 1))
      if grep -Iq . "$OLD/$f" 2>/dev/null && grep -Iq . "$NEW/$f" 2>/dev/null; then
        echo "  $f:"
        diff -u "$OLD/$f" "$NEW/$f" | sed -n '3,14p' | cut -c1-200 | sed 's/^/      /' || true
      else
        echo "  $f (binary, $(stat -c %s "$OLD/$f") vs $(stat -c %s "$NEW/$f") bytes)"
      fi
    done
  fi
fi

# ---- 2. QEMU ----------------------------------------------------------------------------------------
if [ $QEMU = 1 ]; then
  step "QEMU (firmware/qemu/run.sh): $OLD_QEMU vs $NEW_QEMU"
  # (a) the lines with the figures blanked; apt's and cargo's noise left out.
  skeleton() {
    grep -v -e '^debconf:' -e '^$' -e '^ *\(Compiling\|Finished\|Downloaded\|Downloading\|Updating\|Blocking\)' "$1" |
      sed -E \
        -e '/^calibration:/b' \
        -e 's/[0-9]+ instructions/N instructions/g' \
        -e 's/the step alone [0-9]+/the step alone N/' \
        -e 's/the diagonal [0-9]+/the diagonal N/' \
        -e 's/worst (relative|torque) error [-+0-9.eE]+/worst \1 error E/' \
        -e 's/flash [0-9]+ bytes \([0-9.]+ KiB\)/flash N bytes (N KiB)/' \
        -e 's/static RAM [0-9]+ bytes/static RAM N bytes/' \
        -e 's/stack high-water mark:? [0-9]+ bytes/stack high-water mark N bytes/'
  }
  if diff <(skeleton "$OLD_QEMU") <(skeleton "$NEW_QEMU") >"$WORK/qemu-skeleton.diff"; then
    echo "results identical ($(grep -o '[0-9]* mismatches' "$NEW_QEMU" | head -1), $(grep -c '^MISMATCH' "$NEW_QEMU" || true) f32 mismatch lines, $(grep '^result:' "$NEW_QEMU" | head -1), $(grep '^exit status:' "$NEW_QEMU"))"
  else
    failed=1
    echo "results DIFFER (lines with the figures blanked; < old, > new):"
    sed 's/^/  /' "$WORK/qemu-skeleton.diff" | head -40
  fi

  # (b) the figures: "KIND<TAB>KEY<TAB>VALUE" per line; KIND "gate" (2 % rule) or "info".
  figures() {
    awk '
      function out(kind, key, v) { printf "%s\t%s | %s\t%s\n", kind, image, key, v }
      function after(word, re,   i, s) { i = index($0, word); if (!i) return ""; s = substr($0, i + length(word)); if (match(s, re)) return substr(s, RSTART, RLENGTH); return "" }
      BEGIN { image = "armbus-qemu" }
      /^eq(19|20): [0-9]+ states/ {
        law = substr($1, 1, 4)
        out("gate", law " step, instructions", after("); ", "[0-9]+"))
        out("info", law " worst relative error", after("worst relative error ", "[-+0-9.eE]+"))
      }
      /^eq(19|20): step with the velocity-gain diagonal/ {
        law = substr($1, 1, 4)
        out("gate", law " step with the diagonal, instructions", after("(local damping) ", "[0-9]+"))
        out("gate", law " step alone, instructions", after("the step alone ", "[0-9]+"))
        out("info", law " the diagonal (derived), instructions", after("so the diagonal ", "[0-9]+"))
      }
      /^eq(19|20): near a singularity/ {
        law = substr($1, 1, 4)
        out("gate", law " near a singularity, step with the diagonal, instructions", after("the step with the diagonal ", "[0-9]+"))
        out("gate", law " near a singularity, step alone, instructions", after("the step alone ", "[0-9]+"))
      }
      /^replay: / {
        out("gate", "replay end_cycle, instructions", after("(law included) ", "[0-9]+"))
        out("info", "replay worst torque error", after("worst torque error ", "[-+0-9.eE]+"))
      }
      /^damiao: phase/ { out("gate", "damiao end_cycle, instructions", after(" MIT commands) ", "[0-9]+")) }
      /^cia402: phase/ { out("gate", "cia402 end_cycle, instructions", after("torques) ", "[0-9]+")) }
      /^cia402 damping path: phase/ { out("gate", "cia402 damping path end_cycle, instructions", after("torques) ", "[0-9]+")) }
      /stack high-water mark:? [0-9]+ bytes/ {
        stack = after("stack high-water mark", "[0-9]+")
        out("gate", "stack, bytes", stack)
      }
      /: flash [0-9]+ bytes/ {
        flash = after(": flash ", "[0-9]+"); ram = after("static RAM ", "[0-9]+")
        out("gate", "flash, bytes", flash)
        out("info", "static RAM, bytes", ram)
        out("gate", "RAM (static + stack), bytes", ram + stack)
        # the order of run.sh: armbus-qemu, footprint, footprint_damiao, footprint_cia402
        if (image == "armbus-qemu") image = "footprint"
        else if (image == "footprint") image = "footprint_damiao"
        else if (image == "footprint_damiao") image = "footprint_cia402"
        stack = 0
      }
    ' "$1"
  }
  figures "$OLD_QEMU" >"$WORK/qemu-figures-old.txt"
  figures "$NEW_QEMU" >"$WORK/qemu-figures-new.txt"
  if ! cut -f1,2 "$WORK/qemu-figures-old.txt" | diff -q - <(cut -f1,2 "$WORK/qemu-figures-new.txt") >/dev/null; then
    failed=1
    echo "the figures printed differ in kind or number (see $WORK/qemu-figures-{old,new}.txt)"
  fi
  printf '\n  %-66s %22s %22s %9s\n' "figure" "old" "new" "change"
  qfail=0
  while IFS=$'\t' read -r kind key ov && IFS=$'\t' read -r _ _ nv <&3; do
    verdict="$(awk -v o="$ov" -v n="$nv" -v kind="$kind" 'BEGIN {
      if (o == n) { printf "%9s", "="; exit }
      if (o + 0 == 0) { printf "%9s%s", "new", (kind == "gate" ? " FAIL" : ""); exit }
      c = (n - o) / o * 100
      printf "%+8.2f%%%s", c, (kind == "gate" && (c > 2 || c < -2)) ? " FAIL (> 2 %)" : (kind == "info" ? " (reported only)" : "")
    }')"
    case $verdict in *FAIL*) qfail=1 ;; esac
    printf '  %-66s %22s %22s %s\n' "$key" "$ov" "$nv" "$verdict"
  done <"$WORK/qemu-figures-old.txt" 3<"$WORK/qemu-figures-new.txt"
  if [ $qfail = 1 ]; then
    failed=1
    echo "a QEMU figure moved by more than 2 %"
  else
    echo "QEMU figures within 2 %"
  fi
fi

step "done in ${SECONDS} s"
if [ $failed = 0 ]; then
  echo "SAME: every output identical${REV:+ to $REV}${BASELINE:+ to $BASELINE}$([ $QEMU = 1 ] && echo ', QEMU results identical and figures within 2 %')"
else
  echo "DIFFERENT (outputs in $OLD and $NEW)"
fi
exit $failed
