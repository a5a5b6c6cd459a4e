#!/usr/bin/env bash
# Regenerate every figure and table of docs/reproduction.md (about 30 minutes on 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."
I="imptune"
$I reproduce --scenario paper-calibrated --out out/reproduce-calibrated --no-progress
$I reproduce --scenario paper --out out/reproduce-paper --no-progress
$I reproduce --scenario paper-landscape --out out/reproduce-landscape --no-progress
$I calibrate --scenario paper-calibrated --targets calibration/paper-landscape.toml --out out/landscape2 --no-progress
$I calibrate --scenario paper-calibrated --targets calibration/paper-landscape-refine.toml --out out/landscape-refine2 --no-progress
python tools/landscape_scan.py
python tools/landscape_facts.py
python benchmarks/paper_landscape_bees.py --out out/paper-landscape-bees.json
$I calibrate --scenario paper --targets calibration/paper-identify.toml --out out/identify --no-progress
$I calibrate --scenario paper --targets calibration/paper-identify-hunt-crossley.toml --out out/identify-hunt-crossley --no-progress
$I calibrate --scenario paper --targets calibration/paper-identify-split-timing.toml --out out/identify-split-timing --no-progress
$I calibrate --scenario paper --targets calibration/paper.toml --out out/calibrate --no-progress
$I calibrate --scenario paper --targets calibration/paper-free.toml --out out/free --no-progress
$I sensitivity --scenario paper-calibrated --out out/sensitivity-calibrated
$I sensitivity --scenario paper --out out/sensitivity-paper
$I compare --scenario paper-calibrated --seeds 10 --evals 640 \
  --optimizers bees,pso,de,cmaes,nelder-mead,hooke-jeeves,random --out out/compare-calibrated --no-progress
f=docs/figures
mkdir -p $f
cp out/reproduce-calibrated/convergence.png $f/fig4-convergence-calibrated.png
cp out/reproduce-calibrated/paper_optimum/force.png $f/fig5-force-paper-optimum-calibrated.png
cp out/reproduce-calibrated/force.png $f/fig5-force-our-optimum-calibrated.png
cp out/reproduce-calibrated/paper_optimum/path.png $f/fig6-path-paper-optimum-calibrated.png
cp out/reproduce-paper/paper_optimum/force.png $f/fig5-force-paper-optimum-default.png
cp out/reproduce-paper/convergence.png $f/fig4-convergence-default.png
cp out/sensitivity-calibrated/sensitivity_sweeps.png $f/sensitivity-sweeps-calibrated.png
cp out/sensitivity-calibrated/sensitivity_kb_map.png $f/sensitivity-kb-map-calibrated.png
cp out/sensitivity-paper/sensitivity_sweeps.png $f/sensitivity-sweeps-default.png
cp out/compare-calibrated/convergence.png $f/compare-convergence-calibrated.png
cp out/reproduce-landscape/convergence.png $f/fig4-convergence-landscape.png
cp out/reproduce-landscape/paper_optimum/force.png $f/fig5-force-paper-optimum-landscape.png
cp out/reproduce-landscape/paper_optimum/path.png $f/fig6-path-paper-optimum-landscape.png
# the (k, b) maps mark our 5-seed median optimum on paper-landscape (from the benchmark)
median=$(python -c "import json; print(','.join(f'{v:.2f}' for v in json.load(open('out/paper-landscape-bees.json'))['median_gains']))")
python tools/landscape_maps.py --ours "paper-landscape=$median"
