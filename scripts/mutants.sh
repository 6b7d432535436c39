#!/usr/bin/env bash
# Planted faults (issue 36, "Tests that pass when the product breaks"): each fault below is planted,
# one at a time, in a copy of the working tree (never in the tree itself), the tests that should catch
# it run there, and the table says whether they did. Outside CI: about 15 minutes on 2 cores (the first
# run also builds the Rust core's tests in release, a few minutes more).
#
#   bash scripts/mutants.sh              # every fault
#   bash scripts/mutants.sh NAME...      # the faults named (first column of the table)
#   MUTANTS_TABLE=FILE                   # where the Markdown table goes (default target/mutants.md)
#   MUTANTS_TARGET=DIR                   # cargo's build folder for the copy (default target/mutants)
#
# A fault is "caught" when its tests fail (pytest exit 1, a failing cargo test) on it after passing
# without it (the baseline, run first, once per test selection). "NOT CAUGHT" means the tests passed
# with the fault in; "not planted" that the line to change is no longer in the file (update the fault);
# "error" that the tests could not run (exit code given). The copy is removed on exit, whatever happens.
set -uo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="${PYTHON:-$ROOT/.venv/bin/python}"
TABLE="${MUTANTS_TABLE:-$ROOT/target/mutants.md}"
export CARGO_TARGET_DIR="${MUTANTS_TARGET:-$ROOT/target/mutants}"
LIMIT="${MUTANTS_TIMEOUT:-600}"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/dualexpo-mutants.XXXXXX")"
trap 'rm -rf "$WORK"' EXIT INT TERM
mkdir -p "$(dirname "$TABLE")"

# The copy: tracked and untracked files as they are now, without git's, cargo's and the venv's folders.
# Extracted with the time of now (-m): cargo decides by modification times, and the build folder may
# hold a core built from a planted file of an earlier run, newer than the files' own times.
tar -C "$ROOT" --exclude=./.git --exclude=./target --exclude=./.venv --exclude=__pycache__ \
    --exclude=.hypothesis --exclude=.pytest_cache --exclude=./fuzz/target -cf - . | tar -C "$WORK" -xmf -
export PYTHONPATH="$WORK/python"  # the copy's package first (before the editable install's path)
export DUALEXPO_CACHE="$WORK/.cache"
cd "$WORK" || exit 2
"$PY" -c 'import dualexpo, sys; sys.exit(not dualexpo.__file__.startswith(sys.argv[1]))' "$WORK" || {
    echo "mutants: the copy's dualexpo is not the one imported" >&2
    exit 2
}

# plant FILE OLD NEW: OLD (exactly once in FILE) replaced by NEW; exit 3 where OLD is not there once.
plant() {
    "$PY" - "$@" <<'EOF'
import sys
path, old, new = sys.argv[1:4]
text = open(path).read()
if text.count(old) != 1:
    sys.exit(3)
open(path, "w").write(text.replace(old, new))
EOF
}

# run_tests KIND SELECTION: 0 passed, 1 failed (caught), other: could not run.
run_tests() {
    local kind=$1 sel=$2 rc
    if [[ $kind == py ]]; then
        # shellcheck disable=SC2086
        eval timeout "$LIMIT" "$PY" -m pytest -q -x -p no:cacheprovider $sel >>"$WORK/log" 2>&1
        rc=$?
        [[ $rc -le 1 ]] && return $rc
        return 10
    fi
    # cargo: a build failure is not a caught fault.
    (cd crates/dualexpo-core && eval cargo test --release --no-run $sel) >>"$WORK/log" 2>&1 || return 10
    (cd crates/dualexpo-core && eval timeout "$LIMIT" cargo test --release $sel) >>"$WORK/log" 2>&1 && return 0
    return 1
}

declare -A BASELINE
NAMES=()
declare -A FILE OLD NEW KIND TESTS WHAT

# fault NAME FILE KIND TESTS WHAT OLD NEW
fault() {
    NAMES+=("$1")
    FILE[$1]=$2 KIND[$1]=$3 TESTS[$1]=$4 WHAT[$1]=$5 OLD[$1]=$6 NEW[$1]=$7
}

