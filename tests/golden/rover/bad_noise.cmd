run {file} --seed 1 --actuator-noise -0.1
