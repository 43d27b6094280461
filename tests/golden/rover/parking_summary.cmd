run {file} --seed 1 --gbn ../../../programs/parking.gbn.csv
