run does-not-exist.dnp --seed 1
