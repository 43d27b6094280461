run - --seed 1 --trace
