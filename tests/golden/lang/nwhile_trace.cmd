run {file} --seed 2 --trace
