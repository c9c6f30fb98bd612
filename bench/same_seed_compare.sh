#!/usr/bin/env bash
# usage: bench/same_seed_compare.sh DIR_A DIR_B : compares evals.csv and episodes.csv (without wall_s) of every run
a=$1; b=$2; rc=0
for d in "$a"/*/; do n=$(basename "$d");
  for f in evals.csv episodes.csv; do
    if ! diff <(python3 -c "import csv,sys;r=list(csv.DictReader(open('$a/$n/$f')));[print({k:v for k,v in x.items() if k not in ('wall_s','source')}) for x in r]") \
              <(python3 -c "import csv,sys;r=list(csv.DictReader(open('$b/$n/$f')));[print({k:v for k,v in x.items() if k not in ('wall_s','source')}) for x in r]") >/dev/null 2>&1; then
      echo "DIFF $n/$f"; rc=1; else echo "same $n/$f ($(($(wc -l < $a/$n/$f)-1)) rows)"; fi
  done; done; exit $rc
