run {file} --seed 1 --max-sim-time 5
