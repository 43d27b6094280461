run {file} --seed 1 --max-steps 10
