run {file} --seed 1 --slip 1.0