# --- the faults of issue 36's table -----------------------------------------------------------------
fault frame2_ignored python/dualexpo/stereo/api.py py \
    'tests/test_accuracy.py -k fixed_renders' \
    'the model ignores frame 2 (dual = single)' \
    '        numpy_in = isinstance(left1, np.ndarray)' \
    $'        left2 = right2 = None\n        numpy_in = isinstance(left1, np.ndarray)'
fault onnx_answers_torch python/dualexpo/stereo/export.py py \
    'tests/test_onnx.py tests/test_depth_tools.py -k "(exported_graph_matches_torch and shipped and feature and onnxruntime) or (runs_the_exported_graph and onnxruntime)"' \
    "OnnxEngine returns torch's answer (the graph never runs)" \
    "        \"\"\"The network's final disparity (B, 1, H, W) for (B, 3, H, W) inputs, one image at a time.\"\"\"" \
    "        \"\"\"The network's final disparity (B, 1, H, W) for (B, 3, H, W) inputs, one image at a time.\"\"\"
        return self.net(left1, right1, left2=left2, right2=right2, flow_left=flow_left, flow_right=flow_right, ratio=ratio, iters=iters, final_only=True)[-1]"
fault onnx_name_without_key python/dualexpo/stereo/export.py py \
    'tests/test_onnx.py -k keyed' \
    "the cached graph's file name ignores the key" \
    'name = f"{self.net.cfg.name}_{self.key}_{w}x{h}_' \
    'name = f"{self.net.cfg.name}_{w}x{h}_'
fault key_without_weights python/dualexpo/evaluation/runner.py py \
    'tests/test_evaluation.py -k "stale_cache or cache_key"' \
    "settings_key leaves out the stereo weights' hash" \
    '        "stereo": _file_hash(weights_path(cfg.stereo)),' \
    ''
fault panel_narrowest python/dualexpo/evaluation/runner.py py \
    'tests/test_evaluation.py -k widest_adec_gap' \
    "the panel at the narrowest ADEC gap" \
    't_panel = max(frames, key=adec_gap)' \
    't_panel = min(frames, key=adec_gap)'
fault metrics_skew_doubled python/dualexpo/metrics.py py \
    'tests/test_fuzz.py -k metrics_survive' \
    'metrics() returns S doubled (out of [-1, 1])' \
    '    return Metrics(*_native.metrics(img, bits, roi, stride, low_threshold, high_threshold))' \
    $'    m = _native.metrics(img, bits, roi, stride, low_threshold, high_threshold)\n    return Metrics(2 * m[0], *m[1:])'
fault step_nan_exposure python/dualexpo/adec.py py \
    'tests/test_fuzz.py -k adec_step' \
    'step_from_metrics returns a NaN exposure' \
    '    n1, n2, branch = _native.adec_step_metrics(e1, e2, tuple(m1[:3]), tuple(m2[:3]), **params)' \
    $'    n1, n2, branch = _native.adec_step_metrics(e1, e2, tuple(m1[:3]), tuple(m2[:3]), **params)\n    n1 = n1 * float("nan")'
fault calib_negative_baseline python/dualexpo/data/dataset.py py \
    'tests/test_fuzz.py -k calibration' \
    'Calib.from_dict accepts a baseline <= 0' \
    'c.focal_px > 0 and c.baseline_m > 0' \
    'c.focal_px > 0'
fault capture_default_camera python/dualexpo/formation.py py \
    'tests/test_fuzz.py -k capture_survives' \
    'capture ignores the given camera (the default one instead)' \
    'img, _ = _native.capture(radiance, float(exposure_ev), cam._native,' \
    'img, _ = _native.capture(radiance, float(exposure_ev), CameraModel()._native,'
fault pfm_rows_unflipped python/dualexpo/data/io.py py \
    'tests/test_fuzz.py -k pfm_reader_on_mutated' \
    "read_pfm leaves the rows bottom to top" \
    '    return np.ascontiguousarray(a[::-1]).astype(np.float32)' \
    '    return np.ascontiguousarray(a).astype(np.float32)'
fault refuses_every_image python/dualexpo/stereo/api.py py \
    'tests/test_fuzz_api.py -k stereo_model_survives' \
    'the stereo model refuses every image' \
    '    if min(hw) < MIN_SIDE:' \
    '    if True:'
