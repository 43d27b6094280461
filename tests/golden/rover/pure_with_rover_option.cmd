run {file} --seed 1 --slip 0.2
