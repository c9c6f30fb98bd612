#!/usr/bin/env bash
# usage: bench/same_seed_run.sh TREE OUTDIR [quick|full]   (run from the repository root)
# Same seed, same results across a refactor: run it on the old tree (git worktree add /tmp/old <commit>)
# and on this one, then bench/same_seed_compare.sh /tmp/eq_old /tmp/eq_new must print "same" for every file.
# Runs the in-process trainer from TREE on fixed seeds/configs; writes OUTDIR/<name>/{episodes,evals}.csv
set -u
tree=$1; out=$2; mode=${3:-quick}
py=${PY:-$(pwd)/.venv/bin/python}
cd "$tree"
run() { name=$1; shift; mkdir -p "$out"; rm -rf "$out/$name";
  timeout 3000 $py -m gtmbmf_ros.core.trainer --quiet --out "$out/$name" "$@" > "$out/$name.log" 2>&1; echo "$name rc=$?"; }
if [ "$mode" = quick ]; then
run gtmbmf   --config config/pendulum.yaml --set total_steps=700 --set num_samples=32 --set eval_every=1 --set eval_episodes=2
run ddpg     --config config/pendulum.yaml --set algo=ddpg --set total_steps=600 --set eval_every=1 --set eval_episodes=2
run mbmf     --config config/pendulum.yaml --set algo=mbmf --set total_steps=700 --set num_samples=32 --set imitation_episodes=1 --set eval_every=1 --set eval_episodes=2
run mpc      --config config/pendulum.yaml --set algo=mpc --set total_steps=500 --set num_samples=32 --set horizon=3 --set eval_every=1 --set eval_episodes=1
run mve      --config config/pendulum.yaml --set algo=mve --set total_steps=600 --set eval_every=1 --set eval_episodes=2
run cheetah  --config config/half_cheetah.yaml --set total_steps=1500 --set random_steps=300 --set pretrain_episodes=1 --set reduce_every=1 --set horizon=2 --set num_samples=16 --set eval_every=1 --set eval_episodes=1 --set batch_size=64
run hopper   --config config/hopper.yaml --set total_steps=1200 --set random_steps=300 --set pretrain_steps=400 --set reduce_every_steps=300 --set horizon=3 --set num_samples=16 --set eval_every=5 --set eval_episodes=1 --set batch_size=64
else
run pendulum1200 --config config/pendulum.yaml --set total_steps=1200
run cheetah5000  --config config/half_cheetah.yaml --set total_steps=5000
fi