fault min_side_accepts_15 python/dualexpo/stereo/api.py py \
    'tests/test_fuzz_api.py -k 16_px' \
    'the 16 px minimum off by one: 15 px accepted' \
    '    if min(hw) < MIN_SIDE:' \
    '    if min(hw) < MIN_SIDE - 1:'
fault min_side_refuses_16 python/dualexpo/stereo/api.py py \
    'tests/test_fuzz_api.py -k 16_px' \
    'the 16 px minimum off by one: 16 px refused' \
    '    if min(hw) < MIN_SIDE:' \
    '    if min(hw) <= MIN_SIDE:'
fault depth_cli_swaps_views python/dualexpo/cli.py py \
    'tests/test_depth_tools.py -k writes_every_output' \
    'depth: --left1 and --right1 swapped' \
    'disp = model(*imgs, ev1=args.ev1, ev2=args.ev2, **kw)' \
    'disp = model(imgs[1], imgs[0], *imgs[2:], ev1=args.ev1, ev2=args.ev2, **kw)'
fault depth_without_doffs python/dualexpo/depthio.py py \
    'tests/test_depth_tools.py -k writes_every_output' \
    'depth_m drops doffs (Z = f B / d)' \
    'd = np.asarray(disp, np.float64) + calib.doffs' \
    'd = np.asarray(disp, np.float64)'
fault training_never_resumes python/dualexpo/stereo/train.py py \
    'tests/test_stereo.py -k interrupted_training_resumes' \
    'train() never resumes from last.pt (starts again from step 0)' \
    '    if last.exists():' \
    '    if False:'
fault rust_linear_unguarded crates/dualexpo-core/src/control.rs cargo \
    '--test control linear_domain' \
    "the linear domain without its guard below 0" \
    'Domain::Linear => y.max(p.bounds.min.exp2()).log2(),' \
    'Domain::Linear => y.log2(),'
fault rust_step_unclamped crates/dualexpo-core/src/control.rs cargo \
    '--test fuzz_replay adec' \
    "adec_step's exposures not clamped to the bounds" \
    $'        e1: p.bounds.clamp(n1),\n        e2: p.bounds.clamp(n2),' \
    $'        e1: n1,\n        e2: n2,'
fault rust_skew_doubled crates/dualexpo-core/src/metrics.rs cargo \
    '--test fuzz_replay metrics' \
    'the core skewness doubled (out of [-1, 1])' \
    'skewness: cube as f64 / (nf * kf * kf * kf),' \
    'skewness: 2.0 * cube as f64 / (nf * kf * kf * kf),'
fault rust_capture_8_bit_top crates/dualexpo-core/src/formation.rs cargo \
    '--test fuzz_replay formation' \
    "capture clips at 255 whatever the camera's bits" \
    'let k = cam.max_level() as f32;' \
    'let k = 255.0f32;'

# --- faults in the newer code -----------------------------------------------------------------------
fault sgm_weights_ignored python/dualexpo/stereo/sgm.py py \
    'tests/test_sgm.py tests/test_evaluation.py -k "second_exposure_recovers or contrast_weights or eval_runs_sgm"' \
    "SGM's exposure weights ignored (all 1)" \
    'if c.weights != "none":' \
    'if False:'
fault sgm_frame2_unwarped python/dualexpo/stereo/sgm.py py \
    'tests/test_sgm.py -k motion_compensation' \
    "SGM's frame 2 not warped by the flows" \
    $'                l2, match = self._warp(l2, fl)\n                r2, _ = self._warp(r2, fr)' \
    $'                match = self._warp(l2, fl)[1]'
fault sgm_fused_without_ratio python/dualexpo/stereo/sgm.py py \
    'tests/test_refine.py -k fused_image_by_hand' \
    'fused_image leaves frame 2 in its own exposure (no / ratio)' \
    'i2 = imgs[1].astype(np.float32) / float(top) / r' \
    'i2 = imgs[1].astype(np.float32) / float(top)'
fault cost_cue_sign python/dualexpo/stereo/refine.py py \
    'tests/test_refine.py -k "cost_cue"' \
    "cost_cue's offset sign flipped (round(d) - k)" \
    'xr = xs - (d0 + k)' \
    'xr = xs - (d0 - k)'
