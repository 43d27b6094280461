run {file} --seed 1 --rover --gbn ../rover/one_move.gbn.csv --log log_over_program.dnp
