run {file} --seed 1 --trace
