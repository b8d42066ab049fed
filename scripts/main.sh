#!/usr/bin/env bash
# The main job on the bundled default data: generate the rig records, identify the damper,
# run the seed's input-variant study, pack both FMUs, simulate the quarter car through fmpy,
# close the identification loop, benchmark, and write out/report.md with all figures.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

OUT=${OUT:-out}
L=target/release/loli
MR=${MR_DATA:-tests/data/mr_damper_ranran_50.csv}   # the measured record the repository carries
mkdir -p "$OUT/data"

echo "== rig data (physics-based damper rig, 1 kHz)"
$L rig --excitation training --seed 1 -o "$OUT/data/rig_training.csv" --truth "$OUT/data/rig_training_truth.csv"
$L rig --excitation random --duration 20 --seed 2 -o "$OUT/data/rig_validation.csv"

echo "== identification: F(v, a) by LOLIMOT, 21 local models"
$L train --data "$OUT/data/rig_training.csv" --validate "$OUT/data/rig_validation.csv" --inputs v,a --models 21 \
  -o "$OUT/damper.json" --json "$OUT/train.json"

echo "== input-variant study (seed Fig. 2-5)"
$L study --data "$OUT/data/rig_training.csv" --validate "$OUT/data/rig_validation.csv" --max-models 21 \
  --json "$OUT/study.json" --plot "$OUT/study.png"

echo "== pack damper.fmu and quarter_car.fmu (FMI 2.0) and their -fmi3.fmu (FMI 3.0)"
$L pack --params "$OUT/damper.json" --out "$OUT/fmu"

echo "== quarter car through fmpy (seed Fig. 7-8)"
.venv/bin/python scripts/quarter_car_demo.py --fmu "$OUT/fmu/quarter_car.fmu" --out "$OUT"

echo "== identification loop on rig data with an undeclared effect (semi-active damper)"
$L rig --excitation random --duration 40 --seed 3 --effects semiactive -o "$OUT/data/rig_semiactive.csv"
$L loop --data "$OUT/data/rig_semiactive.csv" --json "$OUT/loop_rig.json" --report "$OUT/loop_rig"

if [ -f "$MR" ]; then
  echo "== identification loop on the measured MR damper record"
  $L loop --data "$MR" --time t --length D --force F --length-scale 0.01 --fs 3004.8 \
    --json "$OUT/loop_mr.json" --report "$OUT/loop_mr"
else
  echo "(no $MR: the measured-record loop is skipped; set MR_DATA to its path)"
fi

echo "== the loops' dampers in the quarter car, driven through u (seed Fig. 7-8 for each)"
models=(--model "semiactive=$OUT/loop_rig/damper_final.json=step+sine")
[ -f "$OUT/loop_mr/damper_final.json" ] && models+=(--model "mr=$OUT/loop_mr/damper_final.json=step")
.venv/bin/python scripts/loop_models_in_car.py --fmu "$OUT/fmu/quarter_car.fmu" "${models[@]}" --out "$OUT"

echo "== damper study on Dask: examples/sweep.toml (3 dampers x ISO roads A-D x 4 speeds x 2 loads)"
$L sweep examples/sweep.toml --out "$OUT/sweep" --fmu "$OUT/fmu/quarter_car.fmu"

echo "== benchmarks"
$L bench --quick --loop --json "$OUT/bench.json"
.venv/bin/python scripts/lolimot_numpy.py --n 50000 --json "$OUT/bench_numpy.json"

.venv/bin/python scripts/report.py --out "$OUT"
echo "report: $OUT/report.md"