fault checksum_skips_a_tensor python/dualexpo/stereo/checkpoint.py py \
    'tests/test_refine.py -k checkpoints_refuse_damage' \
    'tensors_checksum leaves out the last tensor' \
    'for k in sorted(state):' \
    'for k in sorted(state)[:-1]:'
fault middlebury_doffs_ignored python/dualexpo/calib.py py \
    'tests/test_depth_tools.py -k calibrations_by_hand' \
    "Middlebury calib.txt: doffs ignored" \
    'return StereoCalib(f, baseline_mm / 1000.0, k0[0, 2], k0[1, 2], doffs, path)' \
    'return StereoCalib(f, baseline_mm / 1000.0, k0[0, 2], k0[1, 2], 0.0, path)'
fault baseline_mm_as_m python/dualexpo/calib.py py \
    'tests/test_depth_tools.py -k calibrations_by_hand' \
    'Middlebury calib.txt: baseline in mm taken as m' \
    'return StereoCalib(f, baseline_mm / 1000.0, k0[0, 2], k0[1, 2], doffs, path)' \
    'return StereoCalib(f, baseline_mm, k0[0, 2], k0[1, 2], doffs, path)'
fault json_doffs_ignored python/dualexpo/calib.py py \
    'tests/test_depth_tools.py -k writes_every_output' \
    'JSON calibration: doffs ignored' \
    'doffs = _finite(_number(d["doffs"], "doffs", path), "doffs", path, "px") if "doffs" in d else 0.0' \
    'doffs = 0.0'
fault overwrite_unchecked python/dualexpo/outputs.py py \
    'tests/test_output_policy.py -k row3_' \
    "an earlier run's files replaced without --overwrite" \
    'if old and not self.overwrite:' \
    'if False:'
fault one_name_two_outputs python/dualexpo/outputs.py py \
    'tests/test_output_policy.py -k row2_' \
    'two outputs on one name not refused' \
    'if k in taken:' \
    'if False:'

# --- the run -----------------------------------------------------------------------------------------
want=("$@")
[[ ${#want[@]} -eq 0 ]] && want=("${NAMES[@]}")
for n in "${want[@]}"; do
    [[ -n ${FILE[$n]+x} ]] || { echo "mutants: no fault named $n (see scripts/mutants.sh)" >&2; exit 2; }
done

{
    echo "| fault | file | tests run | caught |"
    echo "| --- | --- | --- | --- |"
} >"$TABLE"
missed=0
for n in "${want[@]}"; do
    f=${FILE[$n]} kind=${KIND[$n]} sel=${TESTS[$n]}
    key="$kind $sel"
    if [[ -z ${BASELINE[$key]+x} ]]; then
        echo "== baseline: $key" >>"$WORK/log"
        run_tests "$kind" "$sel"
        BASELINE[$key]=$?
    fi
    t0=$SECONDS
    cp "$f" "$WORK/pristine"
    if [[ ${BASELINE[$key]} -ne 0 ]]; then
        verdict="baseline fails (rc ${BASELINE[$key]})"
    elif ! plant "$f" "${OLD[$n]}" "${NEW[$n]}"; then
        verdict="not planted"
    elif [[ $f == *.py ]] && ! "$PY" -m py_compile "$f" 2>>"$WORK/log"; then
        verdict="error: the planted file does not compile"
    else
        echo "== $n: $key" >>"$WORK/log"
        run_tests "$kind" "$sel"
        case $? in
            0) verdict="**NOT CAUGHT**" ;;
            1) verdict="yes" ;;
            *) verdict="error (see the log)" ;;
        esac
    fi
    cp "$WORK/pristine" "$f"  # restored before the next fault, whatever happened
    [[ $verdict == yes ]] || missed=$((missed + 1))
    shown=${sel//|/\\|}
    printf '| %s: %s | %s | `%s` | %s |\n' "$n" "${WHAT[$n]}" "$f" "$shown" "$verdict" >>"$TABLE"
    printf '%-26s %-16s %4ds  %s\n' "$n" "$verdict" $((SECONDS - t0)) "$sel"
done
cp "$WORK/log" "${TABLE%.md}.log"
echo "table: $TABLE (log: ${TABLE%.md}.log); $missed of ${#want[@]} not caught"
exit $((missed > 0))
