run -c 'x = 6; print(x * 7)' --seed 1
