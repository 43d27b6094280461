run {file} --seed 1 --json
